"""A full physically based texture set against the albedo map alone, in one run.

    python bench/bench_pbr.py [--size 2048] [--samples 1] [--repeat 1] [--material FILE]

Bakes a material that is lit and reflects (by default a noise + ramp stone
whose light and two reflections are weighed by a noise mask, so every
derived map varies; --material: a .mat file's first material) once its
albedo alone and once the set albedo, normal, height, roughness, metallic
and orm (matc.bake_set: the lobe weights are fragments planned once and
evaluated in the one walk with the other maps; matc.run.pbr), each in a
child process of its own (bench_maps's; band worker processes off, so that
its CPU seconds are the bake's), to PNG files and to memory, and
prints the wall and CPU times and their ratios (target <= 2x).  To files the set also
encodes six PNGs instead of one (about 0.2 to 0.7 s a megapixel each on
one core), which no sharing of the evaluation saves; to memory the ratio is
the evaluation's.  --repeat takes the best of several runs of each, the
albedo's and the set's in turns (the same load on a shared machine), and
with more than one, the median of each turn's ratio, which a loaded
machine moves less than the ratio of the quickest of each.

Where the time goes (2048², CPU s in one process on a two-core host at a
load of 3 to 4, each figure about 1.5x a quiet moment's): the albedo alone
0.85 to 0.89, its walk of the graph 0.63 to 0.66 on the calling thread and
its PNG 0.21 to 0.23 (0.09 of it the sRGB conversion) on the writer thread.
The set's calling thread only walks the graph (0.95 to 1.17: every root,
the lobe weights' variants, the normal's ring of samples, the heights
spooled); its writer thread (0.78 to 0.96) makes the derived maps and the
normal's slopes (matc.run.map_bands.Band, ~0.12) and converts and encodes
five PNGs (albedo 0.21, normal 0.14, ORM 0.14, metallic 0.08, roughness
0.05); the 16-bit height's PNG (0.21) is encoded last, once its range is
known, on a writer thread of its own, its rows converted on the calling
thread beside it.  On two free cores the set's wall time is then about its
walk plus the height's encoding, against the albedo's walk (by the threads'
CPU seconds, 1.7 to 2.0x in interleaved runs at that load).  To
files the CPU ratio stays above 2x: the five data maps' PNGs alone are half
the albedo's whole bake again, which no sharing of the evaluation saves, and
on a host whose other work leaves the bake one core the wall ratio is the
CPU's.  Walking the lobe weights' own fragments on the writer thread too
(those only derived maps read) was measured and not taken: that thread
became the slower of the two, and the GIL between two threads of numpy
calls cost more CPU than it moved.
At zlib level 1 instead of 4 (files.PNG_ZLIB_LEVEL) the five data maps'
PNGs would encode in about 70% of the CPU, 19% to 43% larger (this
stone's maps), the same pixels: not done, the files' size being what the
level was chosen for (the 16-bit height alone: levels 1 and 2 about 0.75x
its CPU, 12% to 19% larger; 3 no quicker than 4).  Another libpng filter
than Up (Sub, Avg, Paeth, a choice per row of two or all five) is not both
quicker, past the timing's noise, and no larger for this stone's albedo,
normal, height and ORM;
metallic alone is both with Sub (10%, 12% smaller) and roughness quicker
but 9% larger: one map of one material, so every PNG keeps Up.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_maps  # noqa: E402  (this directory's, for its child process)

MATERIAL = """material polished {
    uv    = geometry("map_u", "map_v", "")
    n     = noise(perlin, uv * 8)
    stone = ramp(n, channel: red, mode: smooth) {
        0.0: rgb(0.10, 0.10, 0.12)
        0.5: rgb(0.85, 0.85, 0.80)
        1.0: rgb(1, 1, 1)
    }
    mask  = noise(perlin, uv * 3)
    shine = mix(reflection(falloff: 0.1) * rgb(1.0, 0.7, 0.2), reflection(falloff: 0.5), mask)
    output color(front: mix(stone * light(direct_and_ambient, falloff: 0.1), shine, mask))
    output displacement(front: n * 0.02)
}
"""
FULL = ("albedo", "normal", "height", "roughness", "metallic", "orm")


def best_pair(args, out, material) -> tuple:
    """((wall, CPU) of the albedo alone, (wall, CPU) of the full set, (wall, CPU) the median of
    each turn's ratio): the quickest of --repeat bakes of each, taken in turns (albedo, set, albedo,
    set...) so both see the same load.  On a loaded host a quickest bake of one kind may fall on a
    quiet moment the other's never did; a turn's two bakes see much the same load, so the median of
    the turns' ratios moves less."""
    # band workers off: every band in the child itself, so its CPU seconds are the whole bake's
    env = {**os.environ, "MATC_BAKE_PROCESSES": "1"}
    runs: dict = {"albedo": [], "full": []}
    for _ in range(args.repeat):
        for name, maps in (("albedo", ("albedo",)), ("full", FULL)):
            runs[name].append(bench_maps.run(maps, args.size, args.samples, out, material=material, env=env))
    best = tuple((min(r["seconds"] for r in runs[n]), min(r["cpu_seconds"] for r in runs[n]))
                 for n in ("albedo", "full"))
    turns = list(zip(runs["albedo"], runs["full"]))
    return (*best, tuple(statistics.median(f[k] / a[k] for a, f in turns) for k in ("seconds", "cpu_seconds")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--samples", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--material", help="a .mat file (imports resolved beside it); default: the built-in stone")
    args = ap.parse_args(argv)
    material = MATERIAL
    if args.material:
        path = Path(args.material).resolve()
        material = path.read_text().replace('import "', f'import "{path.parent.as_posix()}/')
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for where, out in (("files", str(Path(tmp) / "{material}_{map}.png")), ("memory", None)):
            times[where] = best_pair(args, out, material)
    print(f"{args.size}x{args.size}, {args.samples} sample(s), numpy engine, "
          f"{args.material or 'the built-in stone'}")
    print(f"  maps: {', '.join(FULL)}; wall (CPU) seconds; CPU says more on a loaded machine")
    for where, (albedo, full, turns) in times.items():
        print(f"  to {where:<7} albedo alone {albedo[0]:7.2f} s ({albedo[1]:7.2f})   full set {full[0]:7.2f} s "
              f"({full[1]:7.2f})   ratio {full[0] / albedo[0]:.2f}x ({full[1] / albedo[1]:.2f}x; target <= 2x)"
              + (f"   turns' median {turns[0]:.2f}x ({turns[1]:.2f}x)" if args.repeat > 1 else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
