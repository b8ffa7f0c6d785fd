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
  normal_falloff (the evaluator's blur rule).  Rays trapped inside see its
  mean colour, rays leaving away from the backdrop the environment.  So clear
  glass (ior 1) shows the checker exactly as around the sphere, and a higher
  ior bends it.  Reflection and ambient light see the context's environment.
* Lights (unless the context gives others): a key light from the upper left
  front and a weaker light from behind, so that back-lit (back_*) lights
  show on the inside.  The environment (unless the context gives another than
  the bake's uniform default): the studio image (matc.run.studio), whose
  soft boxes sit in the lights' directions, so a mirror's highlight is where
  the diffuse shading is brightest.  An image environment that is not a
  readable, finite, 2:1 lat-long image is E703.
* Antialiasing: ``samples`` (a square) stratified samples per pixel, box
  filtered.  NaN pixels are drawn magenta so that they cannot hide.

PNG and GIF output go through an OpenColorIO display transform
(matc.imageio.tonemap; ACES 2.0 SDR by default), recorded in the metadata;
EXR is linear half float.  ``settings.animate`` makes a GIF of frames over a
time range; ``render_sheet`` draws many materials as one labelled contact
sheet.  Output bytes depend only on the inputs (no time stamps), and files
are written atomically.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Optional

import numpy as np

from matc.version import __version__
from matc.system.atomic import atomic_path, write_error
from matc.ir.context import STUDIO_ENVIRONMENT, BakeContext, Environment, LightSource, normalize
from matc.imageio.discard import discard_output
from matc.imageio.tonemap import DisplayTransform
from matc.diagnostics import MatcError, diag
from matc.display import display
from matc.srgb import srgb_encode
from matc.engines.evaluate import evaluate, image_size_problems, needed, output_root, sample_offsets
from matc.ir.fragments import Animation, Geometry, Material, Transparency
from matc.limits import MAX_IMAGE_SIDE, MAX_PREVIEW_FRAMES as MAX_FRAMES, MAX_PREVIEW_SIZE, MAX_SHEET_WIDTH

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


#: How long a GIF can show one frame, in seconds: its delay is 16 bits of
#: centiseconds.  (Frames play in real time, so this bounds a range's frame.)
GIF_FRAME_SECONDS = (0.01, 655.35)


@dataclass(frozen=True)
class TimeRange:
    """An animated preview: ``frames`` frames at start + i (end - start) / frames
    (the end is the next loop's first frame, so the loop is seamless), shown
    in real time: frames / (end - start) per second."""
    start: float = 0.0
    end: float = 1.0
    frames: int = 24

    def times(self) -> list[float]:
        return [self.start + i * (self.end - self.start) / self.frames for i in range(self.frames)]

    def problems(self) -> list[str]:
        bad = []
        if not (1 <= self.frames <= MAX_FRAMES):
            bad.append(f"an animation has 1 to {MAX_FRAMES} frames, not {self.frames}")
        if not (math.isfinite(self.start) and math.isfinite(self.end) and self.end > self.start):
            bad.append(f"the time range {self.start:g}:{self.end:g} must run forwards between finite times")
        elif 1 <= self.frames and not (GIF_FRAME_SECONDS[0] <= (self.end - self.start) / self.frames
                                       <= GIF_FRAME_SECONDS[1]):
            bad.append(f"the time range {self.start:g}:{self.end:g} in {self.frames} frames shows each for "
                       f"{(self.end - self.start) / self.frames:g} s, and a GIF shows a frame for "
                       f"{GIF_FRAME_SECONDS[0]:g} to {GIF_FRAME_SECONDS[1]:g} s (its delay is 16 bits of "
                       "centiseconds): change the range or --frames")
        return bad


@dataclass(frozen=True)
class PreviewSettings:
    size: int = 256                  # the width, and the height unless height is given
    samples: int = 4
    label: str = "color"             # the output label shown
    precision: str = "float32"
    cutaway: str = "auto"
    height: Optional[int] = None
    display: DisplayTransform = DisplayTransform()    # how a PNG or GIF shows the linear light
    animate: Optional[TimeRange] = None               # a GIF over this time range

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
        if self.animate is not None:
            bad += self.animate.problems()
        if bad:
            raise MatcError([diag("E901", m) for m in bad])
        sample_offsets(self.samples)
        self.display.check()


def preview_context(context: Optional[BakeContext] = None) -> BakeContext:
    """The context a preview evaluates in: ``context`` with the preview's lights
    where it still has the bake default (one light head-on, which would leave
    a sphere flat), and the studio environment where it still has the bake's
    uniform grey (which no reflection can be seen in)."""
    context = context or BakeContext()
    if tuple(context.lights) == BakeContext().lights:
        context = context.replace(lights=PREVIEW_LIGHTS)
    if context.environment == BakeContext().environment:
        context = context.replace(environment=Environment("image", file=str(STUDIO_ENVIRONMENT)))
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


def behind(frag: Transparency, pts: dict, side: str = "front", context: Optional[BakeContext] = None) -> np.ndarray:
    """What ``frag`` sees through the surface at ``pts``: the checker where its
    refracted ray meets the backdrop.  On the front the sphere is a solid ball
    of the fragment's ior (in at the near side, out at the far side); on the
    back, seen through the cut, it is one wall.  Rays that stay inside (total
    internal reflection on the way out) see the checker's mean colour; rays
    that never reach the backdrop see ``context``'s environment (without a
    context, the mean colour too)."""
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
        away = ~hits & ~lost
        if context is not None and away.any():
            from matc.engines.evaluate import environment_along
            sharp[away] = environment_along(context, d[away] / np.linalg.norm(d[away], axis=1, keepdims=True))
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


def preview_checks(material: Material, settings: PreviewSettings, context: Optional[BakeContext] = None) -> None:
    """What :func:`render` refuses before its first pixel (MatcError), checked without rendering."""
    _prepared(material, settings, context)


def _prepared(material: Material, settings: PreviewSettings, context: Optional[BakeContext],
              check_settings: bool = True) -> tuple:
    """(the preview's context, front, back, cut open, {side: (material, swapped)}), or MatcError.
    ``check_settings`` False: an animation's later frame, whose settings its first frame checked."""
    from matc.engines.evaluate import check_context, environment_problems
    if check_settings:
        settings.check()
    context = preview_context(context)
    has_front, has_back = sides(material, settings.label)
    if not (has_front or has_back):
        raise MatcError([diag("E701", f"output '{settings.label}' of material '{material.name}' has neither "
                                      f"a front nor a back: there is nothing to preview", material.span)])
    cut = settings.cutaway == "always" or (settings.cutaway == "auto" and has_front and has_back)
    prepared = {}
    diags = []
    for side, has in (("front", has_front), ("back", has_back)):
        if has:
            m, swapped = see_backdrop(material, settings.label, side, context)
            extra = {f"layer:{_layer_name(fid)}": None for fid in swapped}
            diags += check_context(m, settings.label, side, context, extra)
            prepared[side] = (m, swapped)
    diags += [d for d in environment_problems(context) if d not in diags]
    if diags:
        raise MatcError(diags)
    return context, has_front, has_back, cut, prepared


def render(material: Material, settings: PreviewSettings = PreviewSettings(),
           context: Optional[BakeContext] = None) -> np.ndarray:
    """The preview's linear colour, (height, width, 3) float64; NaN pixels are NAN_COLOR.
    Raises MatcError for what the context lacks (E700/E703) or a missing output (E701)."""
    return _filled(render_rows(material, settings, context), settings.shape)


def _filled(rows: Iterator, shape: tuple) -> np.ndarray:
    """The (height, width, 3) float64 picture of render_rows' bands."""
    size, height = shape
    out = np.empty((height, size, 3), dtype=np.float64)
    for y0, y1, px in rows:
        out[y0:y1] = px
    return out


def render_rows(material: Material, settings: PreviewSettings = PreviewSettings(),
                context: Optional[BakeContext] = None) -> Iterator:
    """The preview's linear colour a band of rows at a time, top to bottom:
    (first row, end row, (rows, width, 3) float64), NaN pixels NAN_COLOR.  The
    checks (E700, E701, E703) are made here, before the first band."""
    prepared = _prepared(material, settings, context)
    return _rows(material, settings, *prepared)


def _later_frame_rows(material: Material, settings: PreviewSettings, context: BakeContext) -> Iterator:
    """render_rows of an animation's frame after the first, which checked the
    settings: the display transform's check alone (it builds the OpenColorIO
    configuration) cost a quarter of a 256² frame.  The context's checks are
    made again: the frame's time is its own."""
    return _rows(material, settings, *_prepared(material, settings, context, check_settings=False))


def _rows(material: Material, settings: PreviewSettings, context, has_front, has_back, cut, prepared) -> Iterator:
    from matc.engines.bands import sample_mean
    dt = PRECISIONS[settings.precision]
    (size, height), k2 = settings.shape, settings.samples
    step = max(1, BAND_SAMPLES // (size * k2))
    for y0 in range(0, height, step):
        y1 = min(height, y0 + step)
        with np.errstate(all="ignore"):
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
                    pts[f"layer:{_layer_name(fid)}"] = behind(frag, pts, side, context).astype(dt)
                col[sel] = evaluate(m, settings.label, side, points=pts, context=context, dtype=dt)
            px = sample_mean(col.reshape(y1 - y0, size, k2, 3), 2, col.dtype)
            px = np.where(np.isnan(px).any(axis=2, keepdims=True), np.asarray(NAN_COLOR), px)
        yield y0, y1, px            # outside the errstate: the caller's own code runs between bands


def srgb_bytes(linear: np.ndarray) -> np.ndarray:
    """Linear colour -> 8-bit sRGB (IEC 61966-2-1), clipped to [0, 1]: the
    encoding of texture data (the gallery's bitmaps), not a picture's display
    transform (matc.imageio.tonemap)."""
    return np.floor(srgb_encode(linear) * 255.0 + 0.5).astype(np.uint8)


IMAGE_KINDS = {".png": "png", ".exr": "exr", ".gif": "gif"}


def image_kind(path: str) -> str:
    low = str(path).lower()
    for ext, kind in IMAGE_KINDS.items():
        if low.endswith(ext):
            return kind
    raise MatcError([diag("E901", f"cannot tell the image format of '{path}': the preview must end in "
                                  f".png, .exr or .gif")])


def _write(frames: Iterable, path: str, fmt, attributes: dict, *, count: int = 1) -> None:
    """Write ``count`` frames ((H, W, 3) arrays of ``fmt``; several: subimages,
    the frames of a GIF) to ``path`` atomically, with ``attributes`` and the
    matc version as its only metadata.  ``frames`` may be made as they are
    written (a generator): one frame is held at a time, whatever the count."""
    frames = iter(frames)
    first = next(frames)
    h, w = first.shape[:2]
    spec = _spec(w, h, fmt, attributes)
    with atomic_path(path) as tmp:      # E900 for what cannot be written, naming ``path``
        out = _created(tmp, path)
        try:
            _open(out, tmp, [spec] * count if count > 1 else spec, path)
            ok = out.write_image(np.ascontiguousarray(first))
            del first
            for frame in frames:
                ok = ok and out.open(tmp, spec, "AppendSubimage")
                ok = ok and out.write_image(np.ascontiguousarray(frame))
        except BaseException:
            discard_output(out)     # let go before atomic_path removes it (Windows keeps an open file)
            raise
        err = out.geterror()
        if not out.close() or not ok:
            raise write_error(path, (err or out.geterror() or "unknown error").strip())


def _created(tmp: str, path: str):
    """The OpenImageIO output for ``tmp`` (E900 naming ``path`` where there is none)."""
    import OpenImageIO as oiio
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        raise write_error(path, (oiio.geterror() or "unknown error").strip())
    return out


def _open(out, tmp: str, spec, path: str) -> None:
    if not out.open(tmp, spec):
        raise write_error(path, (out.geterror() or "unknown error").strip())


def _spec(width: int, height: int, fmt, attributes: dict):
    """The ImageSpec of an RGB preview of ``fmt`` pixels with ``attributes``."""
    import OpenImageIO as oiio
    spec = oiio.ImageSpec(width, height, 3, fmt)
    spec.channelnames = ("R", "G", "B")
    spec.attribute("Software", f"matc {__version__}")
    for key, value in attributes.items():
        if isinstance(value, tuple):        # FramesPerSecond, a rational
            spec.attribute(key, oiio.TypeDesc("rational"), value)
        else:
            spec.attribute(key, value)
    spec.attribute("DateTime", "")      # OpenImageIO would stamp an EXR with the time: previews are deterministic
    return spec


def write_image(pixels: np.ndarray, path: str, metadata: Optional[dict] = None,
                display: Optional[DisplayTransform] = None) -> None:
    """Write (H, W, 3) linear ``pixels`` to ``path`` atomically: .exr linear
    half; .png and .gif through ``display`` (an OpenColorIO display transform,
    recorded in the metadata), or without one 8-bit sRGB-encoded data (a
    texture)."""
    write_frames([pixels], path, metadata, display)


def write_frames(frames: Iterable, path: str, metadata: Optional[dict] = None,
                 display: Optional[DisplayTransform] = None, fps: Optional[float] = None,
                 count: Optional[int] = None) -> None:
    """Write linear frames as one image (one frame) or an animated GIF of
    ``fps`` frames a second.  ``frames``: a list, or ``count`` frames made
    as they are written (each is encoded and let go before the next)."""
    count = len(frames) if count is None else count
    fmt, attrs, encode = file_encoding(path, metadata, display, fps, count)
    # map, not a generator expression: that would keep each linear frame while the next one is rendered
    _write(map(encode, frames), path, fmt, attrs, count=count)


def file_encoding(path: str, metadata: Optional[dict], display: Optional[DisplayTransform],
                  fps: Optional[float], count: int) -> tuple:
    """(pixel type, metadata, linear -> file pixels) of a preview of ``count``
    frames written to ``path``: .exr linear half, .png and .gif 8 bits through
    ``display`` or sRGB-encoded; E901 for several frames but to a .gif.  Per
    pixel, so a band is encoded as the whole image would be."""
    import OpenImageIO as oiio
    import fractions
    kind = image_kind(path)
    attrs = dict(metadata or {})
    if kind == "exr":
        if count > 1:
            raise MatcError([diag("E901", f"an animated preview is a .gif, not {path}")])
        attrs["compression"] = "zip"
        return oiio.HALF, attrs, _half_input
    if display is None:
        encode = srgb_bytes
        attrs["oiio:ColorSpace"] = "sRGB"
    else:
        encode = display.apply
        attrs.update(display.metadata())
    if kind == "gif" and fps is not None:
        rate = fractions.Fraction(fps).limit_denominator(1000)
        attrs["FramesPerSecond"] = (max(rate.numerator, 1), rate.denominator)
        attrs["gif:LoopCount"] = 0          # loop for ever
    elif count > 1:
        raise MatcError([diag("E901", f"an animated preview is a .gif, not {path}")])
    return oiio.UINT8, attrs, encode


def _half_input(frame) -> np.ndarray:
    return np.asarray(frame, dtype=np.float32)


def animated(material: Material) -> bool:
    """Whether ``material`` has an animation fragment."""
    return any(isinstance(f, Animation) for f in material.fragments.values())


def render_frames(material: Material, settings: PreviewSettings, context: Optional[BakeContext] = None) -> list:
    """The linear frames of ``settings.animate`` (one frame at the context's
    time without it), all in memory: :func:`frames_of` makes them one at a time."""
    return list(frames_of(material, settings, context))


def frames_of(material: Material, settings: PreviewSettings, context: Optional[BakeContext] = None) -> Iterator:
    """The linear frames of ``settings.animate`` (one frame at the context's
    time without it), each rendered when it is asked for."""
    if settings.animate is None:
        yield render(material, settings, context)
        return
    context, times = context or BakeContext(), settings.animate.times()
    yield render(material, settings, context.replace(time=times[0]))
    for t in times[1:]:
        yield _filled(_later_frame_rows(material, settings, context.replace(time=t)), settings.shape)


def preview_to_file(material: Material, path: str, settings: PreviewSettings = PreviewSettings(),
                    context: Optional[BakeContext] = None, *, keep_pixels: bool = True) -> Optional[np.ndarray]:
    """Render and write a preview (an animated GIF with ``settings.animate``);
    returns the linear pixels (of the first frame), or with ``keep_pixels``
    False, None: then each band is encoded as it is rendered, so a still's
    memory is a band's (it is written as scanlines) and an animation's one
    frame of file pixels (3 bytes a pixel; a GIF frame is written whole),
    whatever the size and the count.  Otherwise a frame is held in linear
    float64 (24 bytes a pixel) besides."""
    kind = image_kind(path)       # a bad extension is a usage error before any work
    if settings.animate is not None and kind != "gif":
        raise MatcError([diag("E901", f"an animated preview is written as a .gif, not '{path}'")])
    a = settings.animate
    fps = None if a is None else a.frames / (a.end - a.start)
    count = 1 if a is None else a.frames
    meta = {"matc:material": material.name}
    if keep_pixels:
        frames = frames_of(material, settings, context)
        first = next(frames)        # the checks (E700, E701, E703) fail here, before the file is opened
        write_frames(itertools.chain([first], frames), path, meta, settings.display, fps, count=count)
        return first
    fmt, attrs, encode = file_encoding(path, meta, settings.display, fps, count)
    if a is None:
        rows = render_rows(material, settings, context)     # the checks fail here, before the file is opened
        size, height = settings.shape
        _write_rows((encode(px) for _, _, px in rows), path, _spec(size, height, fmt, attrs))
        return None
    context, times = context or BakeContext(), a.times()    # as frames_of times them
    rows = render_rows(material, settings, context.replace(time=times[0]))
    later = (_later_frame_rows(material, settings, context.replace(time=t)) for t in times[1:])
    _write((_encoded_frame(r, encode, settings.shape) for r in itertools.chain([rows], later)), path, fmt, attrs,
           count=count)
    return None


def _encoded_frame(rows: Iterator, encode, shape: tuple) -> np.ndarray:
    """A frame of file pixels filled band by band from ``rows`` (render_rows')."""
    frame = None
    for y0, y1, px in rows:
        band = encode(px)
        if frame is None:
            frame = np.empty((shape[1], shape[0], band.shape[-1]), dtype=band.dtype)
        frame[y0:y1] = band
    return frame


# --------------------------------------------------------------------------- contact sheets

SHEET_BACKGROUND = 0.12     # the sheet's grey between tiles, in display code values
SHEET_TEXT = (0.92, 0.92, 0.92)
SHEET_FONT = "DroidSans"    # bundled with OpenImageIO's Python wheels


def sheet_layout(count: int, tile: tuple[int, int], columns: Optional[int] = None) -> dict:
    """Where each of ``count`` tiles of ``tile`` (W, H) pixels goes: columns
    (default the smallest c with c >= rows; never more than the tiles, as
    empty columns would only widen the sheet), the label strip's height, and
    each tile's (x, y) origin, in reading order."""
    w, h = tile
    cols = min(columns or max(1, math.ceil(math.sqrt(count))), max(1, count))
    rows = max(1, math.ceil(count / cols))
    label = max(12, h // 10)
    cell_h = h + label
    return {"columns": cols, "rows": rows, "label": label, "width": cols * w, "height": rows * cell_h,
            "origins": [((i % cols) * w, (i // cols) * cell_h) for i in range(count)]}


def sheet_problems(layout: dict) -> list:
    """Why a sheet of ``layout`` is not drawn: it is written a row of tiles
    at a time, each row held whole (3 bytes a pixel), so its width is at
    most MAX_SHEET_WIDTH; PNG takes at most MAX_IMAGE_SIDE rows."""
    bad = []
    if layout["width"] > MAX_SHEET_WIDTH:
        bad.append(f"a contact sheet of {layout['columns']} columns of {layout['width'] // layout['columns']} "
                   f"pixels is {layout['width']} pixels wide: at most {MAX_SHEET_WIDTH} (fewer --columns or a "
                   f"smaller --size)")
    if layout["height"] > MAX_IMAGE_SIDE:
        bad.append(f"a contact sheet of {layout['rows']} rows is {layout['height']} pixels high: at most "
                   f"{MAX_IMAGE_SIDE} (more --columns or a smaller --size)")
    return bad


def draw_labels(canvas: np.ndarray, names: list, layout: dict, tile: tuple[int, int]) -> np.ndarray:
    """``canvas`` (uint8 display values) with each name centred in its label
    strip, drawn by OpenImageIO's text renderer.  Without a font the canvas is
    returned unchanged (the names are in the sheet's metadata either way)."""
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(np.ascontiguousarray(canvas.astype(np.float32) / 255.0))
    size = max(8, int(layout["label"] * 0.7))
    for name, (x, y) in zip(names, layout["origins"]):
        cx, base = x + tile[0] // 2, y + tile[1] + (layout["label"] + size) // 2 - max(1, size // 6)
        if not oiio.ImageBufAlgo.render_text(buf, cx, base, display(name), size, SHEET_FONT, SHEET_TEXT,
                                             alignx="center", nthreads=1):
            return canvas
    h, w = canvas.shape[:2]
    return np.asarray(buf.get_pixels(oiio.UINT8)).reshape(h, w, -1)[..., :3]


def render_sheet(materials: list, path: str, settings: PreviewSettings = PreviewSettings(),
                 context: Optional[BakeContext] = None, columns: Optional[int] = None) -> None:
    """A contact sheet of ``materials`` to ``path`` (.png): each one's preview
    at ``settings.shape``, labelled with its name below, in a grid.  Every
    tile is rendered before the file is opened (a material that fails writes
    nothing) and drawn into its row, a band at a time, as the rows are
    written: memory is one row of tiles (3 bytes a pixel) and one band,
    whatever the count."""
    import OpenImageIO as oiio
    if image_kind(path) != "png":
        raise MatcError([diag("E901", f"a contact sheet is a .png, not '{path}'")])
    if not materials:
        raise MatcError([diag("E901", "the contact sheet has no materials to show")])
    tile = settings.shape
    layout = sheet_layout(len(materials), tile, columns)
    bad = sheet_problems(layout)
    if bad:
        raise MatcError([diag("E901", m) for m in bad])
    diags = []
    for m in materials:     # the checks a render makes first, on every material, before any pixel
        try:
            preview_checks(m, settings, context)
        except MatcError as e:
            diags += [d for d in e.diagnostics if d not in diags]
    if diags:
        raise MatcError(diags)
    names = [m.name for m in materials]
    attrs = {"matc:sheet": " ".join(names), "matc:sheet_columns": layout["columns"], **settings.display.metadata()}
    cols, cell_h = layout["columns"], tile[1] + layout["label"]

    def strips():
        for r in range(layout["rows"]):
            row = list(range(r * cols, min(len(materials), (r + 1) * cols)))
            strip = np.full((cell_h, layout["width"], 3), round(SHEET_BACKGROUND * 255), dtype=np.uint8)
            for i in row:
                x = layout["origins"][i][0]
                for y0, y1, px in render_rows(materials[i], settings, context):   # a band at a time
                    strip[y0:y1, x:x + tile[0]] = settings.display.apply(px)
            # the labels lie in the strip below the tiles: only it goes through the text renderer
            strip[tile[1]:] = draw_labels(strip[tile[1]:], [names[i] for i in row],
                                          {**layout, "origins": [(layout["origins"][i][0], -tile[1]) for i in row]},
                                          tile)
            yield strip
    _write_rows(strips(), path, _spec(layout["width"], layout["height"], oiio.UINT8, attrs))


def _write_rows(strips: Iterable, path: str, spec) -> None:
    """Write an image of ``spec`` from its ``strips`` of whole rows, top to
    bottom, as scanlines, atomically (E900 naming ``path``)."""
    with atomic_path(path) as tmp:
        out = _created(tmp, path)
        y, ok = 0, True
        try:
            # opened inside: a signal the moment the file appears (just after open) still discards it
            _open(out, tmp, spec, path)
            for strip in strips:        # made as they are written: a band's failure or a signal stops it here
                ok = ok and out.write_scanlines(y, y + len(strip), 0, np.ascontiguousarray(strip))
                y += len(strip)
        except BaseException:
            discard_output(out)     # let go before atomic_path removes it (Windows keeps an open file)
            raise
        err = out.geterror()
        if not out.close() or not ok:
            raise write_error(path, (err or out.geterror() or "unknown error").strip())


# --------------------------------------------------------------------------- the stdlib gallery


GALLERY_STILL_TIME = 0.6                 # the time of an animated material's still
GALLERY_ANIMATION = TimeRange(0.0, 1.0, 12)


def render_gallery(out_dir: str, *, size: int = 384, samples: int = 9,
                   sources: Optional[Iterable[str]] = None,
                   only: Optional[Iterable[str]] = None) -> list[str]:
    """A preview PNG per material of every stdlib file (or ``sources``), named
    after the material, into ``out_dir``, in the studio environment with the
    default display transform; a material with animation fragments also gets
    a GIF over GALLERY_ANIMATION (its still is at GALLERY_STILL_TIME); bitmap
    nodes read the files each source ships (matc.run.default_bitmaps).
    ``only``: just the materials of these names.  Returns the files written."""
    from matc.compiler import compile_paths
    from matc.frontend.loader import bundled_stdlib
    from matc.run.inputs import source_bitmaps
    if sources is None:
        std = bundled_stdlib()
        sources = sorted(str(p) for p in Path(std).glob("*.mat")) if std else []
    wanted = None if only is None else set(only)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    still = PreviewSettings(size=size, samples=samples)
    for src in sources:
        res = compile_paths([src])
        if res.program is None:
            raise MatcError(res.diagnostics)
        context = BakeContext(bitmaps=source_bitmaps(src, None, res.program.materials), time=GALLERY_STILL_TIME)
        for m in res.program.materials:
            if wanted is not None and m.name not in wanted:
                continue
            path = str(out / f"{m.name}.png")
            preview_to_file(m, path, still, context)
            written.append(path)
            if animated(m):
                path = str(out / f"{m.name}.gif")
                preview_to_file(m, path, PreviewSettings(size=size, samples=samples, animate=GALLERY_ANIMATION),
                                context)
                written.append(path)
    return written
