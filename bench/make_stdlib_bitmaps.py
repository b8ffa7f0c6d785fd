"""Make the bitmaps the stdlib materials ship with, matc/data/stdlib_materials/bitmaps/.

    python bench/make_stdlib_bitmaps.py [--out matc/data/stdlib_materials/bitmaps]

A texture's bitmap node N that no scene or --bitmap binds is read from
bitmaps/N.png beside the material (matc.run.default_bitmaps); these are
the stdlib's: 4.png, an 8 x 8 checker board (checker.mat), and 7.png, a
32 x 32 speckled stone (lod.mat).  Deterministic: running it again writes the
same bytes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from matc.run.preview import write_image  # noqa: E402

OUT = ROOT / "matc" / "data" / "stdlib_materials" / "bitmaps"


def board() -> np.ndarray:
    cells = (np.add.outer(np.arange(8), np.arange(8)) % 2).astype(np.float64)
    return np.where(cells[..., None] == 0, np.array([0.85, 0.82, 0.70]), np.array([0.10, 0.12, 0.20]))


def stone() -> np.ndarray:
    rng = np.random.default_rng(7)
    grain = rng.random((32, 32))
    # a box blur that wraps, so the stone tiles
    grain = (grain + np.roll(grain, 1, 0) + np.roll(grain, 1, 1) + np.roll(grain, (1, 1), (0, 1))) / 4
    return np.stack([0.45 + 0.35 * grain, 0.42 + 0.30 * grain, 0.38 + 0.25 * grain], axis=2)


BITMAPS = {4: board, 7: stone}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(OUT))
    out = Path(ap.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    for node, make in sorted(BITMAPS.items()):
        path = out / f"{node}.png"
        write_image(make(), str(path))
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
