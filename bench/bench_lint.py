#!/usr/bin/env python3
"""Lint speed, as issue 10 asks: prints numbers, asserts nothing.

  python bench/bench_lint.py [--files 1000] [--repeat 9]

1. One file, whole process: `matc lint` on marble.mat (cold: --no-cache;
   warm: its cache entry already there) against `mxvalidate` (MaterialX's
   validator, `pip install materialx`) on an equivalent MaterialX document,
   runs interleaved so both see the same machine.  Each figure is the median
   CPU time (user + system) of the child, which a loaded machine disturbs far
   less than wall time; the best wall time is printed beside it.
2. N generated stdlib-size files, each importing common.mat (beside them),
   in one `matc lint DIR` process: cold (--no-cache; the median wall and
   CPU time of five runs, and the best wall) and warm (a second run over a
   filled cache), with the number of cores.  Cold, lint forks one child a
   core after a warm-up (matc.system.forked); each takes the next of
   sixteen parts a child as it is free.  On the 2-core machine, loaded by
   other work (load average 2.5-3.7), interleaved with the tree before
   (nine runs each): median wall 1.60 -> 1.34 s, CPU 1.51 -> 1.31 s; at a
   lighter moment 0.90 -> 0.75 s.  What the load does not change: the whole
   command under callgrind, 1,000 files, ~8.6 -> ~7.5 G instructions over
   its processes (the parent's before the fork counted once), the slowest
   process ~4.8 -> ~4.2 G; one process over 200 of them 2.13 -> 1.97 G (the per-file
   work 7.8 -> 7.0 M instructions a file).  Where a cold run goes now
   (py-spy, every process): in the children the parse ~30 % of their time,
   the range analysis ~18 %, the lowering ~16 %; in the parent, before it
   forks, the imports (~45 % of its time, Lark's ~10 points of them) and
   reading the files.
3. What the lint path imports: numpy, OpenImageIO, and on a warm run lark.
"""
from __future__ import annotations

import argparse
import os
import random
import resource
import shutil
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TEMPLATE = '''# generated material {i}
import "common.mat"

material gen{i} {{
    n     = noise({noise}, uv_scaled({scale}))
    veins = ramp(n, channel: red, mode: {mode}) {{
        0.0: rgb({a}, {a}, 0.12)
        0.5: #d9d9cc
        1.0: rgb(1, 1, 1)
    }}
    shade = tint(veins, light(direct_and_ambient, falloff: {f}))
    gloss = reflection(falloff: 0.2) * {g}
    output color(front: shade + gloss, back: shade)
    output displacement(front: n * 0.02)
}}
'''

# matc/data/stdlib_materials/marble.mat in MaterialX: uv * 8 -> noise -> a two-colour
# ramp mixed to white by the noise -> surface colour; noise * 0.02 -> displacement.
MARBLE_MTLX = '''<?xml version="1.0"?>
<materialx version="1.39">
  <nodegraph name="NG_marble">
    <texcoord name="uv" type="vector2" />
    <multiply name="uv8" type="vector2">
      <input name="in1" type="vector2" nodename="uv" />
      <input name="in2" type="float" value="8.0" />
    </multiply>
    <noise2d name="n" type="float">
      <input name="texcoord" type="vector2" nodename="uv8" />
    </noise2d>
    <ramplr name="ramp_low" type="color3">
      <input name="valuel" type="color3" value="0.10, 0.10, 0.12" />
      <input name="valuer" type="color3" value="0.85, 0.85, 0.8" />
      <input name="texcoord" type="vector2" nodename="uv" />
    </ramplr>
    <mix name="veins" type="color3">
      <input name="fg" type="color3" value="1, 1, 1" />
      <input name="bg" type="color3" nodename="ramp_low" />
      <input name="mix" type="float" nodename="n" />
    </mix>
    <multiply name="disp" type="float">
      <input name="in1" type="float" nodename="n" />
      <input name="in2" type="float" value="0.02" />
    </multiply>
    <output name="base_color_out" type="color3" nodename="veins" />
    <output name="disp_out" type="float" nodename="disp" />
  </nodegraph>
  <standard_surface name="SR_marble" type="surfaceshader">
    <input name="base_color" type="color3" nodegraph="NG_marble" output="base_color_out" />
    <input name="specular_roughness" type="float" value="0.2" />
  </standard_surface>
  <displacement name="DS_marble" type="displacementshader">
    <input name="displacement" type="float" nodegraph="NG_marble" output="disp_out" />
  </displacement>
  <surfacematerial name="M_marble" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="SR_marble" />
    <input name="displacementshader" type="displacementshader" nodename="DS_marble" />
  </surfacematerial>
</materialx>
'''


def run(cmd, env):
    """(wall seconds, CPU seconds of the child, the process)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), p


def mxvalidate() -> list[str] | None:
    script = Path(sysconfig.get_path("scripts")) / "mxvalidate"
    if script.is_file():
        return [sys.executable, str(script)]
    try:
        import MaterialX  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "MaterialX._scripts.mxvalidate"]


def one_file(d: Path, env: dict, repeat: int) -> None:
    mat = d / "marble.mat"
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat", mat)
    mtlx = d / "marble.mtlx"
    mtlx.write_text(MARBLE_MTLX)
    matc = [sys.executable, "-m", "matc", "lint", "--isolated"]
    mx = mxvalidate()
    commands = {"matc lint (cold)": matc + ["--no-cache", str(mat)], "matc lint (warm)": matc + [str(mat)]}
    if mx:
        commands["mxvalidate"] = mx + [str(mtlx)]
    for cmd in commands.values():         # warm the page cache and the lint cache
        _, _, p = run(cmd, env)
        if p.returncode != 0 or "not a valid" in p.stdout:
            print(f"warning: {' '.join(cmd)} exited {p.returncode}: {p.stdout.strip()} {p.stderr.strip()}")
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in commands}
    for _ in range(repeat):
        for k, cmd in commands.items():
            wall, cpu, _ = run(cmd, env)
            times[k].append((wall, cpu))
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k:18} median CPU {cpu[k] * 1000:6.0f} ms, best wall {min(w for w, _ in v) * 1000:6.0f} ms")
    if mx:
        for k in ("matc lint (cold)", "matc lint (warm)"):
            print(f"ratio {k} / mxvalidate: {cpu[k] / cpu['mxvalidate']:.2f} (CPU); target <= 1.0")
    else:
        print("mxvalidate: not installed (pip install materialx) - no ratio")


def corpus(d: Path, env: dict, n: int) -> None:
    rnd = random.Random(1)
    top = d / "corpus"
    top.mkdir()
    # every file imports it, as the stdlib's materials do
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", top / "common.mat")
    for i in range(n):
        (top / f"gen{i:04}.mat").write_text(TEMPLATE.format(
            i=i, noise=rnd.choice(["perlin", "point", "perlin_signed"]), scale=rnd.randint(2, 16),
            mode=rnd.choice(["linear", "smooth", "square"]), a=round(rnd.random(), 3), f=round(rnd.random(), 3),
            g=round(rnd.random(), 3)))
    matc = [sys.executable, "-m", "matc", "lint", "--isolated"]
    colds = [run(matc + ["--no-cache", str(top)], env) for _ in range(5)]
    p = colds[-1][2]
    run(matc + [str(top)], env)          # fills the cache
    warm, _, q = run(matc + [str(top)], env)
    print(f"lint {n} files ({os.cpu_count()} cores): cold median {statistics.median(c[0] for c in colds):.2f} s "
          f"wall, CPU {statistics.median(c[1] for c in colds):.2f} s, best {min(c[0] for c in colds):.2f} s "
          f"(exit {p.returncode}); warm {warm:.2f} s (exit {q.returncode}); target <= 1 s")


def imports(d: Path, env: dict) -> None:
    probe = ("import sys, runpy; sys.argv = ['matc', 'lint', '--isolated', sys.argv[1]]\n"
             "try:\n    runpy.run_module('matc', run_name='__main__')\nexcept SystemExit:\n    pass\n"
             "print(*(int(m in sys.modules) for m in ('numpy', 'OpenImageIO', 'lark')), file=sys.stderr)")
    got = subprocess.run([sys.executable, "-c", probe, str(d / "marble.mat")], capture_output=True, text=True,
                         env=env).stderr.split()[-3:]
    yes = ["no", "yes"]
    print(f"imported by a warm `matc lint FILE`: numpy {yes[got[0] == '1']}, OpenImageIO {yes[got[1] == '1']}, "
          f"lark {yes[got[2] == '1']}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "MATC_NO_CACHE")}
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
        env["MATC_CACHE_DIR"] = str(d / "cache")
        # Byte-compile matc first, as an installed package is: with
        # PYTHONDONTWRITEBYTECODE set every run would recompile what it imports.
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "matc")], env=env, capture_output=True)
        # Run from the scratch directory: `python -m matc` looks in the current directory first.
        here = os.getcwd()
        os.chdir(d)
        try:
            one_file(d, env, args.repeat)
            corpus(d, env, args.files)
            imports(d, env)
        finally:
            os.chdir(here)


if __name__ == "__main__":
    main()
