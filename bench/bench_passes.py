"""Time each pass, and all of them in PIPELINE order, on generated graphs of
10k and 100k fragments; print a table and the 100k/10k ratio (linear would be
10x; the target is at most 11x).

    python bench/bench_passes.py [--repeat N] [--sizes 10000,100000]

The graphs mix every kind of work: constants to fold, identities to bypass,
clamp chains, duplicates to merge, dead branches to prune, surface fragments,
long chains (depth ~ size/10) and links back to random earlier blocks.  100k
fragments exceed the wire's 16-bit ids, so run_pipeline itself would stop at
validate (E209); the "all passes" row runs every pass of PIPELINE regardless.
"""
from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from matc.ir.fragments import (Blender, BlendType, Clamp, Color, Geometry, Light, LightType,  # noqa: E402
                     Material, Matrix, Noise, Output, Ramp, RampPoint, Texture)
from matc.passes import PIPELINE, run_pipeline  # noqa: E402

_RAMP = (RampPoint(0.0, 0.0, 0.0, 0.0), RampPoint(0.5, 1.0, 0.5, 0.25), RampPoint(1.0, 1.0, 1.0, 1.0))


def make_graph(size: int, seed: int = 1) -> Material:
    """About ``size`` fragments, in blocks of 16, each block joined to the running total."""
    rnd = random.Random(seed)
    frags: dict = {}
    nid = 0

    def add(f):
        nonlocal nid
        nid += 1
        frags[nid] = f
        return nid

    one = add(Color(1.0, 1.0, 1.0))
    total = add(Geometry("map_u", "map_v", ""))
    blocks = [total]
    while len(frags) < size - 4:
        k = rnd.randrange(8)
        uv = add(Geometry("map_u", "map_v", ""))                      # a duplicate of every other one
        c1 = add(Color(rnd.choice((0.25, 0.5, 2.0)), 0.5, float(k)))
        c2 = add(Color(0.5, 0.5, 0.5))
        const = add(Blender(BlendType.MULTIPLY, c1, c2))              # folds
        const = add(Clamp(True, 1.0, 1.0, 1.0, data=const))           # folds
        same = add(Blender(BlendType.MULTIPLY, uv, one))              # identity
        tex = add(Texture(7, "color_r", "color_g", "color_b", True, same))
        lit = add(Light(LightType(k % 6), 0.5))
        mixed = add(Blender(BlendType.FADE, tex, lit, const))
        cl = add(Clamp(True, 2.0, 2.0, 2.0, data=mixed))
        cl = add(Clamp(True, 1.5, 3.0, 1.0, data=cl))                 # clamp chain
        noise = add(Noise(mapping=rnd.choice(blocks)))                # a link back
        ramp = add(Ramp(mapping=noise, points=_RAMP))
        dead = add(Matrix(data=ramp))                                 # dead branch
        add(Blender(BlendType.ADD, dead, cl))                         # dead too
        total = add(Blender(BlendType.ADD, total, rnd.choice((cl, ramp))))
        blocks.append(total)
    add(Output("color", total, blocks[len(blocks) // 2]))
    add(Output("displacement", blocks[-2]))
    return Material(f"bench{size}", frags)


def _time(fn, arg, repeat: int):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(arg)
        best = min(best, time.perf_counter() - t)
    return best, out


def _baseline(m: Material):
    # Not a pass: one dict of per-fragment tuples, the least any pass does.  Its
    # ratio shows what the machine's memory hierarchy alone costs at 10x the size.
    return {fid: (f.span, f.name) for fid, f in m.fragments.items()}


def bench(size: int, repeat: int) -> dict:
    m = make_graph(size)
    rows: dict = {"(baseline)": _time(_baseline, m, repeat)[0]}
    cur = m
    total = 0.0
    for p in PIPELINE:
        t, out = _time(p.run, cur, repeat)
        label = p.name if p.name not in rows else p.name + " (2nd)"
        rows[label] = t
        total += t
        if p.kind == "transform":
            cur = out
    rows["all passes"] = total
    t = time.perf_counter()
    run_pipeline(m) if size <= 0xFFFE else None
    rows["run_pipeline"] = time.perf_counter() - t if size <= 0xFFFE else float("nan")
    rows["_sizes"] = (len(m.fragments), len(cur.fragments))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", default="10000,100000")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {n: bench(n, args.repeat) for n in sizes}
    names = [k for k in results[sizes[0]] if not k.startswith("_")]
    head = f"{'pass':<16}" + "".join(f"{f'{n} ms':>12}" for n in sizes)
    if len(sizes) >= 2:
        head += f"{'ratio':>8}"
    print(head)
    for k in names:
        line = f"{k:<16}" + "".join(f"{results[n][k] * 1000:>12.1f}" for n in sizes)
        if len(sizes) >= 2:
            line += f"{results[sizes[-1]][k] / results[sizes[0]][k]:>8.2f}"
        print(line)
    for n in sizes:
        before, after = results[n]["_sizes"]
        print(f"# {n}: {before} fragments in, {after} out")
    return 0


if __name__ == "__main__":
    sys.exit(main())
