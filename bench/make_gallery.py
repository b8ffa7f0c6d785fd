"""Render the stdlib materials' previews for the README gallery.

    python bench/make_gallery.py [--out docs/gallery] [--size 160] [--samples 9]

One PNG per material, named after it (matc-preview(1), THE GALLERY, says
which bitmaps and animation values the previews use).  Deterministic: running
it again without changes to matc or the stdlib rewrites the same bytes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from matc.diagnostics import MatcError  # noqa: E402
from matc.runtime.preview import render_gallery  # noqa: E402
from matc.report import format_text  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"))
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--samples", type=int, default=9)
    args = ap.parse_args(argv)
    try:
        written = render_gallery(args.out, size=args.size, samples=args.samples)
    except MatcError as e:
        sys.stderr.write(format_text(list(e.diagnostics)))
        return 1
    for w in written:
        print(w)
    return 0


if __name__ == "__main__":
    sys.exit(main())
