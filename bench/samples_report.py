"""What ``matc bake --samples auto`` chooses for each stdlib material, and the
error it measured (numbers only; nothing here is a test).

    python bench/samples_report.py [--size 1024] [--format png|png16|exr]

Bakes nothing to disk: for each material of matc/data/stdlib_materials/ (with the
bitmaps they ship bound where one is read) it runs the choice that a bake of
--size to a --format file makes, and prints the samples, the largest error in
output steps, whether the target (below 0.5) was met, the counts tried, and
the seconds the choice took.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--format", choices=("png", "png16", "exr"), default="png")
    args = ap.parse_args()
    from matc.compiler import compile_paths
    from matc.run import sampling
    from matc.engines.bands import BakeSettings
    from matc.ir.context import BakeContext
    from matc.run.inputs import source_bitmaps
    kind, bits = ("png", 16) if args.format == "png16" else (args.format, None)
    print(f"--samples auto at {args.size}x{args.size}, {args.format}")
    print(f"{'material':16} {'samples':>7} {'error (steps)':>13} {'met':>4} {'seconds':>8}  tried")
    for path in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")):
        prog = compile_paths([str(path)]).program
        for mat in (prog.materials if prog else ()):
            ctx = BakeContext(bitmaps=source_bitmaps(str(path), None, [mat]))
            st = BakeSettings(width=args.size, height=args.size)
            enc = sampling.encoding_for(kind, bits, role=st.role)
            t0 = time.perf_counter()
            c = sampling.choose_samples(mat, st, ctx, enc)
            secs = time.perf_counter() - t0
            tried = " ".join(f"{n}:{e:.3g}" for n, e in c.tried)
            print(f"{mat.name:16} {c.samples:7d} {c.error_steps:13.3g} {'yes' if c.met else 'no':>4} "
                  f"{secs:8.2f}  {tried}")


if __name__ == "__main__":
    main()
