"""Material previews: a lit, cut-away sphere over a checker backdrop.

The scene (all of it documented in matc-preview(1)):

* An orthographic camera looks along -z; the image spans [-VIEW_HALF,
  VIEW_HALF] in x (rightwards) and y (upwards).  The viewer direction is
  (0, 0, 1) everywhere and the camera frame is the world frame, so the view
  fragment sees the shading normal unchanged.
* A unit sphere at the origin.  Per point: position p = the sphere point,
  normal = p, u = 0.5 + atan2(x, z) / 2pi (0.5 faces the camera, growing
  rightwards), v = 0.5 + asin(y) / pi (growing upwards); the layers map_u,
  map_v and vertex read these, as on the bake plane.
* Two-sided materials (an output with both a front and a back link) are cut
  open: the octant x > 0, y > 0, z > 0 of the sphere is removed, so the upper
  right quarter of the disc shows the inside of the far hemisphere, which is
  the back face: it is shaded with the back side, normal -p (towards the
  viewer).  Everywhere else the near hemisphere shows the front.  A material
  with only a front is drawn whole; one with only a back shows its inside
  wherever the (missing) front would be.  ``cutaway`` forces either way.
* Behind the sphere, a checker backdrop on the plane z = BACKDROP_Z, seen
  straight on: CHECKER_CELLS cells across the image.
* Compositing: the material's output colour is the surface's colour and is
  opaque; transparency is the transparency fragment's business.  Each
  transparency fragment is replaced, for the preview only, by the checker
  colour its refracted ray meets: the evaluator's own refraction formula
  (eta = 1/ior, total internal reflection mirrors the ray) traced from the
  surface point to the backdrop plane, mixed with the checker's mean colour by
  normal_falloff (the evaluator's blur rule).  Rays that never reach the
  backdrop see its mean colour.  So clear glass (ior 1) shows the checker
  exactly as around the sphere, and a higher ior bends it.  Reflection and
  ambient light still see the context's environment.
* Lights (unless the context gives others): a key light from the upper left
  front and a weaker light from behind, so that back-lit (back_*) lights
  show on the inside; the uniform environment of the bake context (0.2).
* Antialiasing: ``samples`` (a square) stratified samples per pixel, box
  filtered.  NaN pixels are drawn magenta so that they cannot hide.

PNG output is 8-bit sRGB; EXR is linear half float.  Output bytes depend
only on the inputs (no time stamps), and files are written atomically.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional

import numpy as np

from matc import __version__
from matc.system.atomic import atomic_path, write_error
from matc.runtime.context import BakeContext, LightSource, normalize
from matc.diagnostics import MatcError, diag
from matc.runtime.evaluate import evaluate, image_size_problems, needed, output_root, sample_offsets
from matc.ir.fragments import Geometry, Material, Transparency
from matc.limits import MAX_PREVIEW_SIZE

VIEW_HALF = 1.15            # half the image's extent in world units: a margin around the sphere
CHECKER_CELLS = 8           # checker cells across the image
CHECKER_LIGHT = (0.60, 0.60, 0.60)   # linear
CHECKER_DARK = (0.25, 0.25, 0.25)
CHECKER_MEAN = tuple((a + b) / 2 for a, b in zip(CHECKER_LIGHT, CHECKER_DARK))
BACKDROP_Z = -2.0
NAN_COLOR = (1.0, 0.0, 1.0)
BAND_SAMPLES = 1 << 18      # samples evaluated at once (memory stays bounded at any size)
MAX_SIZE = MAX_PREVIEW_SIZE

#: The preview's own lights, used when the context still has the bake default.
PREVIEW_LIGHTS = (
    LightSource("directional", normalize((-0.5, 0.6, 0.65)), (0.8, 0.8, 0.8)),
    LightSource("directional", normalize((0.4, 0.3, -0.85)), (0.4, 0.4, 0.4)),
)

PRECISIONS = {"float32": np.float32, "float64": np.float64}
CUTAWAY = ("auto", "always", "never")


@dataclass(frozen=True)
class PreviewSettings:
    size: int = 256                  # the width, and the height unless height is given
    samples: int = 4
    output: str = "color"
    precision: str = "float32"
    cutaway: str = "auto"
    height: Optional[int] = None

    @property
    def shape(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.size, self.size if self.height is None else self.height

    def check(self) -> None:
        bad = image_size_problems(*self.shape, self.samples, MAX_SIZE)
        if self.precision not in PRECISIONS:
            bad.append(f"precision must be float32 or float64, not '{self.precision}'")
        if self.cutaway not in CUTAWAY:
            bad.append(f"cutaway must be one of {', '.join(CUTAWAY)}, not '{self.cutaway}'")
        if bad:
            raise MatcError([diag("E901", m) for m in bad])
        sample_offsets(self.samples)


def preview_context(context: Optional[BakeContext] = None) -> BakeContext:
    """The context a preview evaluates in: ``context`` with the preview's lights
    where it still has the bake default (one light head-on, which would leave
    a sphere flat)."""
    context = context or BakeContext()
    if tuple(context.lights) == BakeContext().lights:
        context = context.replace(lights=PREVIEW_LIGHTS)
    return context


def sides(material: Material, output: str) -> tuple[bool, bool]:
    """Whether ``output`` has a (front, back) link; E701 when there is no such output."""
    outs = [o for _, o in material.outputs() if o.label == output]
    if not outs:
        output_root(material, output, "front")     # raises the evaluator's own E701
    out = outs[-1]
    return (out.front is not None and out.front in material.fragments,
            out.back is not None and out.back in material.fragments)


# --------------------------------------------------------------------------- scene geometry


def checker(x, y):
    """The backdrop's linear colour at world (x, y): (N, 3) float64."""
    cell = 2.0 * VIEW_HALF / CHECKER_CELLS
    with np.errstate(all="ignore"):
        ix = np.floor(np.asarray(x, dtype=np.float64) / cell)
        iy = np.floor(np.asarray(y, dtype=np.float64) / cell)
        ok = np.isfinite(ix) & np.isfinite(iy)
        light = ok & (np.mod(np.where(ok, ix + iy, 0.0), 2.0) == 0.0)
    out = np.where(light[:, None], np.asarray(CHECKER_LIGHT), np.asarray(CHECKER_DARK))
    return np.where(ok[:, None], out, np.asarray(CHECKER_MEAN))


def sample_grid(size: int, samples: int, rows: tuple[int, int], height: Optional[int] = None):
    """World (x, y) of every sample of pixel rows ``rows`` of a ``size`` wide
    (by ``height``, default square) image, ordered by row, column, then sample
    (so a reshape to (rows, size, samples) box-filters).  The view spans
    2 VIEW_HALF across the shorter side, centred; a square's grid is exactly
    what it always was (the aspect factors are 1.0)."""
    height = size if height is None else height
    short = min(size, height)
    off = sample_offsets(samples)
    k = len(off)
    y0, y1 = rows
    xs = (np.arange(size, dtype=np.float64)[:, None] + off[None, :]) / size      # (W, k)
    ys = (np.arange(y0, y1, dtype=np.float64)[:, None] + off[None, :]) / height  # (R, k)
    nr = y1 - y0
    x = np.broadcast_to(xs[None, :, None, :], (nr, size, k, k)).reshape(-1)
    y = np.broadcast_to(ys[:, None, :, None], (nr, size, k, k)).reshape(-1)
    return (2.0 * x - 1.0) * (VIEW_HALF * (size / short)), (1.0 - 2.0 * y) * (VIEW_HALF * (height / short))


def classify(x, y, front: bool, back: bool, cut: bool):
    """Per sample: 0 backdrop, 1 front (near hemisphere), 2 back (far hemisphere's inside)."""
    r2 = x * x + y * y
    inside = r2 < 1.0
    near = inside & front
    if cut:
        near &= ~((x > 0.0) & (y > 0.0))
    far = inside & ~near & back
    return np.where(near, 1, np.where(far, 2, 0)).astype(np.int8)


def surface_points(x, y, which: str, dtype) -> dict:
    """The evaluator's points for sphere samples at world (x, y): the near
    hemisphere's front or the far hemisphere's back (normal flipped inwards)."""
    dt = np.dtype(dtype)
    z = np.sqrt(np.maximum(1.0 - (x * x + y * y), 0.0))
    if which == "back":
        z = -z
    p = np.stack([x, y, z], axis=1)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    u = 0.5 + np.arctan2(p[:, 0], p[:, 2]) / (2.0 * math.pi)
    v = 0.5 + np.arcsin(np.clip(p[:, 1], -1.0, 1.0)) / math.pi
    n = -p if which == "back" else p
    pos = p.astype(dt)
    normal = n.astype(dt)
    return {"u": u.astype(dt), "v": v.astype(dt), "position": pos, "normal": normal,
            "eye": (dt.type(0.0), dt.type(0.0), dt.type(1.0)), "view": normal}


def _refract(d_in, n, eta):
    """The evaluator's refraction: ``d_in`` (unit, travelling) through a surface
    of unit normal ``n`` (facing where ``d_in`` comes from), eta = n1 / n2.
    Returns (direction, total internal reflection mask); a totally reflected
    ray is mirrored."""
    e = -d_in
    cosi = np.sum(n * e, axis=1)
    k = 1.0 - eta * eta * (1.0 - cosi * cosi)
    root = np.sqrt(np.maximum(k, 0.0))
    t = -eta * e + (eta * cosi - root)[:, None] * n
    r = 2.0 * cosi[:, None] * n - e
    tir = k < 0.0
    return np.where(tir[:, None], r, t), tir


def behind(frag: Transparency, pts: dict, side: str = "front") -> np.ndarray:
    """What ``frag`` sees through the surface at ``pts``: the checker where its
    refracted ray meets the backdrop.  On the front the sphere is a solid ball
    of the fragment's ior (in at the near side, out at the far side); on the
    back, seen through the cut, it is one wall.  Rays that stay inside (total
    internal reflection on the way out) or never reach the backdrop see the
    checker's mean colour."""
    n = pts["normal"].astype(np.float64)
    p = pts["position"].astype(np.float64)
    f = frag.normal_falloff
    f = min(max(f, 0.0), 1.0) if f == f else 0.0
    ior = frag.refraction_index
    eta = 1.0 / ior if (ior == ior and 0.0 < ior < math.inf) else 1.0
    view = np.broadcast_to(np.array([0.0, 0.0, -1.0]), n.shape)
    with np.errstate(all="ignore"):
        d, tir = _refract(view, n, eta)
        lost = np.zeros(len(n), dtype=bool)
        if side == "front":
            # cross the ball: |p + s d| = 1 with |p| = 1 gives s = -2 p.d
            inside = ~tir
            s = -2.0 * np.sum(p * d, axis=1)
            q = p + s[:, None] * d
            d2, tir2 = _refract(d, -q, 1.0 / eta)
            p = np.where(inside[:, None], q, p)
            d = np.where(inside[:, None], d2, d)
            lost = inside & tir2
        t = (BACKDROP_Z - p[:, 2]) / d[:, 2]
        hits = (d[:, 2] < 0.0) & ~lost
        sharp = checker(np.where(hits, p[:, 0] + t * d[:, 0], np.nan), np.where(hits, p[:, 1] + t * d[:, 1], np.nan))
    if f == 0.0:
        return sharp
    return (1.0 - f) * sharp + f * np.asarray(CHECKER_MEAN)


def _layer_name(fid: int) -> str:
    return f"matc-preview-behind-{fid}"


def see_backdrop(material: Material, output: str, side: str, context: BakeContext):
    """``material`` with each transparency fragment that ``output``'s ``side``
    needs replaced by a geometry fragment reading a per-point layer, and those
    fragments: the caller fills the layers with :func:`behind`."""
    root = output_root(material, output, side)
    frags = dict(material.fragments)
    swapped = {}
    for fid in needed(material, root, context):
        frag = frags[fid]
        if isinstance(frag, Transparency):
            name = _layer_name(fid)
            frags[fid] = Geometry(layer_r=name, layer_g=name, layer_b=name, span=frag.span, name=frag.name)
            swapped[fid] = frag
    return (material.with_fragments(frags) if swapped else material), swapped


# --------------------------------------------------------------------------- rendering


def render(material: Material, settings: PreviewSettings = PreviewSettings(),
           context: Optional[BakeContext] = None) -> np.ndarray:
    """The preview's linear colour, (height, width, 3) float64; NaN pixels are NAN_COLOR.
    Raises MatcError for what the context lacks (E700/E703) or a missing output (E701)."""
    from matc.runtime.evaluate import check_context
    settings.check()
    context = preview_context(context)
    has_front, has_back = sides(material, settings.output)
    if not (has_front or has_back):
        raise MatcError([diag("E701", f"output '{settings.output}' of material '{material.name}' has neither "
                                      f"a front nor a back: there is nothing to preview", material.span)])
    cut = settings.cutaway == "always" or (settings.cutaway == "auto" and has_front and has_back)
    dt = PRECISIONS[settings.precision]
    prepared = {}
    diags = []
    for side, has in (("front", has_front), ("back", has_back)):
        if has:
            m, swapped = see_backdrop(material, settings.output, side, context)
            extra = {f"layer:{_layer_name(fid)}": None for fid in swapped}
            diags += check_context(m, settings.output, side, context, extra)
            prepared[side] = (m, swapped)
    if diags:
        raise MatcError(diags)
    (size, height), k2 = settings.shape, settings.samples
    out = np.empty((height, size, 3), dtype=np.float64)
    step = max(1, BAND_SAMPLES // (size * k2))
    with np.errstate(all="ignore"):
        for y0 in range(0, height, step):
            y1 = min(height, y0 + step)
            x, y = sample_grid(size, k2, (y0, y1), height)
            kind = classify(x, y, has_front, has_back, cut)
            col = np.empty((len(x), 3), dtype=np.float64)
            bg = kind == 0
            col[bg] = checker(x[bg], y[bg])
            for code, side in ((1, "front"), (2, "back")):
                sel = kind == code
                if not sel.any():
                    continue
                m, swapped = prepared[side]
                pts = surface_points(x[sel], y[sel], side, dt)
                for fid, frag in swapped.items():
                    pts[f"layer:{_layer_name(fid)}"] = behind(frag, pts, side).astype(dt)
                col[sel] = evaluate(m, settings.output, side, points=pts, context=context, dtype=dt)
            px = col.reshape(y1 - y0, size, k2, 3).mean(axis=2)
            out[y0:y1] = np.where(np.isnan(px).any(axis=2, keepdims=True), np.asarray(NAN_COLOR), px)
    return out


def srgb_bytes(linear: np.ndarray) -> np.ndarray:
    """Linear colour -> 8-bit sRGB (IEC 61966-2-1), clipped to [0, 1]."""
    with np.errstate(all="ignore"):
        x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0), 0.0, 1.0)
        s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.floor(s * 255.0 + 0.5).astype(np.uint8)


def image_kind(path: str) -> str:
    low = str(path).lower()
    for ext, kind in ((".png", "png"), (".exr", "exr")):
        if low.endswith(ext):
            return kind
    raise MatcError([diag("E901", f"cannot tell the image format of '{path}': the preview must end in .png or .exr")])


def write_image(pixels: np.ndarray, path: str, metadata: Optional[dict] = None) -> None:
    """Write (H, W, 3) linear ``pixels`` to ``path`` (.png 8-bit sRGB, .exr half)
    atomically; only ``metadata`` and the matc version go into the file."""
    import OpenImageIO as oiio
    kind = image_kind(path)
    h, w = pixels.shape[:2]
    fmt = oiio.UINT8 if kind == "png" else oiio.HALF
    spec = oiio.ImageSpec(w, h, 3, fmt)
    spec.channelnames = ("R", "G", "B")
    spec.attribute("Software", f"matc {__version__}")
    if kind == "png":
        spec.attribute("oiio:ColorSpace", "sRGB")
        data = srgb_bytes(pixels)
    else:
        spec.attribute("compression", "zip")
        data = np.ascontiguousarray(pixels, dtype=np.float32)
    for key, value in (metadata or {}).items():
        spec.attribute(key, value)
    with atomic_path(path) as tmp:      # E900 for what cannot be written, naming ``path``
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            msg = (out.geterror() if out is not None else oiio.geterror()) or "unknown error"
            raise write_error(path, msg.strip())
        ok = out.write_image(data)
        err = out.geterror()
        if not out.close() or not ok:
            raise write_error(path, (err or out.geterror()).strip())


def preview_to_file(material: Material, path: str, settings: PreviewSettings = PreviewSettings(),
                    context: Optional[BakeContext] = None) -> np.ndarray:
    """Render and write a preview; returns the linear pixels."""
    image_kind(path)       # a bad extension is a usage error before any work
    px = render(material, settings, context)
    write_image(px, path, {"matc:material": material.name})
    return px


# --------------------------------------------------------------------------- the stdlib gallery


def gallery_bitmaps(directory: str) -> dict[int, str]:
    """Images for the stdlib materials' bitmap nodes (checker.mat reads node 4,
    lod.mat node 7), written into ``directory``; deterministic."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cells = (np.add.outer(np.arange(8), np.arange(8)) % 2).astype(np.float64)
    board = np.where(cells[..., None] == 0, np.array([0.85, 0.82, 0.70]), np.array([0.10, 0.12, 0.20]))
    rng = np.random.default_rng(7)
    grain = rng.random((32, 32))
    grain = (grain + np.roll(grain, 1, 0) + np.roll(grain, 1, 1) + np.roll(grain, (1, 1), (0, 1))) / 4
    stone = np.stack([0.45 + 0.35 * grain, 0.42 + 0.30 * grain, 0.38 + 0.25 * grain], axis=2)
    paths = {}
    for node, name, px in ((4, "board.png", board), (7, "stone.png", stone)):
        path = str(d / name)
        write_image(px, path)
        paths[node] = path
    return paths


def render_gallery(out_dir: str, *, size: int = 160, samples: int = 9,
                   sources: Optional[Iterable[str]] = None, work_dir: Optional[str] = None) -> list[str]:
    """A preview PNG per material of every stdlib file (or ``sources``), named
    after the material, into ``out_dir``.  Returns the files written."""
    import tempfile
    from matc.compiler import compile_paths
    from matc.frontend.loader import stdlib_dirs
    if sources is None:
        sources = sorted(str(p) for d in stdlib_dirs()[:1] for p in Path(d).glob("*.mat"))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        bitmaps = gallery_bitmaps(work_dir or tmp)
        context = BakeContext(bitmaps=bitmaps, animations={"pulse": (0.6, 0.6, 0.6)})
        for src in sources:
            res = compile_paths([src])
            if res.program is None:
                raise MatcError(res.diagnostics)
            for m in res.program.materials:
                path = str(out / f"{m.name}.png")
                preview_to_file(m, path, PreviewSettings(size=size, samples=samples), context)
                written.append(path)
    return written
