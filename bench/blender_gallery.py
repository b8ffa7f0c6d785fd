"""The gallery as an engine shows it: each stdlib material's glTF package rendered in Blender.

    python bench/blender_gallery.py [--out docs/gallery] [--size 160] [--samples 64] [--bake-size 1024]
                                    [--blender blender] [--only NAME ...] [--keep DIR]

Needs Blender (Debian 12: ``apt-get install -y --no-install-recommends blender python3-numpy``;
the glTF importer needs numpy).  For each material of every file in matc/data/stdlib_materials/
it bakes the glTF package (``matc bake --gltf``: base colour or albedo, orm, specular,
transmission and normal where the material has them; PNG maps) at --bake-size (1024: the
stdlib's finest patterns, brushed metal's streaks and car paint's flakes at 120 to 400 cycles a
unit, alias into grain in a smaller map), then one Blender process (bench/blender_scene.py)
imports each package with Blender's own glTF importer and renders its material on a sphere in
matc's preview scene: its studio environment, its two lights (for the diffuse part only) and its
checker backdrop (which only the camera and refraction see), with Cycles on the CPU (--samples,
--size pixels; denoised where Blender has OpenImageDenoise, which Debian 12's has not), written
as linear EXR.  The sheet, ``OUT/engines_blender.png``, shows each material's matc preview
(OUT/NAME.png, from bench/make_gallery.py) on the left of its Blender render, which the
preview's own OpenColorIO transform (ACES 2.0 SDR, matc.imageio.tonemap) maps to the display,
labelled with its name.  A material that matc cannot package (no albedo map, say) is listed on
stderr and left out of the sheet.  Run by hand, not in CI: about 2.5 CPU minutes at the
defaults (Blender 3.4.1).  Cycles' noise is seeded, but Blender's renders are not promised to
be the same bytes across Blender versions or machines.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import matc  # noqa: E402
from matc.diagnostics import Severity  # noqa: E402
from matc.report import format_text  # noqa: E402

STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
ENVIRONMENT = ROOT / "matc" / "data" / "environments" / "studio.exr"
SCENE = Path(__file__).resolve().parent / "blender_scene.py"
SHEET = "engines_blender.png"
COLUMNS = 4
#: How long one Blender process may take for the whole gallery (it is minutes).
BLENDER_TIMEOUT = 3600


def bake_packages(work: Path, size: int, only) -> tuple[list, list]:
    """Each stdlib material's glTF package in ``work``: (packages, problems)."""
    packages, problems = [], []
    for src in sorted(STDLIB.glob("*.mat")):
        if only and src.stem not in only:       # each stdlib file holds the material it is named after
            continue
        if src.name == "common.mat":            # the functions the others import: no material
            continue
        res = matc.bake_set(str(src), str(work / "{material}_{map}.png"), maps=(),
                            settings=matc.BakeSettings(width=size, height=size, samples=4, engine="numpy"),
                            packages={"gltf": str(work / "{material}.gltf")})
        errors = [d for d in res.diagnostics if d.level == Severity.ERROR]
        if errors:
            problems.append(f"{src.name}: {format_text(errors, sources=getattr(res, 'sources', None))}".rstrip())
            continue
        packages += [str(work / f"{ts.material}.gltf") for ts in res.sets]
    return packages, problems


def render(blender: str, packages: list, out: Path, size: int, samples: int) -> None:
    cmd = [blender, "-b", "--factory-startup", "-noaudio", "--python", str(SCENE), "--",
           "--environment", str(ENVIRONMENT), "--size", str(size), "--samples", str(samples), str(out), *packages]
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=BLENDER_TIMEOUT)
    missing = [p for p in packages if not (out / f"{Path(p).stem}.exr").is_file()]
    if done.returncode != 0 or missing:
        tail = "\n".join(done.stdout.splitlines()[-30:])
        raise SystemExit(f"blender_gallery: Blender failed (exit {done.returncode}; no render of "
                         f"{', '.join(Path(p).stem for p in missing) or 'none missing'}):\n{tail}")


def _read_pixels(path: Path, size: int, pixel_type) -> np.ndarray:
    """``path``'s pixels (size, size, channels), resized where it is another size."""
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise SystemExit(f"blender_gallery: cannot read {path}: {buf.geterror()}")
    if (buf.spec().width, buf.spec().height) != (size, size):
        buf = oiio.ImageBufAlgo.resize(buf, roi=oiio.ROI(0, size, 0, size, 0, 1, 0, buf.nchannels))
    return np.asarray(buf.get_pixels(pixel_type)).reshape(size, size, -1)


def read_rgb(path: Path, size: int) -> np.ndarray:
    """``path`` as (size, size, 3) uint8 display values (resized where it is another size)."""
    import OpenImageIO as oiio
    px = _read_pixels(path, size, oiio.UINT8)
    return px[..., :3] if px.shape[2] >= 3 else np.repeat(px[..., :1], 3, axis=2)


def read_rendered(path: Path, size: int) -> np.ndarray:
    """Blender's linear render through the display transform matc's previews use: (size, size, 3) uint8."""
    import OpenImageIO as oiio
    from matc.imageio.tonemap import DisplayTransform
    return DisplayTransform().apply(_read_pixels(path, size, oiio.FLOAT)[..., :3])


def sheet(names: list, previews: Path, renders: Path, size: int, path: Path) -> None:
    """matc's preview | Blender's render, per material, labelled, COLUMNS pairs across."""
    import OpenImageIO as oiio
    from matc.run.preview import SHEET_BACKGROUND, draw_labels, sheet_layout
    tile = (2 * size, size)
    layout = sheet_layout(len(names), tile, COLUMNS)
    canvas = np.full((layout["height"], layout["width"], 3), round(SHEET_BACKGROUND * 255), np.uint8)
    for name, (x, y) in zip(names, layout["origins"]):
        own = previews / f"{name}.png"
        if own.is_file():
            canvas[y:y + size, x:x + size] = read_rgb(own, size)
        canvas[y:y + size, x + size:x + 2 * size] = read_rendered(renders / f"{name}.exr", size)
    canvas = draw_labels(canvas, [f"{n}: matc | Blender" for n in names], layout, tile)
    spec = oiio.ImageSpec(layout["width"], layout["height"], 3, oiio.UINT8)
    spec.attribute("matc:sheet", " ".join(names))
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec) or not out.write_image(np.ascontiguousarray(canvas)):
        raise SystemExit(f"blender_gallery: cannot write {path}: {oiio.geterror()}")
    out.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"))
    ap.add_argument("--size", type=int, default=160, help="each render's side, pixels")
    ap.add_argument("--samples", type=int, default=64, help="Cycles samples a pixel")
    ap.add_argument("--bake-size", type=int, default=1024,
                    help="the packages' maps, pixels a side (smaller aliases the finest streaks and flakes into grain)")
    ap.add_argument("--blender", default="blender")
    ap.add_argument("--only", nargs="*", help="just these materials")
    ap.add_argument("--keep", help="bake and render into this folder and keep it (default: a temporary one)")
    args = ap.parse_args(argv)
    if shutil.which(args.blender) is None:
        print(f"blender_gallery: no {args.blender} on the PATH (apt-get install blender python3-numpy)",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="matc-blender-") as scratch:
        work = Path(args.keep) if args.keep else Path(scratch)
        (work / "renders").mkdir(parents=True, exist_ok=True)
        packages, problems = bake_packages(work, args.bake_size, args.only)
        for p in problems:
            print(f"blender_gallery: left out: {p}", file=sys.stderr)
        if not packages:
            print("blender_gallery: no package to render", file=sys.stderr)
            return 1
        render(args.blender, packages, work / "renders", args.size, args.samples)
        names = [Path(p).stem for p in packages]
        sheet(names, out, work / "renders", args.size, out / SHEET)
    print(out / SHEET)
    return 0


if __name__ == "__main__":
    sys.exit(main())
