"""Render the stdlib materials' previews and one texture set for the README gallery.

    python bench/make_gallery.py [--out docs/gallery] [--size 160] [--samples 9]

One PNG per material, named after it (matc-preview(1), THE GALLERY, says
which bitmaps and animation values the previews use), and marble's texture
set (albedo, normal, height, color: matc-bake(1), TEXTURE SETS) in
``set/``, baked under the key light the previews use.  Deterministic: running
it again without changes to matc or the stdlib rewrites the same bytes.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matc  # noqa: E402
from matc.diagnostics import MatcError  # noqa: E402
from matc.runtime.preview import render_gallery  # noqa: E402
from matc.report import format_text  # noqa: E402


SET_MATERIAL = ROOT / "stdlib_materials" / "marble.mat"
SET_MAPS = ("albedo", "normal", "height", "color")
#: The set is lit from the upper left, warm, over a cool sky, so that its
#: color map shows what albedo leaves out.
SET_CONTEXT = matc.ContextOptions(lights=["directional:-1,1,1.2:1.0,0.85,0.7"],
                                  environment="sky:0.25,0.3,0.4:0.05,0.05,0.05")
#: Marble's veins are 2% of the plane deep: 4x makes their relief readable at 160 pixels.
SET_NORMAL_STRENGTH = 4.0


def render_set(out_dir: str, size: int, samples: int) -> list:
    """marble's texture set, ``set/marble_{map}.png`` under ``out_dir``."""
    target = Path(out_dir) / "set"
    target.mkdir(parents=True, exist_ok=True)
    res = matc.bake_set(str(SET_MATERIAL), str(target / "{material}_{map}.png"), maps=SET_MAPS,
                        settings=matc.BakeSettings(width=size, height=size, samples=samples, engine="numpy"),
                        map_options=matc.MapOptions(normal_strength=SET_NORMAL_STRENGTH), context=SET_CONTEXT)
    if not res.ok:
        raise MatcError(res.diagnostics)
    return [m.path for ts in res.sets for m in ts.maps]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"))
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--samples", type=int, default=9)
    args = ap.parse_args(argv)
    try:
        written = render_gallery(args.out, size=args.size, samples=args.samples)
        written += render_set(args.out, args.size, args.samples)
    except MatcError as e:
        sys.stderr.write(format_text(list(e.diagnostics)))
        return 1
    for w in written:
        print(w)
    return 0


if __name__ == "__main__":
    sys.exit(main())
