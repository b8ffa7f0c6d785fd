"""Evaluate a material's fragment graph at many surface points at once (numpy).

API (stable; ``matc bake``, ``matc preview`` and ``matc bench`` build on it)::

    evaluate(material, output="color", side="front", *, points, context,
             dtype=np.float32) -> np.ndarray            # shape (N, 3), dtype
    evaluate_roots(material, roots, *, points, context, dtype) -> [np.ndarray]
                                                        # several fragments, one walk
    plane_points(width, height, *, context, samples=1, rows=None,
                 side="front", dtype=np.float32) -> dict  # points of a bake plane
    check_context(material, output, side, context, points=None) -> list[Diagnostic]
    environment_problems(context) -> list[Diagnostic]    # E703: an image environment nothing can use
    output_root(material, output, side) -> fragment id   # raises MatcError E701
    load_image(path) -> Image                              # raises MatcError E703 (matc.imageio.read)
    load_environment(path) -> Image                        # the same, at most MAX_ENVIRONMENT_TEXELS
    environment_along(context, directions) -> np.ndarray   # what reflection sees along each

``points`` maps names to per-point values.  Scalars are arrays of shape (N,)
or anything that broadcasts to it (a constant normal can be a 0-d value, so
light on a flat plane is computed once, not N times); vectors are (N, 3)
arrays or 3-tuples of such scalars:

* ``"u"``, ``"v"`` (required): surface coordinates; N is ``len(points["u"])``.
* ``"position"``: surface position (vector).
* ``"normal"``: unit shading normal of the side being evaluated (for a back
  side the caller passes the flipped normal).
* ``"eye"``: unit vector from the surface towards the viewer.
* ``"view"``: what the view fragment returns, the shading normal in eye space
  ((0, 0, 1) facing the camera).
* ``"layer:NAME"`` (optional): the value of geometry layer NAME, scalar or
  vector; overrides ``context.layers``.

``evaluate`` computes only the fragments that the chosen output side needs
(an alternative only its chosen path; a non-fade blender not its control) and
frees each intermediate array once its last reader is done.  ``dtype``
float64 is the reference path: it gives, bit for bit, what the constant
folder computes for constant subgraphs, because every fragment type runs
its one meaning in ``matc.semantics`` (the folder's too), here with a numpy
``xp`` that also holds the scene.  float32 is the fast path and keeps every per-point
operation in float32, noise included (it wraps its lattice exactly with fmod
instead of widening to float64), so a float32 GLSL shader can match it.  The
float64 computations are per graph or per context, not per point: every
constant subgraph, taken from the folder (``fold.known_constants``) so that
-O0 and -O1 give the same pixels, and the irradiance coefficients of an image
environment, each rounded once to float32.

All numpy floating-point warnings are silenced: IEEE results (inf, NaN) are
the documented values, see matc-language(7), section SEMANTICS.

``evaluate`` keeps no state between calls but caches (images by path and
mtime; the evaluation plan, made once per material, output, side, context and
dtype, which every band of a bake shares), so bands may be evaluated on
several threads at once.  For a surface
other than the bake plane (``matc preview``'s sphere), build the points
yourself: ``{"u", "v", "position", "normal", "eye", "view"}`` plus any
``"layer:NAME"``; ``plane_points`` computes its u and v in float64 and rounds
them once to ``dtype``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np

from matc.ir.context import BakeContext, bake_directions, normalize
from matc.diagnostics import Diagnostic, MatcError, diag
from matc.display import display
from matc.limits import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, MAX_ROW_SAMPLES, MAX_SAMPLES
from matc.ir.fragments import Fragment, FragmentType, Material, Texture
from matc.passes.fold import known_constants
from matc.engines.noise import NoiseMath
from matc.imageio.read import Image, image_irradiance, load_environment, load_image
from matc.semantics.lighting import point_light
from matc.semantics.table import bitmap_node, geometry_layers, meaning, read_links as reads, value

# --------------------------------------------------------------------------- images


def _image(context: BakeContext, node: int) -> Image:
    src = context.bitmaps[node]
    return src if isinstance(src, Image) else load_image(src)


# --------------------------------------------------------------------------- the graph walk


def output_root(material: Material, output: str = "color", side: str = "front") -> int:
    """The fragment that ``output``'s ``side`` links to (the last output with
    that label wins, as in the reference renderers)."""
    outs = [(i, o) for i, o in material.outputs() if o.label == output]
    if not outs:
        have = ", ".join(sorted({o.label for _, o in material.outputs()})) or "none"
        raise MatcError([diag("E701", f"material '{material.name}' has no '{output}' output (it has: {have})",
                              material.span)])
    _, out = outs[-1]
    if side not in ("front", "back"):
        raise MatcError([diag("E901", f"side must be front or back, not '{side}'")])
    root = out.front if side == "front" else out.back
    if root is None or root not in material.fragments:
        other = "back" if side == "front" else "front"
        hint = f"; it defines the {other} (--side {other})" if getattr(out, other) is not None else ""
        raise MatcError([diag("E701", f"output '{output}' of material '{material.name}' has no {side} side, "
                                      f"which is invisible{hint}", out.span)])
    return root


def needed(material: Material, root: int, context: BakeContext) -> list[int]:
    """The fragments ``root`` needs, inputs before their readers (matc.passes.needed_fragments)."""
    from matc.passes import needed_fragments
    return needed_fragments(material, root, lambda frag, fid: reads(frag, fid, context))


def check_context(material: Material, output: str, side: str, context: BakeContext,
                  points: Optional[Mapping] = None, root: Optional[int] = None) -> list[Diagnostic]:
    """What the context lacks for this output side (or for fragment ``root``):
    every layer, bitmap and bitmap layer it reads that is not there (E700),
    unreadable images (E703)."""
    diags: list[Diagnostic] = []
    try:
        root = output_root(material, output, side) if root is None else root
        order = needed(material, root, context)
    except MatcError as e:
        return list(e.diagnostics)
    points = points or {}
    seen = set()
    env_needed = False
    for fid in order:
        frag = material.fragments[fid]
        if meaning(frag).reads_environment:
            env_needed = True
        for layer in geometry_layers(frag):
            if layer not in context.layers and f"layer:{layer}" not in points and layer not in seen:
                seen.add(layer)
                diags.append(diag("E700", f"the material reads geometry layer '{layer}', which the bake "
                                          f"context lacks; provide it with --layer {layer}=SOURCE (u, v, "
                                          f"x, y, z, position, normal or numbers) or in the scene file",
                                  frag.span))
        if bitmap_node(frag) is not None:
            if frag.bitmap not in context.bitmaps:
                if ("bitmap", frag.bitmap) not in seen:
                    seen.add(("bitmap", frag.bitmap))
                    diags.append(diag("E700", f"the material reads bitmap node {frag.bitmap}, which the bake "
                                              f"context lacks; bind an image with --bitmap {frag.bitmap}=FILE",
                                      frag.span))
                continue
            try:
                img = _image(context, frag.bitmap)
            except MatcError as e:
                diags.extend(d for d in e.diagnostics if d not in diags)
                continue
            for layer in (frag.layer_r, frag.layer_g, frag.layer_b):
                if layer and img.channel(layer) is None and (frag.bitmap, layer) not in seen:
                    seen.add((frag.bitmap, layer))
                    diags.append(diag("E700", f"bitmap node {frag.bitmap} ({img.path}) has no layer '{layer}'; "
                                              f"its channels are {', '.join(img.channels)} (color_r/g/b/a "
                                              f"read R, G, B, A)", frag.span))
    if env_needed:
        diags.extend(d for d in environment_problems(context) if d not in diags)
    return diags


def environment_problems(context: BakeContext) -> list[Diagnostic]:
    """E703 for an image environment that nothing can be lit by: unreadable,
    not lat-long (width twice the height), or holding NaN or infinite
    channel values (a third of a bake's values came out NaN from one such
    texel).  The one check of bake, bake --map sets and preview."""
    env = context.environment
    if env.kind != "image":
        return []
    from matc.display import display_path
    try:
        img = load_environment(env.file or "")
    except MatcError as e:
        return list(e.diagnostics)
    shown = display_path(env.file)
    if img.width != 2 * img.height:
        return [diag("E703", f"environment {shown} is {img.width}x{img.height}: a latitude-longitude "
                             f"(equirectangular) image is twice as wide as it is high")]
    step = max(1, (1 << 20) // max(1, img.width))      # in bands of rows: no mask the size of the image
    bad = sum(int(np.count_nonzero(~np.isfinite(img.pixels[y:y + step]))) for y in range(0, img.height, step))
    if bad:
        return [diag("E703", f"environment {shown} has {bad} NaN or infinite channel values; "
                             f"an environment's radiance must be finite")]
    return []


# --------------------------------------------------------------------------- evaluation

_CONSTANTS: dict[int, tuple] = {}     # id(material) -> (material, its known constants)


def constant_values(material: Material) -> dict[int, tuple]:
    """``fold.known_constants``, kept for the last few materials (a bake
    evaluates the same material band after band)."""
    got = _CONSTANTS.get(id(material))
    if got is not None and got[0] is material:
        return got[1]
    values = known_constants(material)
    if len(_CONSTANTS) >= 8:
        _CONSTANTS.clear()
    _CONSTANTS[id(material)] = (material, values)
    return values



def _vec(points: Mapping, key: str, default=None):
    v = points.get(key, default)
    if v is None:
        raise MatcError([diag("E700", f"the surface points lack '{key}'")])
    if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == 3:
        return (v[:, 0], v[:, 1], v[:, 2])
    if isinstance(v, np.ndarray) and v.shape == (3,):
        return (v[0], v[1], v[2])
    return tuple(v)


class _Evaluator(NoiseMath):
    """matc.semantics' namespace over numpy arrays, with the scene: the surface
    points and the context's layers, lights, environment and bitmaps."""

    def __init__(self, material: Material, points: Mapping, context: BakeContext, dtype):
        super().__init__(dtype)
        self.m = material
        self.ctx = context
        self.dt = self.dtype
        self.points = points
        self._cache: dict = {}

    # -- inputs -------------------------------------------------------------
    def c(self, x):
        """A constant in the evaluation dtype."""
        return self.dt.type(x)

    def cvec(self, v):
        return tuple(self.dt.type(x) for x in v)

    def arr(self, x):
        return np.asarray(x, dtype=self.dt) if not isinstance(x, np.ndarray) or x.dtype != self.dt else x

    def pvec(self, key):
        got = self._cache.get(key)
        if got is None:
            got = tuple(self.arr(c) for c in _vec(self.points, key))
            self._cache[key] = got
        return got

    def pscalar(self, key):
        got = self._cache.get(key)
        if got is None:
            got = self.arr(self.points[key])
            self._cache[key] = got
        return got

    # -- context ------------------------------------------------------------
    def layer(self, name: str, channel: int):
        """Channel ``channel`` of layer ``name``: a scalar layer's value, or
        component ``channel`` of an XYZ layer."""
        if not name:
            return self.c(0.0)
        key = f"layer:{name}"
        if key in self.points:
            v = self.points[key]
            if isinstance(v, tuple) or (isinstance(v, np.ndarray) and v.ndim == 2):
                return self.pvec(key)[channel]
            return self.pscalar(key)
        src = self.ctx.layers.get(name)
        if src is None:
            raise MatcError([diag("E700", f"the material reads geometry layer '{name}', which the bake context "
                                          f"lacks; provide it with --layer {name}=SOURCE")])
        if isinstance(src, tuple):
            return self.c(src[0] if len(src) == 1 else src[channel])
        if src in ("u", "v"):
            return self.pscalar(src)
        if src in ("x", "y", "z"):
            return self.pvec("position")["xyz".index(src)]
        return self.pvec(src)[channel]

    def surface(self, name: str):
        return self.pvec(name)

    def sum_lights(self, lit):
        """The sum, from zero, of ``lit(colour, L, attenuation)`` over the lights."""
        zero = self.c(0.0)
        total = (zero, zero, zero)
        for light in self.ctx.lights:
            col = self.cvec(light.color)
            if light.kind == "directional":
                L, att = self.cvec(normalize(light.vector, "light direction")), self.c(1.0)
            else:
                L, att = point_light(self, self.cvec(light.vector), self.pvec("position"))
            term = lit(col, L, att)
            total = tuple(total[i] + term[i] for i in range(3))
        return total

    def by_environment(self, uniform, sky, image):
        return {"uniform": uniform, "sky": sky, "image": image}[self.ctx.environment.kind]()

    def env_color(self):
        return self.cvec(self.ctx.environment.color)

    def env_zenith(self):
        return self.cvec(self.ctx.environment.zenith)

    def env_ground(self):
        return self.cvec(self.ctx.environment.ground)

    def env_bitmap(self):
        img = load_environment(self.ctx.environment.file or "")
        return img, ((0, 1, 2) if img.pixels.shape[2] >= 3 else (0, 0, 0))

    def env_irradiance(self):
        """The image's irradiance coefficients, in float64, each rounded once."""
        return tuple(self.cvec(k) for k in image_irradiance(load_environment(self.ctx.environment.file or "")))

    # atan2 and asin (an image environment's look-up) are taken in float64 and
    # rounded once: numpy's float32 loops for them differ in the last bit
    # between CPUs (AVX-512 against baseline SIMD), and a picture must not.
    def atan2(self, y, x):
        return np.arctan2(np.asarray(y, np.float64), np.asarray(x, np.float64)).astype(self.dt)

    def asin(self, x):
        return np.arcsin(np.asarray(x, np.float64)).astype(self.dt)

    @staticmethod
    def image_size(img: Image):
        return img.width, img.height

    def texel(self, img: Image, channel: int, row, column):
        key = ("planes", id(img))
        planes = self._cache.get(key)
        if planes is None:
            planes = self._cache[key] = [img.pixels[..., c].astype(self.dt, copy=False)
                                         for c in range(img.pixels.shape[2])]
        return planes[channel][row, column]

    def bitmap(self, frag: Texture):
        """The bound image of ``frag``'s bitmap node, and the channel each layer reads."""
        if frag.bitmap not in self.ctx.bitmaps:
            raise MatcError([diag("E700", f"the material reads bitmap node {frag.bitmap}, which the bake "
                                          f"context lacks; bind an image with --bitmap {frag.bitmap}=FILE",
                                  frag.span)])
        img = _image(self.ctx, frag.bitmap)
        chans = []
        for layer in (frag.layer_r, frag.layer_g, frag.layer_b):
            if not layer:
                chans.append(None)
                continue
            c = img.channel(layer)
            if c is None:
                raise MatcError([diag("E700", f"bitmap node {frag.bitmap} ({img.path}) has no layer '{layer}'",
                                      frag.span)])
            chans.append(c)
        return img, tuple(chans)

    def animation(self, label: str):
        return self.cvec(self.ctx.animation(label))

    def fragment(self, fid: int, frag: Fragment, vals: dict):
        """``frag``'s value: matc.semantics.table's, in this namespace."""
        if frag.TYPE == FragmentType.OUTPUT:  # pragma: no cover - outputs are never linked to
            raise MatcError([diag("E211", "a link to an output fragment", frag.span)])
        out = value(self, frag, vals.__getitem__, fid, self.ctx)
        return tuple(self.arr(c) if isinstance(c, float) else c for c in out)


@dataclass(frozen=True)
class _Step:
    fid: int
    frag: Fragment
    constant: Optional[tuple]       # the folder's value in the evaluation dtype, or None
    frees: tuple                    # the values nobody reads after this step


_PLANS: dict = {}   # (id(material), id(context), roots, dtype) -> (material, context, steps)


def _plan(material: Material, roots: tuple, context: BakeContext, dt) -> tuple:
    """The steps of an evaluation of fragments ``roots``: the fragments they
    need in order (each once, whichever roots need it), each with its
    constant (-O0 shows what -O1 shows) and the values to free after it (never
    a root's).  The same for every band of a bake, so it is made once per
    material, roots, context and dtype (kept for the last few; the key's
    objects are held, so their ids stay theirs)."""
    key = (id(material), id(context), roots, dt)
    got = _PLANS.get(key)
    if got is not None and got[0] is material and got[1] is context:
        return got[2]
    order: list[int] = []
    seen: set = set()
    for root in roots:          # each list has inputs first, so their union does too
        for fid in needed(material, root, context):
            if fid not in seen:
                seen.add(fid)
                order.append(fid)
    frags = material.fragments
    last_reader: dict[int, int] = {}
    for fid in order:
        for r in reads(frags[fid], fid, context):
            last_reader[r] = fid
    frees: dict[int, list] = {}
    for r, fid in last_reader.items():
        if r not in roots:
            frees.setdefault(fid, []).append(r)
    consts = constant_values(material)
    steps = tuple(_Step(fid, frags[fid], _rounded(consts[fid], dt) if fid in consts else None,
                        tuple(frees.get(fid, ()))) for fid in order)
    if len(_PLANS) >= 8:
        _PLANS.clear()
    _PLANS[key] = (material, context, steps)
    return steps


def _rounded(values: tuple, dt) -> tuple:
    """A constant triple in ``dt``, rounded once; channels of the same bits are
    one object, so that matc.semantics.xp.channelwise computes a grey input's
    channels once."""
    with np.errstate(all="ignore"):
        rounded = [dt.type(x) for x in values]
    first: dict = {}
    return tuple(first.setdefault(x.tobytes(), x) for x in rounded)


def evaluate(material: Material, output: str = "color", side: str = "front", *, points: Mapping,
             context: Optional[BakeContext] = None, dtype=np.float32) -> np.ndarray:
    """The value of ``material``'s ``output`` on ``side`` at every point: an
    (N, 3) array of ``dtype``.  Raises MatcError (E700 missing layer/bitmap,
    E701 no such output or side, E703 unreadable image)."""
    return evaluate_roots(material, [output_root(material, output, side)], points=points, context=context,
                          dtype=dtype)[0]


def evaluate_roots(material: Material, roots, *, points: Mapping, context: Optional[BakeContext] = None,
                   dtype=np.float32) -> list:
    """The values of fragments ``roots`` at every point, one (N, 3) array each,
    from ONE walk of the graph: a fragment that several roots need is computed
    once (a texture set's maps share their subgraphs this way)."""
    context = context or BakeContext()
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise MatcError([diag("E901", f"precision must be float32 or float64, not {dt}")])
    n = len(np.atleast_1d(points["u"]))
    roots = tuple(roots)
    steps = _plan(material, roots, context, dt)
    ev = _Evaluator(material, points, context, dt)
    vals: dict[int, tuple] = {}
    with np.errstate(all="ignore"):
        for step in steps:
            c = step.constant
            vals[step.fid] = c if c is not None else ev.fragment(step.fid, step.frag, vals)
            for r in step.frees:        # free what nobody reads any more
                del vals[r]
        outs = [_columns(vals[root], n, dt) for root in roots]
    return outs


def _columns(channels: tuple, n: int, dt) -> np.ndarray:
    """A fragment's three channels (arrays of n, or numbers) as one (n, 3) array."""
    out = np.empty((n, 3), dtype=dt)
    for i, c in enumerate(channels):
        out[:, i] = c
    return out


def _per_point(v, n: int) -> bool:
    return isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == n


def _joined(points: Mapping, extra: Mapping) -> dict:
    """``points`` then ``extra``: each per-point array joined, what every point shares (a flat
    plane's normal, a position's z) kept."""
    n = len(points["u"])

    def join(a, b):
        if isinstance(a, tuple):
            return tuple(join(x, y) for x, y in zip(a, b))
        return np.concatenate([a, b]) if _per_point(a, n) else a
    return {k: join(v, extra[k]) for k, v in points.items()}


class _Heads:
    """The values a fragment evaluated at ``points`` alone reads: a value of the joined points
    (evaluate_joined) as its first n, each taken once."""

    def __init__(self, vals: dict, joined: set, n: int, total: int):
        self.vals, self.joined, self.n, self.total = vals, joined, n, total
        self.heads: dict = {}

    def __getitem__(self, fid: int):
        if fid not in self.joined:
            return self.vals[fid]
        got = self.heads.get(fid)
        if got is None:
            got = self.heads[fid] = tuple(c[:self.n] if _per_point(c, self.total) else c for c in self.vals[fid])
        return got


def evaluate_joined(material: Material, roots, joined_root: int, *, points: Mapping, extra: Mapping,
                    context: Optional[BakeContext] = None, dtype=np.float32) -> tuple:
    """(the values of ``roots`` at ``points``, and of ``joined_root``, one of them, at the points
    ``extra``) from one walk: the fragments ``joined_root`` needs are evaluated at both sets of
    points at once (their arrays joined), every other fragment at ``points`` alone, reading the
    first part of the joined values.  A fragment's value at a point is its value wherever else the
    point is, so these are evaluate_roots's values at ``points`` and at ``extra``.  A normal's ring
    of samples (matc.run.map_bands) is its displacement's fragments at a few points more: walked
    apart, every one of them paid its fixed cost a second time a band (bench_pbr's stone at 2048²:
    the perlin noise at the ring's 4,112 points took half the CPU of its 16,384 points')."""
    context = context or BakeContext()
    dt = np.dtype(dtype)
    roots = tuple(roots)
    n, total = len(points["u"]), len(points["u"]) + len(extra["u"])
    steps = _plan(material, roots, context, dt)
    joined = set(needed(material, joined_root, context))
    both = _Evaluator(material, _joined(points, extra), context, dt)
    alone = _Evaluator(material, points, context, dt)
    vals: dict[int, tuple] = {}
    heads = _Heads(vals, joined, n, total)
    with np.errstate(all="ignore"):
        for step in steps:
            if step.constant is not None:
                vals[step.fid] = step.constant
            elif step.fid in joined:
                vals[step.fid] = both.fragment(step.fid, step.frag, vals)
            else:
                vals[step.fid] = alone.fragment(step.fid, step.frag, heads)
            for r in step.frees:
                del vals[r]
                heads.heads.pop(r, None)
        outs = [_columns(heads[root], n, dt) for root in roots]
        ring = _columns(tuple(c[n:] if _per_point(c, total) else c for c in vals[joined_root]), total - n, dt)
    return outs, ring


# --------------------------------------------------------------------------- bake plane


def environment_along(context: BakeContext, directions: np.ndarray, dtype=np.float64) -> np.ndarray:
    """What ``context``'s environment shows along unit ``directions`` (N, 3),
    as reflection and transparency see it: (N, 3) in ``dtype``."""
    from matc.semantics.environment import seen
    d = np.asarray(directions, dtype=dtype)
    got = seen(_Evaluator(None, {}, context, dtype), (d[:, 0], d[:, 1], d[:, 2]))
    return np.stack([np.broadcast_to(np.asarray(c, dtype=dtype), (len(d),)) for c in got], axis=1)


def sample_offsets(samples: int) -> np.ndarray:
    """Sub-pixel offsets of a k x k stratified grid (samples = k*k), in [0, 1)."""
    if not 1 <= samples <= MAX_SAMPLES or math.isqrt(samples) ** 2 != samples:
        raise MatcError([diag("E901", f"--samples must be a square from 1 to {MAX_SAMPLES} (1, 4, 9, "
                                      f"16, ...), not {samples}")])
    k = math.isqrt(samples)
    return (np.arange(k, dtype=np.float64) + 0.5) / k


def image_size_problems(width: int, height: int, samples: int, max_side: int = MAX_IMAGE_SIDE) -> list[str]:
    """Why a ``width`` x ``height`` image at ``samples`` per pixel is refused
    (matc.limits): one line each; empty when it is accepted."""
    if not (1 <= width <= max_side and 1 <= height <= max_side):
        return [f"size {display(f'{width}x{height}')}: each side must be 1 to {max_side} pixels"]
    if width * height > MAX_IMAGE_PIXELS:
        return [f"size {width}x{height}: at most {MAX_IMAGE_PIXELS} pixels"]
    if 1 <= samples and width * samples > MAX_ROW_SAMPLES:
        return [f"size {width} with {samples} samples per pixel: a row holds at most {MAX_ROW_SAMPLES} "
                f"samples (width x samples), which bounds the memory of a bake"]
    return []


def plane_points(width: int, height: int, *, context: Optional[BakeContext] = None, samples: int = 1,
                 rows: Optional[tuple[int, int]] = None, side: str = "front", dtype=np.float32,
                 pixels: Optional[tuple] = None) -> dict:
    """The points of the bake plane for pixel rows ``rows`` = (first, end) of a
    ``width`` x ``height`` bake, ``samples`` per pixel, or for the pixels
    ``pixels`` = (columns, rows), two integer arrays, alone.  Points are
    ordered by row, column, then sample (or by pixel, then sample), so
    ``evaluate(...).reshape(rows, width, samples, 3).mean(axis=2)`` is the
    box-filtered band.  On the back side the normal
    and the viewer are flipped (the plane seen from behind); u and v are not
    mirrored: a bake is always in texture space."""
    context = context or BakeContext()
    dt = np.dtype(dtype)
    off = sample_offsets(samples)
    k = len(off)
    if pixels is not None:
        cols, rws = (np.asarray(p, dtype=np.float64) for p in pixels)
        xs = (cols[:, None] + off[None, :]) / width                                 # (P, k)
        ys = (rws[:, None] + off[None, :]) / height
        u = np.broadcast_to(xs[:, None, :], (len(xs), k, k)).reshape(-1).astype(dt)
        v = np.broadcast_to(1.0 - ys[:, :, None], (len(ys), k, k)).reshape(-1).astype(dt)
    else:
        y0, y1 = rows if rows is not None else (0, height)
        xs = (np.arange(width, dtype=np.float64)[:, None] + off[None, :]) / width      # (W, k)
        ys = (np.arange(y0, y1, dtype=np.float64)[:, None] + off[None, :]) / height    # (R, k)
        nr = y1 - y0
        u = np.broadcast_to(xs[None, :, None, :], (nr, width, k, k)).reshape(-1).astype(dt)
        v = np.broadcast_to(1.0 - ys[:, None, :, None], (nr, width, k, k)).reshape(-1).astype(dt)
    return surface_points(u, v, context=context, side=side, dtype=dt)


def surface_points(u: np.ndarray, v: np.ndarray, *, context: BakeContext, side: str = "front",
                   dtype=np.float32) -> dict:
    """The bake plane's points at coordinates ``u``, ``v`` (arrays of ``dtype``)."""
    dt = np.dtype(dtype)
    normal, eye, view = bake_directions(context, side)
    zero = dt.type(0.0)
    return {"u": u, "v": v, "position": (u, v, zero),
            "normal": tuple(dt.type(c) for c in normal), "eye": tuple(dt.type(c) for c in eye),
            "view": tuple(dt.type(c) for c in view)}
