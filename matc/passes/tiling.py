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

A noise fragment whose mapping is affine becomes periodic (its
matc.semantics.noise.Tiling): per lattice axis whose coordinate is
``c + cu u + cv v``, the period is gcd(cu, cv) cells when both are whole
numbers.  When only one of them is non-zero and it is not whole, the
coordinate is scaled to the nearest whole number of cells (at least 1) and
W721 says by how much.  A period that does not divide the lattice's 256 holds
only inside (-256, 256); where the coordinate leaves that range (or adds a
periodic term, whose range is not known) the period is the largest power of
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
from matc.semantics.noise import UNTILED, Tiling
from matc.semantics.noise_tables import PERIOD
from matc.semantics.table import constant_value, read_links, value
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
    """``c + cu u + cv v`` with cu or cv non-zero (``warped``: plus a periodic term)."""

    def __init__(self, c: float, cu: float, cv: float, warped: bool = False):
        self.c, self.cu, self.cv, self.warped = float(c), float(cu), float(cv), warped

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


def _affine(c: float, cu: float, cv: float, warped: bool = False):
    if not all(map(math.isfinite, (c, cu, cv))):
        return PERIODIC                 # inf or NaN on the whole plane: nothing varies
    if cu != 0.0 or cv != 0.0:
        return Affine(c, cu, cv, warped)
    return PERIODIC if warped else c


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
            causes += ((None, f"{NONLINEAR}{a.text()}"),)
    return Broken(tuple(dict.fromkeys(causes))) if causes else PERIODIC      # once each: DAGs share causes


def _neg(a):
    if isinstance(a, Affine):
        return Affine(-a.c, -a.cu, -a.cv, a.warped)
    return -a if not isinstance(a, _Shape) else a


def _add(a, b):
    if isinstance(a, Broken) or isinstance(b, Broken):
        return combine(a, b)
    if isinstance(a, Affine) or isinstance(b, Affine):
        # a periodic term rides along: c + cu u + cv v + p(u, v)
        warped = any(x is PERIODIC or getattr(x, "warped", False) for x in (a, b))
        a, b = (x if isinstance(x, Affine) else Affine(0.0 if x is PERIODIC else float(x), 0.0, 0.0) for x in (a, b))
        return _affine(a.c + b.c, a.cu + b.cu, a.cv + b.cv, warped)
    if a is PERIODIC or b is PERIODIC:
        return PERIODIC
    return a + b


def _scale(a: Affine, k: float):
    return _affine(a.c * k, a.cu * k, a.cv * k, a.warped) if k == k else PERIODIC   # NaN: a constant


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
        from matc.runtime.context import bake_directions, normalize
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

    def env_mean(self):
        return (PERIODIC,) * 3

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


def axis_tiling(a: Affine, axis: str):
    """The period (and scale) of a noise axis whose coordinate is ``a``, or
    Broken when there is none."""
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
    low, high = min(corners), max(corners)
    period = cells
    if cells % PERIOD == 0:
        period = PERIOD                 # the lattice's own period already repeats
    elif PERIOD % cells and (a.warped or not (-PERIOD < low and high < PERIOD)):
        period = math.gcd(cells, PERIOD)
        reach = ("adds a periodic term of unknown range" if a.warped else
                 f"reaches {low:g} to {high:g}, outside (-{PERIOD}, {PERIOD})")
        note = ((note + "; and ") if note else f"its {axis} ({a.text()}) spans {cells} lattice cells, but ") + (
            f"it {reach}, where only a period dividing {PERIOD} holds: the noise repeats every {period} "
            f"cells instead of {cells}")
    return AxisTiling(period, scale, note)


def noise_tiling(mapping):
    """(the noise's shape, its Tiling or None, notes) for a mapping triple."""
    if any(isinstance(c, Broken) for c in mapping):
        return combine(*mapping), None, ()
    periods, scales, notes = list(UNTILED), [1.0, 1.0, 1.0], []
    for i, (c, axis) in enumerate(zip(mapping, "xyz")):
        if isinstance(c, Affine):
            got = axis_tiling(c, axis)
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
    return {Affine: "affine", Broken: "non-periodic", _Periodic: "periodic"}.get(type(shape), "constant")


def shape_kind(shapes: tuple) -> str:
    """'constant', 'affine', 'periodic' or 'non-periodic': the worst of the channels'."""
    rank = ("constant", "periodic", "affine", "non-periodic")
    return max((_kind(s) for s in shapes), key=rank.index)


def _own(shape, fid: int):
    if isinstance(shape, Broken):
        return Broken(tuple((fid if f is None else f, why) for f, why in shape.causes))
    return shape


def ramp_meets_itself(frag, mapping) -> bool:
    """Whether a ramp over a coordinate of one axis, ``c + k u`` (or ``v``),
    has the same colour at both edges, f(c) = f(c + k): then it meets itself
    across the wrap however it varies inside (fract, floor and mod lower to
    such ramps: fract(8u) is 0 at u = 0 and at u = 1).  A coordinate of both
    axes, or one with a periodic term added, is left to the ramp's meaning
    (which calls it non-linear)."""
    channel = int(frag.channel)
    if not 0 <= channel < 3:
        return False
    x = mapping[channel]
    if not isinstance(x, Affine) or x.warped or (x.cu != 0.0 and x.cv != 0.0):
        return False
    ends = [constant_value(frag, {frag.mapping: (t, t, t)}) for t in (x.c, x.c + x.cu + x.cv)]
    if any(e is None for e in ends):
        return False
    return all(a == b or abs(a - b) <= WHOLE * max(1.0, abs(a), abs(b)) for a, b in zip(*ends))


def analyse_tiling(material: Material, root: int, side: str, context) -> TilingAnalysis:
    """How fragment ``root`` (an output side's link) and everything it reads
    behave over the bake plane of ``context``, wrapped."""
    from matc.passes import needed_fragments
    frags = material.fragments
    order = needed_fragments(material, root, lambda frag, fid: read_links(frag, fid, context))
    consts = known_constants(material)
    ns = ShapeMath(context, side)
    shapes: dict[int, tuple] = {}
    noise: dict[int, Tiling] = {}
    notes: list[Diagnostic] = []
    for fid in order:
        frag = frags[fid]
        if fid in consts:
            shapes[fid] = tuple(consts[fid])
            continue
        mapping = shapes.get(frag.mapping, BLACK) if frag.TYPE in (FragmentType.NOISE, FragmentType.TEXTURE) \
            else None
        if frag.TYPE == FragmentType.NOISE:
            shape, tiling, why = noise_tiling(mapping)
            out = (shape,) * 3
            if tiling is not None:
                noise[fid] = tiling
            if why:
                notes.append(diag("W721", f"{describe(fid, frag, material.ids_written)}: {'; '.join(why)}",
                                  frag.span))
        elif frag.TYPE == FragmentType.TEXTURE:
            out = (texture_shape(mapping),) * 3
        elif frag.TYPE == FragmentType.RAMP and ramp_meets_itself(frag, shapes.get(frag.mapping, BLACK)):
            out = (PERIODIC,) * 3
        else:
            out = value(ns, frag, shapes.__getitem__, fid, context)
        shapes[fid] = tuple(_own(s, fid) for s in out)
    result = tuple(_own(s, root) for s in shapes[root])
    for i, s in enumerate(result):
        if isinstance(s, Affine):
            result = result[:i] + (Broken(((root, f"its value is {s.text()}, which does not repeat"),)),) + result[i + 1:]
    whys: dict[int, dict] = {}          # fragment -> its reasons, in order, once each
    for s in result:
        for fid, why in getattr(s, "causes", ()):
            whys.setdefault(fid, {}).setdefault(why, None)
    broken = [diag("W720", f"{describe(fid, frags[fid], material.ids_written)} cannot tile: {_reasons(why)}; "
                           f"the bake's opposite edges will not meet", frags[fid].span)
              for fid, why in whys.items()]
    return TilingAnalysis(shapes, noise, tuple(broken + notes))
