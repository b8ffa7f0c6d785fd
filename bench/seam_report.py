"""The seam of each stdlib material baked --tileable (run: python bench/seam_report.py [--size 128]).

For every stdlib material and output (color, and displacement where it has
one), front side, bakes it with and without --tileable (numpy engine, 1
sample, the default bake context; the gallery's bitmaps for the textured
ones) and prints the seam measure of matc.run.seam: the largest
difference across the wrap (last column against first, last row against
first) over the largest difference of neighbouring pixels inside, so 1 or
less means the wrap is no larger than any step inside the texture.  Then,
for each material the tiling analysis says cannot tile (W720) or had to
adjust (W721), the diagnostics' messages.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from matc import api  # noqa: E402
from matc.engines.bands import BakeSettings  # noqa: E402
from matc.run.seam import seam  # noqa: E402

STDLIB = ROOT / "matc" / "data" / "stdlib_materials"


def _bake(path: Path, label: str, size: int, tileable: bool):
    settings = BakeSettings(label=label, width=size, height=size, engine="numpy", tileable=tileable)
    return api.bake_texture(str(path), None, settings=settings)     # with the bitmaps the stdlib ships


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    args = ap.parse_args(argv)
    rows, notes = [], []
    for path in sorted(STDLIB.glob("*.mat")):
        for label in ("color", "displacement"):
            tiled = _bake(path, label, args.size, True)
            if tiled.pixels is None:
                continue            # no such output (common.mat has no material)
            plain = _bake(path, label, args.size, False)
            t, p = seam(tiled.pixels), seam(plain.pixels)
            codes = sorted({d.code for d in tiled.diagnostics if d.code in ("W720", "W721")})
            verdict = "cannot tile" if "W720" in codes else "adjusted" if codes else "tiles"
            rows.append((f"{tiled.material} {label}", verdict, t, p))
            notes.extend(f"{tiled.material} {label}: {d.code} {d.message}"
                         for d in tiled.diagnostics if d.code in ("W720", "W721"))
    print(f"seam = max wrap difference / max neighbour difference, {args.size}x{args.size}, numpy, 1 sample")
    print(f"{'material output':28} {'analysis':12} {'--tileable':>22} {'plain':>22}")
    for name, verdict, t, p in rows:
        print(f"{name:28} {verdict:12} {t.ratio:7.3f} ({t.wrap:.4f}/{t.inside:.4f}) "
              f"{p.ratio:7.3f} ({p.wrap:.4f}/{p.inside:.4f})")
    for line in notes:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
