"""Bake benchmarks (run: python bench/bench_bake.py [--quick]).

Prints:

1. wall time of a 2048x2048 bake of a noise + ramp + light stdlib material
   (matc/data/stdlib_materials/marble.mat: three Perlin octaves, a smooth ramp, direct
   and ambient light), float32, 1 sample: evaluation alone, and the whole
   ``bake_to_file`` to a half EXR;
2. the ratio to a naive per-point pure-Python evaluation of the same
   material (a recursive walk per point, scalar semantics, Python Perlin),
   timed on 64x64 and scaled up to 2048x2048; the naive values are also
   checked against the float64 numpy path;
3. peak RSS of a 16384x16384 ``matc bake`` (float32, half EXR), measured in a
   subprocess with getrusage.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from matc import ir, noise  # noqa: E402
from matc.engines.bands import BakeSettings, bake_array
from matc.run.set_baker import bake_to_file  # noqa: E402
from matc.compiler import compile_paths  # noqa: E402
from matc.ir.context import BakeContext  # noqa: E402
from matc.engines.evaluate import evaluate, output_root, plane_points  # noqa: E402
from matc.semantics.table import constant_value  # noqa: E402

MATERIAL = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"


# --------------------------------------------------------------------------- the naive evaluator

def _perlin_scalar(x, y, z):
    P = noise.PERM
    if not all(math.isfinite(c) for c in (x, y, z)):
        return math.nan
    x, y, z = (math.fmod(c, 256.0) for c in (x, y, z))
    fx, fy, fz = math.floor(x), math.floor(y), math.floor(z)
    xi, yi, zi = int(fx) & 255, int(fy) & 255, int(fz) & 255
    xf, yf, zf = x - fx, y - fy, z - fz
    fade = lambda t: t * t * t * (t * (t * 6 - 15) + 10)
    u, v, w = fade(xf), fade(yf), fade(zf)

    def grad(i, j, k, px, py, pz):
        h = P[(P[(P[i & 255] + j) & 255] + k) & 255]
        g = noise.GRADIENTS[h & 15]
        return g[0] * px + g[1] * py + g[2] * pz

    lerp = lambda t, a, b: a + t * (b - a)
    x0 = lerp(u, grad(xi, yi, zi, xf, yf, zf), grad(xi + 1, yi, zi, xf - 1, yf, zf))
    x1 = lerp(u, grad(xi, yi + 1, zi, xf, yf - 1, zf), grad(xi + 1, yi + 1, zi, xf - 1, yf - 1, zf))
    x2 = lerp(u, grad(xi, yi, zi + 1, xf, yf, zf - 1), grad(xi + 1, yi, zi + 1, xf - 1, yf, zf - 1))
    x3 = lerp(u, grad(xi, yi + 1, zi + 1, xf, yf - 1, zf - 1), grad(xi + 1, yi + 1, zi + 1, xf - 1, yf - 1, zf - 1))
    n = lerp(w, lerp(v, x0, x1), lerp(v, x2, x3))
    return min(1.0, max(-1.0, n))


def naive_value(material: ir.Material, root: int, u: float, v: float, ctx: BakeContext):
    """One point, the obvious way: recursion and Python floats."""
    frags = material.fragments
    memo: dict = {}

    def val(fid):
        if fid in memo:
            return memo[fid]
        f = frags[fid]
        if isinstance(f, ir.Color):
            r = f.rgb
        elif isinstance(f, ir.Geometry):
            layer = {"map_u": u, "map_v": v}
            r = tuple(layer.get(n, 0.0) for n in (f.layer_r, f.layer_g, f.layer_b))
        elif isinstance(f, ir.Noise):
            m = val(f.mapping)
            s = _perlin_scalar(*m)
            s = s * 0.5 + 0.5 if f.type == ir.NoiseType.PERLIN_ZERO_TO_ONE else s
            r = (s, s, s)
        elif isinstance(f, ir.Light):
            total = [0.0, 0.0, 0.0]
            fo = f.normal_falloff
            for light in ctx.lights:
                c = sum(a * b for a, b in zip(ctx.normal, light.vector))
                d = (1 - fo) * max(c, 0.0) + fo * (1 + c) * 0.25
                total = [t + lc * d for t, lc in zip(total, light.color)]
            r = tuple(t + a for t, a in zip(total, ctx.environment.color))
        else:
            ins = {i: val(i) for i in ir.links(f)}
            r = constant_value(f, ins)
        memo[fid] = r
        return r

    return val(root)


# --------------------------------------------------------------------------- measurements

def load():
    res = compile_paths([str(MATERIAL)])
    assert res.program is not None, res.diagnostics
    return res.program.materials[0]


def best_of(n, fn):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def peak_rss_of_bake(size: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "big.exr")
        code = ("import resource, sys, time; from matc.cli import main; t = time.perf_counter()\n"
                "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    rc = e.code\n"
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter() - t, rc)")
        r = subprocess.run([sys.executable, "-c", code, "bake", str(MATERIAL), "--size", str(size), "--quiet",
                            "-o", out], capture_output=True, text=True, cwd=str(ROOT))
        if r.returncode != 0 or not r.stdout.strip():
            raise SystemExit(f"bake failed: {r.stderr}")
        kib, seconds, rc = r.stdout.split()
        assert rc == "0", r.stderr
        return int(kib) / 1024.0, float(seconds)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke test")
    ap.add_argument("--rss-size", type=int, default=16384)
    args = ap.parse_args()
    size = 512 if args.quick else 2048
    m = load()
    ctx = BakeContext()
    s = BakeSettings(width=size, height=size, samples=1, precision="float32")
    bake_array(m, BakeSettings(width=64, height=64))      # warm up imports and caches
    t_eval = best_of(1 if args.quick else 3, lambda: bake_array(m, s))
    with tempfile.TemporaryDirectory() as d:
        t_file = best_of(1 if args.quick else 3, lambda: bake_to_file(m, s, os.path.join(d, "m.exr")))
    print(f"{MATERIAL.name} {size}x{size} float32 1 sample: evaluate {t_eval:.3f} s "
          f"({size * size / t_eval / 1e6:.1f} Mpoints/s), bake to half EXR {t_file:.3f} s")

    n = 64
    root = output_root(m, "color", "front")
    pts = plane_points(n, n, context=ctx, dtype=np.float64)
    t = time.perf_counter()
    naive = np.array([naive_value(m, root, float(uu), float(vv), ctx) for uu, vv in zip(pts["u"], pts["v"])])
    t_naive = time.perf_counter() - t
    ref = evaluate(m, points=pts, context=ctx, dtype=np.float64)
    err = float(np.abs(naive - ref).max())
    scaled = t_naive * (size * size) / (n * n)
    print(f"naive per-point Python: {t_naive:.3f} s for {n}x{n}, scaled to {size}x{size}: {scaled:.1f} s; "
          f"vectorised float32 is {scaled / t_eval:.0f}x faster (naive vs float64 path: max |diff| {err:.3g})")

    rss_size = 2048 if args.quick else args.rss_size
    rss, secs = peak_rss_of_bake(rss_size)
    print(f"matc bake {rss_size}x{rss_size} (half EXR): peak RSS {rss:.0f} MiB, {secs:.1f} s")


if __name__ == "__main__":
    main()
