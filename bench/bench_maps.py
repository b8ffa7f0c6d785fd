"""A texture set against separate bakes, in one run.

    python bench/bench_maps.py [--size 2048] [--samples 1]

Bakes a noise + ramp + light material's four maps (albedo, normal, height,
color) to PNGs once as one set (matc.bake_set: one evaluation per band) and
once as four single-map sets, each in a child process of its own, so its
peak memory (ru_maxrss) is its own; prints each time, the ratio (target
<= 0.5x) and the peak memory, and the ratio of the same bakes to memory (no
PNG encoding).  Both sides use the numpy engine.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

MATERIAL = """material veined {
    uv    = geometry("map_u", "map_v", "")
    n     = noise(perlin, uv * 8)
    veins = ramp(n, channel: red, mode: smooth) {
        0.0: rgb(0.10, 0.10, 0.12)
        0.5: rgb(0.85, 0.85, 0.80)
        1.0: rgb(1, 1, 1)
    }
    output color(front: veins * light(direct_and_ambient, falloff: 0.1))
    output displacement(front: n * 0.02)
}
"""
MAPS = ("albedo", "normal", "height", "color")

CHILD = """
import json, resource, sys, time
sys.path.insert(0, {root!r})
import matc
maps, size, samples, out = json.loads(sys.argv[1])
settings = matc.BakeSettings(width=size, height=size, samples=samples, engine="numpy")
def cpu():
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime
t0, c0 = time.perf_counter(), cpu()
res = matc.bake_set(matc.Source({material!r}, "veined.mat"), out, maps=maps, settings=settings)
seconds, cpu_seconds = time.perf_counter() - t0, cpu() - c0
assert res.ok, res.diagnostics
print(json.dumps({{"seconds": seconds, "cpu_seconds": cpu_seconds,
                  "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}}))
"""


def run(maps, size, samples, out, material: str = MATERIAL, env=None) -> dict:
    """One bake of ``maps`` of ``material`` in a child process (``env``: its environment): its
    seconds, CPU seconds (its own: not those of band worker processes) and peak memory."""
    code = CHILD.format(root=str(ROOT), material=material)
    done = subprocess.run([sys.executable, "-c", code, json.dumps([list(maps), size, samples, out])],
                          capture_output=True, text=True, check=True, env=env)
    return json.loads(done.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--samples", type=int, default=1)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        pattern = str(Path(tmp) / "{material}_{map}.png")
        together = run(MAPS, args.size, args.samples, pattern)
        apart = [run((m,), args.size, args.samples, pattern) for m in MAPS]
    # the same without files: what sharing the evaluation saves, the PNG encoding (the same work on
    # both sides) left out
    bare = run(MAPS, args.size, args.samples, None)["seconds"]
    bare_apart = sum(run((m,), args.size, args.samples, None)["seconds"] for m in MAPS)
    separate = sum(r["seconds"] for r in apart)
    print(f"{args.size}x{args.size}, {args.samples} sample(s), maps {', '.join(MAPS)} (numpy engine)")
    print(f"  one set            {together['seconds']:8.2f} s   peak {together['maxrss_kib'] / 1024:7.1f} MiB")
    for m, r in zip(MAPS, apart):
        print(f"  {m:<18} {r['seconds']:8.2f} s   peak {r['maxrss_kib'] / 1024:7.1f} MiB")
    print(f"  four separate      {separate:8.2f} s   peak {max(r['maxrss_kib'] for r in apart) / 1024:7.1f} MiB")
    print(f"  ratio set / separate: {together['seconds'] / separate:.2f}x (target <= 0.5x)")
    print(f"  without files: set {bare:.2f} s, separate {bare_apart:.2f} s, ratio {bare / bare_apart:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
