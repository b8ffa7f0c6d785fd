"""Peak memory of big bakes, texture sets, height maps, mipmaps, previews,
animated previews and contact sheets, per size.

    python bench/bench_memory.py [--sizes 1024,2048,4096] [--cases set,height,...]

Each case is ``python -m matc ...`` in a fresh child process of its own; its
peak resident memory is the child's own ru_maxrss, as os.wait4 reports it
for that one child (where there is no wait4: RUSAGE_CHILDREN, the largest of
the children so far, and the cases run in order of size).  The first row,
"start", is a child that bakes 16 x 16 pixels: the interpreter and the
imports (numpy, OpenImageIO), which every case pays once.  Per case and size
it prints the peak, the peak above start in bytes a pixel (a frame's pixels
for an animation, the tiles' for a sheet), and the ratio of each peak to
that of the case's smallest size: a streamed case stays near 1.0x however
large it grows, one that holds its image grows with its pixels (towards 4x
a doubling of the side).  A refusal (exit 2, before any work) prints as such.

The material is a noise, a ramp and a light (bench_maps'), with one sample
a pixel, the numpy engine and no band workers (MATC_BAKE_PROCESSES=1: a
worker's memory is its own process's): memory is the bands', not the
material's.  ``--matc DIR`` measures another checkout's matc (the figures
before a change).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from bench_maps import MATERIAL  # noqa: E402

FRAMES = 4                  # frames of the animation case (its memory should not grow with them)
SHEET_TILES = 4             # materials on the contact sheet


def _animated(text: str) -> str:
    """bench_maps' material with its noise moving in time, for --animate."""
    return text.replace('n     = noise(perlin, uv * 8)',
                        'n     = noise(perlin, uv * 8 + animation("t") * 0.1)')


#: case -> (what it makes, the command's arguments after the source; {out} is a directory, {n} the size)
CASES = {
    "bake": ("one map, .exr", ["bake", "{src}", "-o", "{out}/m.exr", "--size", "{n}", "--samples", "1",
                              "--engine", "numpy"]),
    "set": ("albedo, normal, height, color, .png", ["bake", "{src}", "--map", "albedo", "--map", "normal",
                                                    "--map", "height", "--map", "color", "-o",
                                                    "{out}/{{map}}.png", "--size", "{n}", "--samples", "1"]),
    "height": ("height map, .exr", ["bake", "{src}", "--map", "height", "-o", "{out}/{{map}}.exr", "--size", "{n}",
                                    "--samples", "1"]),
    "mipmap": ("one map, .tx", ["bake", "{src}", "-o", "{out}/m.tx", "--size", "{n}", "--samples", "1",
                                "--engine", "numpy"]),
    "preview": ("preview, a still, .png", ["preview", "{src}", "-o", "{out}/p.png", "--size", "{n}", "--samples",
                                           "1"]),
    "animation": (f"preview, {FRAMES} frames, .gif", ["preview", "{anim}", "-o", "{out}/a.gif", "--size", "{n}",
                                                     "--samples", "1", "--animate", "0:1", "--frames",
                                                     str(FRAMES)]),
    "sheet": (f"contact sheet of {SHEET_TILES}", ["preview", "--sheet", "{out}/s.png", "{lib}", "--size", "{n}",
                                                 "--samples", "1"]),
}
START = ["bake", "{src}", "-o", "{out}/m.exr", "--size", "16", "--samples", "1", "--engine", "numpy"]


def pixels(case: str, n: int) -> int:
    return n * n * (SHEET_TILES if case == "sheet" else 1)


def child(argv: list, root: Path = ROOT) -> tuple:
    """(exit status, peak RSS in bytes, stderr's last line) of ``python -m matc ARGV``
    with the matc of checkout ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root), MATC_BAKE_PROCESSES="1")
    p = subprocess.Popen([sys.executable, "-m", "matc", *argv], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=env, cwd=str(root))
    err = p.stderr.read().decode(errors="replace")
    p.stderr.close()
    if hasattr(os, "wait4"):
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        peak = usage.ru_maxrss
    else:                   # pragma: no cover - no wait4: the largest child so far
        p.wait()
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    # ru_maxrss is KiB on Linux, bytes on macOS
    peak = peak if sys.platform == "darwin" else peak * 1024
    last = err.strip().splitlines()[-1] if err.strip() else ""
    return p.returncode, peak, last


def measure(cases, sizes, tmp: Path, root: Path = ROOT) -> list:
    src = tmp / "veined.mat"
    src.write_text(MATERIAL)
    anim = tmp / "moving.mat"
    anim.write_text(_animated(MATERIAL))
    lib = tmp / "lib"
    lib.mkdir()
    for i in range(SHEET_TILES):
        (lib / f"m{i}.mat").write_text(MATERIAL.replace("material veined", f"material veined{i}"))
    fields = {"src": str(src), "anim": str(anim), "lib": str(lib)}
    rows = []
    out = tmp / "out"
    out.mkdir()
    rc, start, last = child([a.format(out=out, **fields) for a in START], root)
    assert rc == 0, last
    rows.append({"case": "start", "size": 0, "rc": rc, "peak": start})
    for case in cases:
        for n in sizes:
            argv = [a.format(out=out, n=n, **fields) for a in CASES[case][1]]
            rc, peak, last = child(argv, root)
            rows.append({"case": case, "size": n, "rc": rc, "peak": peak, "error": last if rc else "",
                         "pixels": pixels(case, n)})
            for f in out.iterdir():
                f.unlink()
    return rows


def report(rows: list) -> None:
    start = rows[0]["peak"]
    print(f"start (interpreter, imports, a 16x16 bake): {start / 2**20:.0f} MiB")
    print(f"{'case':<10} {'what':<38} {'size':>6} {'peak MiB':>9} {'B/pixel':>8} {'ratio':>6}")
    first: dict = {}
    for r in rows[1:]:
        what = CASES[r["case"]][0]
        if r["rc"] != 0:
            print(f"{r['case']:<10} {what:<38} {r['size']:>6}   refused (exit {r['rc']}): {r['error'][:90]}")
            continue
        above = max(0, r["peak"] - start)
        base = first.setdefault(r["case"], r["peak"])
        print(f"{r['case']:<10} {what:<38} {r['size']:>6} {r['peak'] / 2**20:9.0f} {above / r['pixels']:8.2f} "
              f"{r['peak'] / base:5.2f}x")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1024,2048,4096", help="sides, comma-separated (default 1024,2048,4096)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--json", action="store_true", help="the measurements as JSON")
    ap.add_argument("--matc", default=str(ROOT), help="the checkout whose matc is measured (default this one: "
                                                      "another gives the figures before a change)")
    args = ap.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case {unknown[0]} (cases: {', '.join(CASES)})")
    sizes = sorted(int(s) for s in args.sizes.split(",") if s)
    with tempfile.TemporaryDirectory() as tmp:
        rows = measure(cases, sizes, Path(tmp), Path(args.matc).resolve())
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        report(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
