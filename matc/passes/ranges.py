"""Value-range analysis: per fragment, per channel, the interval its value
lies in, given the bake or scene context.

API (stable; the lowering of built-ins, lint and ``--emit ir`` build on it)::

    value_ranges(fragments, context=None) -> dict[int, Range]
    range_of(fragments, fid, context=None) -> Range
    RangeAnalysis(context=None).range_of(fragments, fid) -> Range   # incremental
    RangeAnalysis(context=None).unbounded_origins(fragments, fid) -> [fid, ...]
    Range(channels: (Interval, Interval, Interval))
    Interval(lo, hi, may_nan)          # matc.semantics.interval, re-exported

``fragments`` is a fragment mapping (``Material.fragments``), possibly a
partial or invalid graph: a link to a missing fragment, to an output, or
into a cycle reads :data:`UNBOUNDED` (anything, NaN included); an unset link
reads black, as everywhere.  Output fragments get no range.  Both functions
are pure and never raise.

Each fragment's range is its meaning in matc.semantics evaluated in the
interval namespace (matc.semantics.interval), so it holds every value the
float64 evaluator and the constant folder compute, NaN only where
``may_nan``; for float32 (the bake, the GPU) it holds every infinity and
NaN, and the finite values to within a few float32 ulps.  Two fragment types
are narrowed further by what their meaning guarantees but interval
arithmetic cannot see: a ramp lies within the colours of the points its
input's range can reach, and a texture within its image channels' range.

For the lowering of a built-in over its argument's range: ``r =
analysis.range_of(fragments, arg)``; per channel ``r.channels[i].lo`` and
``.hi`` (floats, possibly infinite) and ``.may_nan``; ``r.bounded and not
r.may_nan`` is what a ramp can cover; when it is not,
``unbounded_origins`` names what to clamp or declare in the scene.

``context`` (a matc.ir.context.BakeContext) supplies the scene:

* the surface: u, v in [0, 1]; position in [-1, 1]^3 (the bake plane's (u,
  v, 0) and the preview's unit sphere lie inside); normal and eye any unit
  vector; view (the normal in eye space) any unit vector facing the viewer,
  z >= 0 (or down to the bake's own normal . view, where the context looks
  at the plane from behind its normal), so a range holds on every surface
  matc draws, front or back;
* a geometry layer: its bake source's values (u, v, x, y, z, position,
  normal, numbers) joined with the range the scene declares for it
  (``context.layer_ranges``); a layer the context lacks is unbounded, unless
  declared;
* the context's lights (colour, direction or position) and environment
  (uniform, sky or image: an image's range is its texels' minimum and
  maximum); a bitmap bound to an image: its channels' minimum and maximum,
  unbound: unbounded;
* an animation: the value the context declares for its label, else
  unbounded (the time moves);
* an alternative: the path the context chooses.

``context=None`` is the default bake context (matc.ir.context) with
either path of an alternative possible: what holds before a renderer chose.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Mapping, Optional

from matc.diagnostics import MatcError
from matc.ir.fragments import (Alternative, Fragment, Output, Ramp, RampType, Texture,
                               fragment_key, link_fields, links)
from matc.ir.graph import Shape, topological_order
from matc.semantics.interval import (EVERYTHING, INF, Interval, ImageBounds, IntervalMath, Scene, Value,
                                     convex_hull, float32_safe, to_float32, FLOAT32_BIG)
from matc.semantics.arithmetic import is_sum
from matc.semantics.table import value
from matc.semantics.xp import BLACK

__all__ = ["Interval", "Range", "RangeAnalysis", "UNBOUNDED", "value_ranges", "range_of"]

_SURFACE_BOX = Interval(-1.0, 1.0)
_POINT_SOURCES = {"u": (Interval(0.0, 1.0),) * 3, "v": (Interval(0.0, 1.0),) * 3,
                  "x": (_SURFACE_BOX,) * 3, "y": (_SURFACE_BOX,) * 3, "z": (_SURFACE_BOX,) * 3,
                  "position": (_SURFACE_BOX,) * 3, "normal": (_SURFACE_BOX,) * 3}


@dataclass(frozen=True)
class Range:
    """A fragment's value, per channel (red, green, blue)."""
    channels: tuple

    @staticmethod
    def of(*channels: Interval) -> "Range":
        """``Range.of(iv)`` for every channel alike, or ``Range.of(r, g, b)``."""
        return Range(tuple(channels) * 3 if len(channels) == 1 else tuple(channels))

    @property
    def lo(self) -> tuple:
        return tuple(c.lo for c in self.channels)

    @property
    def hi(self) -> tuple:
        return tuple(c.hi for c in self.channels)

    @property
    def may_nan(self) -> bool:
        return any(c.may_nan for c in self.channels)

    @property
    def bounded(self) -> bool:
        return all(c.bounded for c in self.channels)

    def within(self, lo: float, hi: float) -> bool:
        """Every channel is a number in [lo, hi]."""
        return all(c.within(lo, hi) for c in self.channels)

    def hull(self, other: "Range") -> "Range":
        return Range(tuple(a.hull(b) for a, b in zip(self.channels, other.channels)))

    def __str__(self) -> str:
        """``[0, 1]`` when the channels agree, else ``([0, 1], 0.5, [0, inf] or nan)``."""
        texts = [str(c) for c in self.channels]
        return texts[0] if len(set(texts)) == 1 else "(" + ", ".join(texts) + ")"


UNBOUNDED = Range.of(EVERYTHING)
_BLACK_RANGE = Range.of(Interval.point(0.0))


# --------------------------------------------------------------------------- the scene

def _image_bounds(src) -> Optional[ImageBounds]:
    """An image's size and channel ranges (``src``: a path or a loaded Image),
    None when it cannot be read (the bake reports that)."""
    from matc.imageio.read import Image, load_image
    import numpy as np
    try:
        img = src if isinstance(src, Image) else load_image(src)
    except (MatcError, OSError, ValueError, TypeError):
        return None
    chans = []
    for c in range(img.pixels.shape[2]):
        plane = img.pixels[..., c].astype(np.float64)
        nan = bool(np.isnan(plane).any())
        chans.append(Interval(float(np.nanmin(plane)), float(np.nanmax(plane)), nan) if not np.isnan(plane).all()
                     else Interval(INF, -INF, True))
    return ImageBounds(img.width, img.height, tuple(chans))


_UNKNOWN_IMAGE = ImageBounds(1, 1, (EVERYTHING, EVERYTHING, EVERYTHING))


class _ContextScene(Scene):
    """The interval namespace's scene, from a bake context (see the module text)."""

    def __init__(self, context):
        self.ctx = context
        self._images: dict = {}

    def surface(self, name: str) -> tuple:
        if name == "view":      # a seen surface faces the viewer: its eye-space normal has z >= 0
            from matc.ir.context import bake_directions
            z = min(0.0, bake_directions(self.ctx, "front")[2][2])
            return (_SURFACE_BOX, _SURFACE_BOX, Interval(z, 1.0))
        return (_SURFACE_BOX,) * 3

    def layer(self, name: str, channel: int) -> Interval:
        src = self.ctx.layers.get(name)
        if src is None:
            got = None
        elif isinstance(src, tuple):
            got = Interval.point(src[0] if len(src) == 1 else src[channel])
        else:
            got = _POINT_SOURCES.get(src, (EVERYTHING,) * 3)[channel]
        declared = self.ctx.layer_ranges.get(name)
        if declared is not None:
            d = Interval(*declared[channel])
            got = d if got is None else got.hull(d)
        return EVERYTHING if got is None else got

    def lights(self):
        from matc.ir.context import normalize
        out = []
        for light in self.ctx.lights:
            vec = normalize(light.vector, "light direction") if light.kind == "directional" else light.vector
            out.append((light.kind, vec, light.color))
        return out

    def environment_kind(self) -> str:
        return self.ctx.environment.kind

    def environment_color(self, which: str) -> tuple:
        return getattr(self.ctx.environment, which)

    def _image(self, src) -> ImageBounds:
        key = src if isinstance(src, str) else id(src)
        if key not in self._images:
            self._images[key] = _image_bounds(src) or _UNKNOWN_IMAGE
        return self._images[key]

    def environment_image(self) -> ImageBounds:
        return self._image(self.ctx.environment.file or "")

    def environment_irradiance(self) -> tuple:
        from matc.imageio.read import image_irradiance, load_environment
        return image_irradiance(load_environment(self.ctx.environment.file or ""))

    def bitmap(self, frag) -> tuple:
        names = (frag.layer_r, frag.layer_g, frag.layer_b)
        src = self.ctx.bitmaps.get(frag.bitmap)
        img = self._image(src) if src is not None else _UNKNOWN_IMAGE
        chans = []
        for name in names:
            c = _image_channel(src, name) if src is not None and img is not _UNKNOWN_IMAGE else None
            chans.append(EVERYTHING if c is None else img.channels[c])
        return (ImageBounds(img.width, img.height, tuple(chans)),
                tuple(k if name else None for k, name in enumerate(names)))

    def animation(self, label: str) -> tuple:
        v = self.ctx.animations.get(label)
        return tuple(Interval.point(c) for c in v) if v is not None else (EVERYTHING,) * 3


def _image_channel(src, layer: str) -> Optional[int]:
    from matc.imageio.read import Image, load_image
    return (src if isinstance(src, Image) else load_image(src)).channel(layer)


# --------------------------------------------------------------------------- narrowing

def _ramp_bound(frag: Ramp, x: Range) -> Optional[Range]:
    """Within the colours of the points the input can reach, for ramps whose
    colours are finite in float32 too (1e308 is an infinity there, and +inf
    mixed with -inf NaN) and whose segment lengths are finite; NaN only from
    a NaN input."""
    pts = frag.points
    pos = [p.pos for p in pts]
    if not pts or not all(-FLOAT32_BIG <= c <= FLOAT32_BIG for p in pts for c in p.rgb) \
            or not all(math.isfinite(b - a) for a, b in zip(pos, pos[1:]) if math.isfinite(a) and math.isfinite(b)):
        return None
    if not 0 <= int(frag.channel) < 3:          # an undefined channel (an invalid graph): no bound
        return None
    v = x.channels[int(frag.channel)]
    # float32 holds the positions rounded (4e-286 is 0 there, on a point at 0):
    # what either precision reaches
    reach = _reached(pos, v) | _reached([to_float32(p) for p in pos], v)
    out = []
    for ch in range(3):
        iv = Interval.of([pts[i].rgb[ch] for i in sorted(reach)])
        if frag.type == RampType.LINEAR:
            iv = convex_hull(iv, iv)
        elif frag.type == RampType.SMOOTH and not iv.empty:
            # the smoothed weight may round a few units past [0, 1]
            err = 16.0 * 2.0 ** -53 * max(abs(iv.lo), abs(iv.hi)) + 2.0 ** -1070
            iv = Interval(iv.lo - err, iv.hi + err)
        out.append(Interval(iv.lo, iv.hi, v.may_nan))
    return Range(tuple(out))


def _reached(pos: list, v: Interval) -> set:
    """The points whose colours a ramp of positions ``pos`` takes or mixes for
    inputs in ``v``."""
    if v.empty:
        return set()
    if not all(a < b for a, b in zip(pos, pos[1:])):
        return set(range(len(pos)))
    reach = {0} if v.lo <= pos[0] else set()
    if v.hi >= pos[-1]:
        reach.add(len(pos) - 1)
    for i in range(len(pos) - 1):
        if v.lo < pos[i + 1] and pos[i] < v.hi:
            reach.update((i, i + 1))
        elif v.lo <= pos[i] == v.hi:        # only the segment's start: its own colour
            reach.add(i)
    return reach


def _texture_bound(frag: Texture, scene: _ContextScene, m: Range) -> Optional[Range]:
    """Within the image channels' ranges (a bilinear mix of texels); NaN only
    where the mapping is not finite."""
    img, chans = scene.bitmap(frag)
    coords = m.channels[:2]
    nan = any(c.may_nan or not c.bounded for c in coords)
    out = []
    for c, iv in zip(chans, img.channels):
        if c is None:
            out.append(Interval(0.0, 0.0, nan))
            continue
        if iv.may_nan or not iv.bounded:
            return None
        if frag.filtered:           # two rows mixed, then the rows mixed: two roundings
            iv = convex_hull(convex_hull(iv, iv), convex_hull(iv, iv))
        out.append(Interval(iv.lo, iv.hi, nan))
    return Range(tuple(out))


#: The most fragments of an add tree searched for summed ramps (a lowered
#: built-in has at most 3 chains of 16 ramps and their 47 adds).
_SUM_TREE_LIMIT = 128


def ramp_sum_leaves(frag: Fragment, fragments: Mapping[int, Fragment]) -> Optional[tuple]:
    """The linear ramps an add blender sums, when that is all it sums (two
    or more, all reading one fragment): how matc.frontend.approximate lowers
    a built-in; None otherwise."""
    if not is_sum(frag):
        return None
    # An input that is neither an add nor a ramp (a + b * c, a chain of adds of
    # products) is what the walk would stop at, later: without a walk
    for r in (frag.data_a, frag.data_b):
        k = fragments.get(r) if r is not None else None
        if not (is_sum(k) or isinstance(k, Ramp)):
            return None
    leaves, stack, seen = [], [frag], 0
    while stack:
        f = stack.pop()
        seen += 1
        if seen > _SUM_TREE_LIMIT:
            return None
        if is_sum(f):
            kids = [fragments.get(r) if r is not None else None for r in (f.data_a, f.data_b)]
            if any(k is None or k is f for k in kids):
                return None
            stack.extend(kids)
        elif isinstance(f, Ramp) and f.type == RampType.LINEAR and f.points and 0 <= int(f.channel) < 3:
            leaves.append(f)
        else:
            return None
    return tuple(leaves) if len(leaves) > 1 and len({r.mapping for r in leaves}) == 1 else None


def _ramp_sum_bound(leaves: tuple, x: Range) -> Optional[Range]:
    """The range of summed linear ramps (``leaves``) over their input's range
    ``x``: per input channel their sum is piecewise linear, so it lies
    between its values at the input range's ends and at the breakpoints
    inside; the channels' parts add.  (Each ramp's range alone adds as if
    the ramps were independent: sin's ramps each rise to 1 and back, their
    sum never passes 1.)  A few float32 units of slack per ramp cover the
    bake's rounding.  None where a point is not finite or out of order."""
    import numpy as np
    by_channel: dict = {}
    for r in leaves:
        pos = [p.pos for p in r.points]
        if not all(math.isfinite(c) for p in r.points for c in (p.pos, *p.rgb)) \
                or any(a >= b for a, b in zip(pos, pos[1:])):
            return None
        by_channel.setdefault(int(r.channel), []).append(r)
    lo, hi, nan = [0.0] * 3, [0.0] * 3, False
    for c, ramps in by_channel.items():
        v = x.channels[c]
        nan = nan or v.may_nan
        if v.empty:
            continue
        if not v.bounded:
            return None
        xs = np.array(sorted({v.lo, v.hi} | {p.pos for r in ramps for p in r.points if v.lo < p.pos < v.hi}))
        for j in range(3):
            total = sum(np.interp(xs, [p.pos for p in r.points], [p.rgb[j] for p in r.points]) for r in ramps)
            slack = 2.0 ** -20 * sum(max(abs(p.rgb[j]) for p in r.points) for r in ramps)
            lo[j] += float(np.min(total)) - slack
            hi[j] += float(np.max(total)) + slack
    return Range(tuple(Interval(a, b, nan) for a, b in zip(lo, hi)))


# --------------------------------------------------------------------------- the pass

def _fragment_range(frag: Fragment, fid: int, ns: IntervalMath, got: Mapping[int, Range], context,
                    leaves: Optional[tuple] = None) -> Range:
    r = _meaning_range(frag, fid, ns, got, context, leaves)
    return Range(tuple(float32_safe(c) for c in r.channels))


def _meaning_range(frag: Fragment, fid: int, ns: IntervalMath, got: Mapping[int, Range], context,
                   leaves: Optional[tuple] = None) -> Range:
    values: dict = {}

    def link_value(ref) -> tuple:
        # one Value per input, so that a fragment reading one input twice (x * x) says so
        if ref not in values:
            values[ref] = tuple(Value(c) for c in got.get(ref, UNBOUNDED).channels)
        return values[ref]

    def link_range(ref) -> Range:
        return _BLACK_RANGE if ref is None else got.get(ref, UNBOUNDED)

    if isinstance(frag, Alternative) and context is None:       # either path
        paths = [link_range(r) for r in (frag.alt_a, frag.alt_b) if r is not None]
        out = paths[0] if paths else _BLACK_RANGE
        return out.hull(paths[1]) if len(paths) > 1 else out
    if isinstance(frag, Ramp):
        # Every branch of the ramp's meaning takes a point's colour or mixes two
        # neighbours' (matc.semantics.ramp), which _ramp_bound bounds: it is
        # as tight as the intervals of the meaning, and a 46-point ramp's
        # meaning costs a hundred interval operations.
        narrow = _ramp_bound(frag, link_range(frag.mapping))
        if narrow is not None:
            return narrow
    try:
        vals = value(ns, frag, link_value, fid, context)
    except (TypeError, ValueError, AttributeError, KeyError, IndexError, OverflowError):
        return UNBOUNDED            # a field of the wrong type (an invalid graph)
    except MatcError:
        return UNBOUNDED            # a context the evaluator refuses too (a light of no direction)
    result = Range(tuple(v.iv if isinstance(v, Value) else Interval.point(v) for v in vals))
    narrow = None
    if isinstance(frag, Texture):
        narrow = _texture_bound(frag, ns.scene, link_range(frag.mapping) if frag.mapping is not None
                                else Range.of(*(Interval.point(c) for c in BLACK)))
    elif leaves is not None:
        narrow = _ramp_sum_bound(leaves, link_range(leaves[0].mapping))
    if narrow is not None:
        result = Range(tuple(a.intersect(b) for a, b in zip(result.channels, narrow.channels)))
    return result


def _memo_key(frag: Fragment, fid: int, numbers: Mapping[int, int], leaves: Optional[tuple]) -> tuple:
    """What a fragment's range depends on: what it computes, its inputs'
    ranges (by their numbers, _number; an input not computed is UNBOUNDED's),
    which of its links name one input (x * x), for an alternative, which it
    is (a scene chooses per fragment), and for summed ramps, the ramps and
    their input's range."""
    refs = [getattr(frag, name) for name in link_fields(frag)]
    summed = None if leaves is None else (tuple(fragment_key(r) for r in leaves),
                                          numbers.get(leaves[0].mapping, _UNBOUNDED_NUMBER))
    # the links' ids left out (their ranges and repeats are in the key), so
    # that another material's fragment that computes the same shares the entry
    return (fragment_key(frag, with_links=False),
            tuple([numbers.get(r, _UNBOUNDED_NUMBER) if r is not None else None for r in refs]),
            tuple([refs.index(r) for r in refs]), (fid, frag.name) if isinstance(frag, Alternative) else None, summed)


#: The ranges computed in the default context, by memo key (RangeAnalysis):
#: a range is a function of its key alone there (fragment ids matter only to
#: alternatives, whose key holds theirs), so analyses may share them.
#: Each entry is (the range, its number).
_SHARED: dict = {}
#: Entries kept at most (then all are dropped): bounds the memory of a long server.
_SHARED_MOST = 200_000

#: A number for each range value met (by its channels), which memo keys hold
#: instead of the range: an int hashes and compares at once, three intervals
#: do not.  A number is never given again, so equal numbers are equal ranges
#: always, and a key made before the table was emptied can only miss.
_NUMBERS: dict = {}
_NEXT_NUMBER = itertools.count(1)
_UNBOUNDED_NUMBER = 0
_NUMBERS[UNBOUNDED.channels] = _UNBOUNDED_NUMBER


def _number(r: Range) -> int:
    n = _NUMBERS.get(r.channels)
    if n is None:
        if len(_NUMBERS) >= _SHARED_MOST:
            _NUMBERS.clear()
            _NUMBERS[UNBOUNDED.channels] = _UNBOUNDED_NUMBER
        n = _NUMBERS[r.channels] = next(_NEXT_NUMBER)
    return n


class RangeAnalysis:
    """The ranges of one graph that may grow, under one context: what the
    lowering keeps while it adds fragments, so that asking about each new
    argument costs what is new, not the whole graph again.

    ``range_of(fragments, fid)`` computes what ``fid`` reads and has not been
    computed yet; a fragment is computed again only when the mapping holds
    another object under its id.  (The lowering only adds fragments; a graph
    whose fragments change under their ids should get a new analysis.)"""

    def __init__(self, context=None):
        from matc.ir.context import BakeContext
        self.context = context
        self._ns = IntervalMath(_ContextScene(context if context is not None else BakeContext()))
        self._got: dict[int, Range] = {}
        self._numbers: dict[int, int] = {}      # the number of each range in _got (_number)
        self._of: dict[int, Fragment] = {}      # the fragment each range in _got is of
        # a fragment's memo key -> its range; in the default context shared by
        # every analysis in the process, since a file's materials compute the
        # same constants, noises and blends over and over
        self._known: dict = _SHARED if context is None else {}

    def _fresh(self, fragments: Mapping[int, Fragment], fid) -> bool:
        return fid in self._got and self._of.get(fid) is fragments.get(fid)

    def _compute(self, fragments: Mapping[int, Fragment], order) -> None:
        for fid in order:
            frag = fragments[fid]
            if not isinstance(frag, Fragment) or isinstance(frag, Output):
                continue
            leaves = ramp_sum_leaves(frag, fragments)
            key = _memo_key(frag, fid, self._numbers, leaves)
            known = self._known.get(key)
            if known is None:
                if len(self._known) >= _SHARED_MOST:
                    self._known.clear()
                r = _fragment_range(frag, fid, self._ns, self._got, self.context, leaves)
                known = self._known[key] = (r, _number(r))
            self._got[fid], self._numbers[fid] = known
            self._of[fid] = frag

    def range_of(self, fragments: Mapping[int, Fragment], fid: int) -> Range:
        """``fid``'s range; UNBOUNDED for an id that is missing, an output, or
        on a cycle."""
        if fid not in fragments:
            return UNBOUNDED
        succ: dict = {}
        stack = [fid]
        while stack:                # what fid reads that is not known yet
            i = stack.pop()
            if i in succ or self._fresh(fragments, i):
                continue
            f = fragments[i]
            self._got.pop(i, None)
            self._numbers.pop(i, None)
            succ[i] = [r for r in links(f) if r in fragments and not self._fresh(fragments, r)] \
                if isinstance(f, Fragment) else []
            stack.extend(succ[i])
        self._compute(fragments, topological_order(succ))      # fragments on a cycle are left out
        return self._got.get(fid, UNBOUNDED)

    def unbounded_origins(self, fragments: Mapping[int, Fragment], fid: int) -> list[int]:
        """Where ``fid``'s range stops being bounded: the fragments it reads
        (itself included) whose range has an infinite end or NaN while every
        input's range has neither (an undeclared layer, an animation, an
        unbound bitmap, a division by a range holding 0), in the mapping's
        order; empty when ``fid``'s range is bounded and NaN-free."""
        def clean(r: Range) -> bool:
            return r.bounded and not r.may_nan

        if fid not in fragments or clean(self.range_of(fragments, fid)):
            return []
        seen, stack, out = {fid}, [fid], set()
        while stack:
            i = stack.pop()
            f = fragments[i]
            inputs = [r for r in links(f) if r in fragments] if isinstance(f, Fragment) else []
            dirty = [r for r in inputs if not clean(self.range_of(fragments, r))]
            if not dirty:
                out.add(i)
            for r in dirty:
                if r not in seen:
                    seen.add(r)
                    stack.append(r)
        return [i for i in fragments if i in out]

    def ranges(self, fragments: Mapping[int, Fragment], shape: Optional[Shape] = None) -> dict[int, Range]:
        """Every fragment's range (outputs excepted); ``shape``: the shape of
        the material these fragments are (matc.ir.graph.shape_of), where the
        caller has it: its order is the one made here when nothing is known yet."""
        if shape is not None and not self._got:
            order = shape.order
        else:
            succ = {fid: [r for r in links(f) if r in fragments] if isinstance(f, Fragment) else []
                    for fid, f in fragments.items() if not self._fresh(fragments, fid)}
            for fid in succ:
                self._got.pop(fid, None)
                self._numbers.pop(fid, None)
            order = topological_order(succ)
        self._compute(fragments, order)
        return {fid: self._got.get(fid, UNBOUNDED) for fid, f in fragments.items()
                if isinstance(f, Fragment) and not isinstance(f, Output)}


def value_ranges(fragments: Mapping[int, Fragment], context=None, shape: Optional[Shape] = None) -> dict[int, Range]:
    """Every fragment's :class:`Range` (outputs excepted) under ``context``
    (a BakeContext, or None: see the module text); ``shape``: see
    RangeAnalysis.ranges.  Pure; never raises."""
    return RangeAnalysis(context).ranges(fragments, shape)


def range_of(fragments: Mapping[int, Fragment], fid: int, context=None) -> Range:
    """The :class:`Range` of fragment ``fid`` alone (what it reads is computed,
    nothing else).  UNBOUNDED for an id that is missing, an output or on a
    cycle.  To ask about many fragments of a growing graph, keep one
    :class:`RangeAnalysis`."""
    return RangeAnalysis(context).range_of(fragments, fid)
