"""Does a material tile the bake plane?  (``matc bake --tileable``)

A tileable bake's last column continues into its first and its last row into
its first: the material's value must repeat when u or v grows by 1.  This
pass decides, per fragment, what its value is over the bake plane, by running
each fragment's meaning (matc.semantics.table) in a namespace of *shapes*
instead of numbers; per channel a value is

* a float: a constant, known now;
* :class:`Affine`: ``c + cu u + cv v`` (cu or cv not 0): the plane's
  coordinates through geometry layers (``map_u``, ``map_v``, ``vertex``) and
  blenders and matrices by constants; ``warped``: plus a periodic term (a
  noise added to the coordinates), which a noise or a bitmap of it tiles
  through as through the plain coordinates;
* :data:`PERIODIC`: repeats across the wrap (a tiled noise and whatever is
  computed from it and constants; also a constant only the bake knows, such
  as a bitmap's texel or an image environment);
* :class:`Broken`: differs across the wrap, with the fragments that made it so
  and why (a non-linear function of u or v such as a ramp over u, a point
  light, a bitmap whose mapping does not repeat a whole number of times).

A ramp, or a sum of ramps over one mapping (what floor, fract and mod lower
to), over an affine coordinate is judged by its step across each wrap, the
value at the far edge less the value at the near one (wrap_step): the same
all along the edge, it makes the value affine in those steps plus a periodic
term (floor(4u): 4u plus one; fract(8u): periodic), whose ``bends`` name the
ramp if it reaches the output that way; varying along the edge, Broken.

A noise fragment whose mapping is affine becomes periodic (its
matc.semantics.noise.Tiling): per lattice axis whose coordinate is
``c + cu u + cv v``, the period is gcd(cu, cv) cells when both are whole
numbers.  When only one of them is non-zero and it is not whole, the
coordinate is scaled to the nearest whole number of cells (at least 1) and
W721 says by how much.  A period that does not divide the lattice's 256 holds
only inside (-256, 256); where the coordinate leaves that range (or adds a
periodic term and the range analysis does not bound it) the period is the largest power of
two dividing it (W721 again).  A span that is a multiple of 256 needs no wrap.  Anything else (non-whole
in both u and v) cannot tile: W720, as for every fragment whose value reaches
the output Broken.  The bake happens either way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Optional

from matc.diagnostics import Diagnostic, diag
from matc.ir.fragments import FragmentType, Material
from matc.ir.printer import describe
from matc.passes.fold import known_constants
from matc.passes.ranges import RangeAnalysis
from matc.semantics.arithmetic import is_sum
from matc.semantics.noise import UNTILED, Tiling
from matc.semantics.noise_tables import PERIOD
from matc.semantics.table import read_links, value
from matc.semantics.xp import BLACK, SCALAR

#: how far from a whole number a coefficient may be and still count as whole
#: (a float32 bake computes the mapping to about 1e-7 anyway)
WHOLE = 1e-6


# --------------------------------------------------------------------------- shapes


class _Shape:
    """A value that is not a known constant; the operators classify their result."""

    def __add__(self, o):
        return _add(self, o)

    __radd__ = __add__

    def __sub__(self, o):
        return _add(self, _neg(o))

    def __rsub__(self, o):
        return _add(o, _neg(self))

    def __neg__(self):
        return _neg(self)

    def __mul__(self, o):
        return _mul(self, o)

    __rmul__ = __mul__

    def _compare(self, o):
        return combine(self, o)

    __lt__ = __le__ = __gt__ = __ge__ = __eq__ = __ne__ = _compare
    __and__ = __rand__ = _compare
    __hash__ = None


class Affine(_Shape):
    """``c + cu u + cv v`` with cu or cv non-zero (``warped``: plus a periodic
    term).  ``bends``: causes as Broken's, for a value that only steps by cu
    and cv across the wraps (floor(4u), a ramp over u whose ends differ):
    where it reaches the output, or a function that needs it linear, they are
    what cannot tile."""

    def __init__(self, c: float, cu: float, cv: float, warped: bool = False, bends: tuple = ()):
        self.c, self.cu, self.cv, self.warped, self.bends = float(c), float(cu), float(cv), warped, bends

    def __repr__(self) -> str:
        return f"Affine({self.c!r}, {self.cu!r}, {self.cv!r}{', warped=True' if self.warped else ''})"

    def text(self) -> str:
        terms = [f"{'' if k == 1.0 else '-' if k == -1.0 else f'{k:g}'}{n}"
                 for k, n in ((self.cu, "u"), (self.cv, "v")) if k != 0.0]
        if self.c != 0.0:
            terms.append(f"{self.c:g}")
        if self.warped:
            terms.append("a periodic term")
        return " + ".join(terms).replace("+ -", "- ")


class _Periodic(_Shape):
    def __repr__(self) -> str:
        return "PERIODIC"


PERIODIC = _Periodic()


class Broken(_Shape):
    """Differs across the wrap; ``causes``: ((fragment id or None: the one being
    analysed, why), ...)."""

    def __init__(self, causes: tuple):
        self.causes = causes

    def __repr__(self) -> str:
        return f"Broken({self.causes!r})"


def _affine(c: float, cu: float, cv: float, warped: bool = False, bends: tuple = ()):
    if not all(map(math.isfinite, (c, cu, cv))):
        return PERIODIC                 # inf or NaN on the whole plane: nothing varies
    if cu != 0.0 or cv != 0.0:
        return Affine(c, cu, cv, warped, bends)
    return PERIODIC if warped else c


def _nonlinear(a: Affine) -> tuple:
    """Why a non-linear function of ``a`` cannot tile: what bent it, or else the function itself."""
    return a.bends or ((None, f"{NONLINEAR}{a.text()}"),)


def _broken(why: str) -> Broken:
    return Broken(((None, why),))


NONLINEAR = "it is a non-linear function of "


def _reasons(whys) -> str:
    """The reasons for one fragment, once each; non-linear functions of several
    coordinates in one phrase."""
    of = [w[len(NONLINEAR):] for w in whys if w.startswith(NONLINEAR)]
    rest = [w for w in whys if not w.startswith(NONLINEAR)]
    return "; ".join(([NONLINEAR + " and of ".join(of)] if of else []) + rest)


def combine(*args, scalar=None):
    """The shape of a function of ``args`` that is not linear: constant (its
    value ``scalar()``) when they all are, Broken when one is or one is affine,
    else PERIODIC."""
    shapes = [a for a in args if isinstance(a, _Shape)]
    if not shapes:
        return scalar() if scalar is not None else PERIODIC
    causes = tuple(c for a in shapes if isinstance(a, Broken) for c in a.causes)
    for a in shapes:
        if isinstance(a, Affine):
            causes += _nonlinear(a)
    return Broken(tuple(dict.fromkeys(causes))) if causes else PERIODIC      # once each: DAGs share causes


def _neg(a):
    if isinstance(a, Affine):
        return Affine(-a.c, -a.cu, -a.cv, a.warped, a.bends)
    return -a if not isinstance(a, _Shape) else a


def _add(a, b):
    if isinstance(a, Broken) or isinstance(b, Broken):
        return combine(a, b)
    if isinstance(a, Affine) or isinstance(b, Affine):
        # a periodic term rides along: c + cu u + cv v + p(u, v)
        warped = any(x is PERIODIC or getattr(x, "warped", False) for x in (a, b))
        a, b = (x if isinstance(x, Affine) else Affine(0.0 if x is PERIODIC else float(x), 0.0, 0.0) for x in (a, b))
        return _affine(a.c + b.c, a.cu + b.cu, a.cv + b.cv, warped, tuple(dict.fromkeys(a.bends + b.bends)))
    if a is PERIODIC or b is PERIODIC:
        return PERIODIC
    return a + b


def _scale(a: Affine, k: float):
    return _affine(a.c * k, a.cu * k, a.cv * k, a.warped, a.bends) if k == k else PERIODIC   # NaN: a constant


def _mul(a, b):
    if isinstance(a, Affine) and not isinstance(b, _Shape):
        return _scale(a, float(b))
    if isinstance(b, Affine) and not isinstance(a, _Shape):
        return _scale(b, float(a))
    return combine(a, b)


# --------------------------------------------------------------------------- the namespace


def _pure(name: str):
    fn = getattr(SCALAR, name)

    def method(self, *args):
        return combine(*args, scalar=lambda: fn(*args))
    method.__name__ = name
    return method


class ShapeMath:
    """matc.semantics' namespace over shapes, on the bake plane of ``context``."""

    def __init__(self, context, side: str):
        from matc.ir.context import bake_directions, normalize
        self.ctx = context
        normal, eye, view = bake_directions(context, side)
        position = (Affine(0.0, 1.0, 0.0), Affine(0.0, 0.0, 1.0), 0.0)
        self.points = {"position": position, "normal": normal, "eye": eye, "view": view}
        self.normalize = normalize

    @staticmethod
    def const(x) -> float:
        return float(x)

    def div(self, a, b):
        if isinstance(a, Affine) and not isinstance(b, _Shape) and b != 0.0:
            return _scale(a, 1.0 / float(b))
        return combine(a, b, scalar=lambda: SCALAR.div(a, b))

    minimum = _pure("minimum")
    maximum = _pure("maximum")
    relu = _pure("relu")
    sqrt = _pure("sqrt")
    isnan = _pure("isnan")

    @staticmethod
    def where(cond, a, b):
        if not isinstance(cond, _Shape):
            return SCALAR.where(cond, a, b)
        return combine(cond, a, b)

    @staticmethod
    def segment(v, positions):
        return combine(v, scalar=lambda: SCALAR.segment(v, positions))

    @staticmethod
    def take(seq, i):
        return combine(i, scalar=lambda: seq[i])

    # -- the scene on the bake plane ---------------------------------------------
    def surface(self, name: str):
        return self.points[name]

    def layer(self, name: str, channel: int):
        src = self.ctx.layers.get(name) if name else None
        if src is None:
            return 0.0                  # an empty name; a missing layer is E700 before any bake
        if isinstance(src, tuple):
            return float(src[0] if len(src) == 1 else src[channel])
        if src in ("u", "v", "x", "y", "z"):    # the plane's position is (u, v, 0)
            return self.points["position"]["xyz".index(src) if src in "xyz" else "uv".index(src)]
        return self.points[src][channel]

    def sum_lights(self, lit):
        total = (0.0, 0.0, 0.0)
        for light in self.ctx.lights:
            if light.kind == "directional":
                term = lit(tuple(light.color), self.normalize(light.vector, "light direction"), 1.0)
            else:
                term = (_broken("a point light's direction and distance change over the plane"),) * 3
            total = tuple(total[i] + term[i] for i in range(3))
        return total

    def by_environment(self, uniform, sky, image):
        # an image's look-up along a direction that is constant over the plane: a constant
        return {"uniform": uniform, "sky": sky, "image": lambda: (PERIODIC,) * 3}[self.ctx.environment.kind]()

    def env_color(self):
        return tuple(self.ctx.environment.color)

    def env_zenith(self):
        return tuple(self.ctx.environment.zenith)

    def env_ground(self):
        return tuple(self.ctx.environment.ground)

    def animation(self, label: str):
        return tuple(float(c) for c in self.ctx.animation(label))


# --------------------------------------------------------------------------- noise and bitmaps


def _whole(k: float) -> bool:
    return abs(k - round(k)) <= WHOLE * max(1.0, abs(k))


@dataclass(frozen=True)
class AxisTiling:
    period: int
    scale: float
    note: Optional[str]             # why the period or the scale is not the plain one (W721)


def axis_tiling(a: Affine, axis: str, reach: Optional[tuple] = None):
    """The period (and scale) of a noise axis whose coordinate is ``a``, or
    Broken when there is none.  ``reach``: (low, high) that the coordinate
    stays within over the plane (the range analysis's), for one whose
    periodic term's own range is not known here."""
    # a coefficient that is a whole 0 (below WHOLE) moves the noise by no more than rounding does
    coeffs = [k for k in (a.cu, a.cv) if not (_whole(k) and round(k) == 0)]
    note = None
    if not coeffs:
        return AxisTiling(PERIOD, 1.0, None)
    if all(_whole(k) for k in coeffs):
        cells, scale = math.gcd(*(abs(round(k)) for k in coeffs)), 1.0
    elif len(coeffs) == 1:
        span = abs(coeffs[0])
        cells = max(1, math.floor(span + 0.5))      # halves round up
        scale = cells / span
        along = "u" if coeffs[0] == a.cu else "v"
        note = (f"its {axis} ({a.text()}) spans {span:g} lattice cells across the texture in {along}, "
                f"not a whole number; --tileable scales it by {scale:.6g} to span {cells}")
    else:
        return _broken(f"its {axis} ({a.text()}) is not a whole number of lattice cells across the "
                       f"texture in both u and v, so no scale of it repeats in both")
    corners = [a.c * scale + du * a.cu * scale + dv * a.cv * scale for du in (0, 1) for dv in (0, 1)]
    known = not a.warped or (reach is not None and all(map(math.isfinite, reach)))
    low, high = (min(corners), max(corners)) if not a.warped else \
        (min(reach) * scale, max(reach) * scale) if known else (-math.inf, math.inf)
    period = cells
    if cells % PERIOD == 0:
        period = PERIOD                 # the lattice's own period already repeats
    elif PERIOD % cells and not (-PERIOD < low and high < PERIOD):
        period = math.gcd(cells, PERIOD)
        where = (f"reaches {low:g} to {high:g}, outside (-{PERIOD}, {PERIOD})" if known else
                 "adds a periodic term of unknown range")
        note = ((note + "; and ") if note else f"its {axis} ({a.text()}) spans {cells} lattice cells, but ") + (
            f"it {where}, where only a period dividing {PERIOD} holds: the noise repeats every {period} "
            f"cells instead of {cells}")
    return AxisTiling(period, scale, note)


def noise_tiling(mapping, reach=(None, None, None)):
    """(the noise's shape, its Tiling or None, notes) for a mapping triple
    (``reach``: per channel, axis_tiling's)."""
    if any(isinstance(c, Broken) for c in mapping):
        return combine(*mapping), None, ()
    periods, scales, notes = list(UNTILED), [1.0, 1.0, 1.0], []
    for i, (c, axis) in enumerate(zip(mapping, "xyz")):
        if isinstance(c, Affine):
            got = axis_tiling(c, axis, reach[i])
            if isinstance(got, Broken):
                return got, None, ()
            periods[i], scales[i] = got.period, got.scale
            if got.note:
                notes.append(got.note)
    tiling = Tiling(tuple(periods), tuple(scales))
    return PERIODIC, (tiling if tiling != Tiling() else None), tuple(notes)


def texture_shape(mapping):
    """A bitmap repeats every 1 in u and v: its look-up tiles where the mapping's
    x and y are whole multiples of u and v (or periodic, or constant)."""
    for c, axis in zip(mapping[:2], "xy"):
        if isinstance(c, Affine) and not (_whole(c.cu) and _whole(c.cv)):
            return _broken(f"the bitmap repeats every 1 in its {axis}, which is {c.text()}: "
                           f"not a whole number of repeats across the texture")
    return combine(*(c for c in mapping[:2] if not isinstance(c, Affine)))


# --------------------------------------------------------------------------- the pass


@dataclass(frozen=True)
class TilingAnalysis:
    #: per fragment the output needs, its value's shape per channel
    shapes: Mapping[int, tuple]
    #: the noise fragments made periodic: id -> Tiling (the bake context's noise_tiling)
    noise: Mapping[int, Tiling]
    #: W720 for each fragment that keeps the bake from tiling, W721 for each
    #: noise whose period or scale had to be changed
    diagnostics: tuple[Diagnostic, ...]

    @property
    def tiles(self) -> bool:
        return not any(d.code == "W720" for d in self.diagnostics)


def _kind(shape) -> str:
    if isinstance(shape, Affine) and shape.bends:
        return "non-periodic"
    return {Affine: "affine", Broken: "non-periodic", _Periodic: "periodic"}.get(type(shape), "constant")


def shape_kind(shapes: tuple) -> str:
    """'constant', 'affine', 'periodic' or 'non-periodic': the worst of the
    channels' (a value that steps by a constant across a wrap, floor(4u), is
    non-periodic, though a mod or a noise of it can be periodic)."""
    rank = ("constant", "periodic", "affine", "non-periodic")
    return max((_kind(s) for s in shapes), key=rank.index)


def _own(shape, fid: int):
    if isinstance(shape, Broken):
        return Broken(tuple((fid if f is None else f, why) for f, why in shape.causes))
    if isinstance(shape, Affine) and shape.bends:
        return Affine(shape.c, shape.cu, shape.cv, shape.warped,
                      tuple((fid if f is None else f, why) for f, why in shape.bends))
    return shape


# --------------------------------------------------------------------------- ramps


def ramp_sum(frags, fid: int, sums: dict) -> Optional[tuple]:
    """(the mapping, the ramps) when ``fid`` is a ramp or a sum (add blenders)
    of ramps that all read one mapping: what floor, fract and mod lower to
    (matc.frontend.approximate), whose pieces only make sense together.
    ``sums``: the answers for the fragments before (dependencies first)."""
    frag = frags[fid]
    if frag.TYPE == FragmentType.RAMP and frag.points:
        return frag.mapping, (fid,)
    if is_sum(frag):
        a, b = sums.get(frag.data_a), sums.get(frag.data_b)
        if a is not None and b is not None and a[0] == b[0]:
            return a[0], a[1] + b[1]
    return None


def _edge_values(x: Affine, shift: str, reach) -> Optional[tuple]:
    """(low, high) holding every value of coordinate ``x`` along the edge that
    the ``shift`` ("u" or "v") wrap leaves from (u = 0, or v = 0), where the
    value across the wrap is that plus cu (or cv): exact for a plain affine
    ``x``; for a warped one, what the range analysis's ``reach`` allows at
    both ends of the wrap.  None where nothing bounds it."""
    step, other = (x.cu, x.cv) if shift == "u" else (x.cv, x.cu)
    if not x.warped:
        return x.c + min(0.0, other), x.c + max(0.0, other)
    if reach is None or not all(map(math.isfinite, reach)):
        return None
    lo, hi = reach
    return max(lo, lo - step), min(hi, hi - step)


def wrap_step(ramps, y0: float, y1: float, step: float) -> Optional[tuple]:
    """Per colour channel, D with sum(ramps)(y + step) - sum(ramps)(y) = D for
    every y in [y0, y1], or None where it varies.  Between two breakpoints
    (a ramp's points and the segments' middles, and those moved by -step) both
    sides are polynomials of degree 3 at most, so four samples inside each
    piece decide; pieces narrower than float32 can resolve (the steps that
    floor and fract make with two points a float apart) are left out."""
    import numpy as np
    from matc.semantics.numpy_xp import NumpyMath
    from matc.semantics.ramp import ramp
    xp = NumpyMath(np.float64)
    ys = np.array([y0])               # an edge of one value (or narrower than a float32 step)
    if y0 < y1:
        cuts = {y0, y1}
        for r in ramps:
            pos = [p.pos for p in r.points]
            for q in pos + [(a + b) / 2.0 for a, b in zip(pos, pos[1:])]:
                cuts.update(t for t in (q, q - step) if y0 < t < y1)
        cuts = np.array(sorted(cuts))
        a, b = cuts[:-1], cuts[1:]
        keep = (b - a) > WHOLE * np.maximum(1.0, np.abs(a))
        if keep.any():
            a, b = a[keep], b[keep]
            ys = (a[:, None] + (b - a)[:, None] * np.array([0.2, 0.4, 0.6, 0.8])).ravel()
    with np.errstate(all="ignore"):
        def total(y):
            return sum(np.stack(ramp(xp, r, (y, y, y))) for r in ramps)
        before, after = total(ys), total(ys + step)
        diff = after - before
    if not np.all(np.isfinite(diff)):
        return None
    d = diff.mean(axis=1)
    scale = np.maximum(1.0, np.maximum(np.abs(before).max(axis=1), np.abs(after).max(axis=1)))
    if np.any(np.abs(diff - d[:, None]) > WHOLE * scale[:, None]):
        return None
    return tuple(float(round(k) if abs(k - round(k)) <= WHOLE * max(1.0, abs(k)) else k) for k in d)


def ramp_sum_shape(ramps, mapping, reach) -> tuple:
    """The shape per channel of the sum of ``ramps`` (one mapping, whose shape
    is ``mapping`` and whose range per channel ``reach``): across each wrap
    its value steps by what wrap_step finds, so it is affine in those steps
    plus a periodic term; PERIODIC where it steps by nothing; Broken where the
    step varies along the edge (a ramp over u + v / 2)."""
    steps = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]      # per wrap (u, v), per colour channel
    periodic = False
    for ch in sorted({int(r.channel) for r in ramps}):
        x = mapping[ch] if 0 <= ch < 3 else 0.0
        if isinstance(x, Broken):
            return (combine(x),) * 3
        if not isinstance(x, Affine):
            periodic |= x is PERIODIC
            continue
        mine = [r for r in ramps if int(r.channel) == ch]
        for w, shift in enumerate("uv"):
            step = x.cu if shift == "u" else x.cv
            if step == 0.0:
                continue
            edge = _edge_values(x, shift, reach[ch])
            got = None if edge is None else wrap_step(mine, edge[0], edge[1], step)
            if got is None:
                return (combine(x),) * 3
            steps[w] = [s + g for s, g in zip(steps[w], got)]
        periodic = True
    if not periodic:
        return None                 # it reads no coordinate: its meaning says what it is
    bends = ((None, f"{NONLINEAR}{' and of '.join(_mapping_text(mapping, ramps))}"),)
    return tuple(_affine(0.0, du, dv, True, bends) for du, dv in zip(*steps))


def _mapping_text(mapping, ramps) -> list:
    return list(dict.fromkeys(mapping[int(r.channel)].text() for r in ramps
                              if 0 <= int(r.channel) < 3 and isinstance(mapping[int(r.channel)], Affine)))


def analyse_tiling(material: Material, root: int, side: str, context) -> TilingAnalysis:
    """How fragment ``root`` (an output side's link) and everything it reads
    behave over the bake plane of ``context``, wrapped."""
    from matc.passes import needed_fragments
    frags = material.fragments
    order = needed_fragments(material, root, lambda frag, fid: read_links(frag, fid, context))
    consts = known_constants(material)
    ns = ShapeMath(context, side)
    ranges = RangeAnalysis(context)

    def reach(fid) -> tuple:
        """Per channel, the (low, high) of ``fid``'s value over the plane, or None."""
        got = ranges.range_of(frags, fid).channels
        return tuple((iv.lo, iv.hi) if iv.bounded and not iv.empty else None for iv in got)

    shapes: dict[int, tuple] = {}
    noise: dict[int, Tiling] = {}
    notes: list[Diagnostic] = []
    sums: dict[int, tuple] = {}
    for fid in order:
        frag = frags[fid]
        if fid in consts:
            shapes[fid] = tuple(consts[fid])
            continue
        summed = ramp_sum(frags, fid, sums)
        if summed is not None:
            sums[fid] = summed
        mapping = shapes.get(frag.mapping, BLACK) if frag.TYPE in (FragmentType.NOISE, FragmentType.TEXTURE) \
            else None
        out = None
        if summed is not None and any(isinstance(c, Affine) for c in shapes.get(summed[0], BLACK)):
            out = ramp_sum_shape([frags[r] for r in summed[1]], shapes[summed[0]], reach(summed[0]))
        if out is not None:
            pass
        elif frag.TYPE == FragmentType.NOISE:
            shape, tiling, why = noise_tiling(mapping, reach(frag.mapping) if any(
                isinstance(c, Affine) and c.warped for c in mapping) else (None,) * 3)
            out = (shape,) * 3
            if tiling is not None:
                noise[fid] = tiling
            if why:
                notes.append(diag("W721", f"{describe(fid, frag, material.ids_written)}: {'; '.join(why)}",
                                  frag.span))
        elif frag.TYPE == FragmentType.TEXTURE:
            out = (texture_shape(mapping),) * 3
        else:
            out = value(ns, frag, shapes.__getitem__, fid, context)
        shapes[fid] = tuple(_own(s, fid) for s in out)
    return TilingAnalysis(shapes, noise, tuple(_untileable(material, root, shapes) + notes))


def _untileable(material: Material, root: int, shapes: dict) -> list:
    """W720 for each fragment that keeps ``root``'s value from repeating over
    the plane, with its reasons (in order, once each)."""
    frags = material.fragments
    result = tuple(_own(s, root) for s in shapes[root])
    for i, s in enumerate(result):
        if isinstance(s, Affine):
            why = s.bends or ((root, f"its value is {s.text()}, which does not repeat"),)
            result = result[:i] + (Broken(why),) + result[i + 1:]
    whys: dict[int, dict] = {}          # fragment -> its reasons, in order, once each
    for s in result:
        for fid, why in getattr(s, "causes", ()):
            whys.setdefault(fid, {}).setdefault(why, None)
    return [diag("W720", f"{describe(fid, frags[fid], material.ids_written)} cannot tile: {_reasons(why)}; "
                        f"the bake's opposite edges will not meet", frags[fid].span)
            for fid, why in whys.items()]
