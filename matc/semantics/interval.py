"""Interval arithmetic: the ``xp`` namespace whose values are sets of floats.

A fourth realisation of :mod:`matc.semantics` (after Python floats, numpy and
the GLSL recorder): each value is an :class:`Interval`, every operation of the
contract (:mod:`matc.semantics.xp`) returns an interval holding every result
the operation can give for operands in its operands' intervals, and a
comparison returns a :class:`Truth` (whether it can be true, whether it can
be false), on which ``where`` takes the hull of the branches it may take.  So
the range of a fragment is its one meaning evaluated over intervals and
cannot disagree with what the evaluator computes.

Why the bounds hold for the float64 evaluation (the reference path, and the
constant folder) and not only for real arithmetic: each end is computed with
the same correctly rounded float64 operation the evaluator performs, and
rounding is monotone, so ``fl(a + b)`` for ``a`` in [a0, a1] lies in
[fl(a0 + b0), fl(a1 + b1)]; products and quotients take the extremes of their
corners.  IEEE special values are tracked: ``inf - inf``, ``0 * inf``, ``0 /
0`` and ``inf / inf`` set ``may_nan``; a divisor whose interval holds 0 gives
both infinities (the sign of a zero is not tracked).  A float32 evaluation
(the bake's and the GPU's) overflows and underflows far sooner: every value's
ends are widened for that (:func:`float32_safe`), so its infinities and NaN
are within the bounds too; elsewhere it rounds to within a few float32 ulps
of them.

Interval arithmetic forgets that two operands are one value, so four
identities are tracked by object identity, each sound for every point: ``x *
x`` is never negative; ``x - floor(x)`` is in [0, 1]; ``A * (1 - t) + B *
t`` with ``t`` in [0, 1] (a fade, a ramp segment, a bilinear look-up) lies
in the hull of A and B, widened by its rounding error (:func:`convex_hull`);
and the dot product of two unit vectors (the surface's normal, eye and view,
a directional light's direction) lies in [-1, 1] (:data:`UNIT_DOT`).

Scene primitives (the surface, layers, lights, environment, bitmaps, noise,
animation) come from a :class:`Scene` that the caller supplies
(matc.passes.ranges builds it from a bake context).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
import operator
from typing import Callable, NamedTuple, Optional, Sequence

from matc.semantics.xp import ScalarMath

INF = math.inf
_U = 2.0 ** -53                 # float64 unit roundoff
_TINY = 2.0 ** -1070            # more than the underflow error of a few operations


# --------------------------------------------------------------------------- intervals

class Interval(NamedTuple):
    """The values one channel can take: every non-NaN value lies in [lo, hi]
    (the ends may be -inf and +inf), and NaN is possible where ``may_nan``.
    ``lo > hi`` is the empty interval: no number at all (then only NaN, or
    nothing).  -0.0 and +0.0 are not told apart.  (Immutable; a named tuple
    rather than a dataclass because the analysis makes millions of them, and
    a frozen dataclass costs ten times as much to make.)"""
    lo: float = -INF
    hi: float = INF
    may_nan: bool = False

    @staticmethod
    def point(x: float) -> "Interval":
        """Exactly ``x`` (NaN: the empty interval that may be NaN)."""
        x = float(x)
        return Interval(x, x) if x == x else NAN_ONLY

    @staticmethod
    def of(values: Sequence[float]) -> "Interval":
        """The smallest interval holding ``values`` (NaN among them: may_nan)."""
        nums = [float(v) for v in values if v == v]
        return Interval(min(nums, default=INF), max(nums, default=-INF), len(nums) < len(values))

    @property
    def empty(self) -> bool:
        """No number is possible (NaN may still be)."""
        return self.lo > self.hi

    @property
    def bounded(self) -> bool:
        """Both ends are finite (an empty interval is bounded)."""
        return self.empty or (math.isfinite(self.lo) and math.isfinite(self.hi))

    @property
    def is_point(self) -> bool:
        return self.lo == self.hi and not self.may_nan

    def contains(self, x: float) -> bool:
        return self.may_nan if x != x else self.lo <= x <= self.hi

    def within(self, lo: float, hi: float) -> bool:
        """Every value is a number in [lo, hi]."""
        return not self.may_nan and (self.empty or (lo <= self.lo and self.hi <= hi))

    def hull(self, other: "Interval") -> "Interval":
        return Interval(min(self.lo, other.lo), max(self.hi, other.hi), self.may_nan or other.may_nan)

    def intersect(self, other: "Interval") -> "Interval":
        return Interval(max(self.lo, other.lo), min(self.hi, other.hi), self.may_nan and other.may_nan)

    def __str__(self) -> str:
        """``[0, 1]``, ``0.5`` for one value, ``[0, inf] or nan``, ``nan``
        (only NaN); six significant digits, -0 as 0."""
        if self.empty:
            return "nan" if self.may_nan else "[]"
        body = _number(self.lo) if self.lo == self.hi else f"[{_number(self.lo)}, {_number(self.hi)}]"
        return body + (" or nan" if self.may_nan else "")


def _number(x: float) -> str:
    return f"{x + 0.0:g}"            # + 0.0: -0.0 prints as 0


#: Magnitudes past which float32 may overflow to an infinity, and below which
#: it may underflow to 0 (its largest finite value is 3.4e38, its smallest
#: normal 1.2e-38; rounding differences stay far inside these margins).
FLOAT32_BIG = 1e38
FLOAT32_TINY = 1e-36


def to_float32(x: float) -> float:
    """``x`` rounded to the nearest float32 (overflow to inf), as the float32
    evaluator and a GPU both hold it."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def float32_safe(a: Interval) -> Interval:
    """``a`` widened so that float32's overflow and underflow stay inside it:
    an end past FLOAT32_BIG becomes an infinity, a non-zero end below
    FLOAT32_TINY becomes 0.  So the inf and NaN that only a float32 evaluation
    reaches (1e30 * 1e30 - 1e60) are flagged too."""
    lo, hi, nan = a
    if lo > hi or (-FLOAT32_BIG <= lo and hi <= FLOAT32_BIG and not 0.0 < lo < FLOAT32_TINY
                   and not -FLOAT32_TINY < hi < 0.0):
        return a                # (nearly every interval: nothing to widen)
    if hi > FLOAT32_BIG:
        hi = INF
    if lo < -FLOAT32_BIG:
        lo = -INF
    if 0.0 < lo < FLOAT32_TINY:
        lo = 0.0
    if -FLOAT32_TINY < hi < 0.0:
        hi = 0.0
    return a if (lo, hi) == (a.lo, a.hi) else Interval(lo, hi, nan)


EVERYTHING = Interval(-INF, INF, True)
#: Where the dot product of two unit vectors lies once rounded: unit vectors
#: in float32 and three products and two sums stay far inside the margin.
UNIT_DOT = Interval(-1.0 - 1e-6, 1.0 + 1e-6)
NAN_ONLY = Interval(INF, -INF, True)
UNIT = Interval(0.0, 1.0)


def _has_inf(a: Interval) -> bool:
    return not a.empty and (a.lo == -INF or a.hi == INF)


def _has_finite(a: Interval) -> bool:
    return not a.empty and a.lo < INF and a.hi > -INF and not (a.lo == a.hi and math.isinf(a.lo))


def _corners(op: Callable, a: Interval, b: Interval, nan: bool = False, also: tuple = ()) -> Interval:
    """``op`` over a box whose extremes lie at its corners, or are ``also``;
    NaN at a corner (inf - inf, inf / inf) is possible, and the other corners
    bound the values around it."""
    alo, ahi, a_nan = a
    blo, bhi, b_nan = b
    if alo > ahi or blo > bhi:
        return NAN_ONLY if (a_nan or b_nan) else Interval(INF, -INF)
    return _bound((op(alo, blo), op(alo, bhi), op(ahi, blo), op(ahi, bhi)), nan or a_nan or b_nan, also)


def _bound(got: tuple, nan: bool, also: tuple = ()) -> Interval:
    """The interval of the four corners ``got`` and ``also`` (_corners')."""
    nums = [g for g in got if g == g]
    if also:
        nums += also
    return Interval(min(nums), max(nums), nan or len(nums) < 4) if nums else NAN_ONLY


# add, sub and mul are _corners of operator.add, .sub and .mul written out
# (the analysis makes millions of them): the same corners in the same order.

def add(a: Interval, b: Interval) -> Interval:
    alo, ahi, a_nan = a
    blo, bhi, b_nan = b
    if alo > ahi or blo > bhi:
        return NAN_ONLY if (a_nan or b_nan) else Interval(INF, -INF)
    return _bound((alo + blo, alo + bhi, ahi + blo, ahi + bhi), a_nan or b_nan)


def sub(a: Interval, b: Interval) -> Interval:
    alo, ahi, a_nan = a
    blo, bhi, b_nan = b
    if alo > ahi or blo > bhi:
        return NAN_ONLY if (a_nan or b_nan) else Interval(INF, -INF)
    return _bound((alo - blo, alo - bhi, ahi - blo, ahi - bhi), a_nan or b_nan)


def mul(a: Interval, b: Interval) -> Interval:
    alo, ahi, a_nan = a
    blo, bhi, b_nan = b
    if -INF < alo <= ahi < INF and -INF < blo <= bhi < INF:     # no 0 * inf can arise
        return _bound((alo * blo, alo * bhi, ahi * blo, ahi * bhi), a_nan or b_nan)
    # 0 * inf is NaN wherever a zero inside one meets an infinite end of the other
    zero_inf = (a.contains(0.0) and _has_inf(b)) or (b.contains(0.0) and _has_inf(a))
    # around a 0 * inf corner, 0 times the finite values of the other side is 0
    finite_zero = (a.contains(0.0) and _has_finite(b)) or (b.contains(0.0) and _has_finite(a))
    return _corners(operator.mul, a, b, zero_inf, (0.0,) if zero_inf and finite_zero else ())


def square(a: Interval) -> Interval:
    """``x * x`` of one value: never negative."""
    if a.empty:
        return a
    hi = max(a.lo * a.lo, a.hi * a.hi)
    lo = 0.0 if a.lo <= 0.0 <= a.hi else min(a.lo * a.lo, a.hi * a.hi)
    return Interval(lo, hi, a.may_nan)


def div(a: Interval, b: Interval) -> Interval:
    """IEEE division: x / 0 is an infinity of either sign (the zero's sign is
    not tracked), 0 / 0 and inf / inf are NaN."""
    if a.empty or b.empty or not (b.lo <= 0.0 <= b.hi):
        return _corners(ScalarMath.div, a, b)
    nan = a.may_nan or b.may_nan or a.contains(0.0) or (_has_inf(a) and _has_inf(b))
    if a.lo == 0.0 == a.hi:          # 0 / y: a zero, or NaN where y is 0
        return Interval(0.0, 0.0, True)
    return Interval(-INF, INF, nan)


def neg(a: Interval) -> Interval:
    return Interval(-a.hi, -a.lo, a.may_nan)


def minimum(a: Interval, b: Interval) -> Interval:
    if a.empty or b.empty:
        return NAN_ONLY if (a.may_nan or b.may_nan) else Interval(INF, -INF)
    return Interval(min(a.lo, b.lo), min(a.hi, b.hi), a.may_nan or b.may_nan)


def maximum(a: Interval, b: Interval) -> Interval:
    if a.empty or b.empty:
        return NAN_ONLY if (a.may_nan or b.may_nan) else Interval(INF, -INF)
    return Interval(max(a.lo, b.lo), max(a.hi, b.hi), a.may_nan or b.may_nan)


def sqrt(a: Interval) -> Interval:
    nan = a.may_nan or (not a.empty and a.lo < 0.0)
    if a.empty or a.hi < 0.0:
        return NAN_ONLY if nan else a
    return Interval(math.sqrt(max(a.lo, 0.0)), math.sqrt(a.hi), nan)


def floor(a: Interval) -> Interval:
    def f(x):
        return float(math.floor(x)) if math.isfinite(x) else x
    return a if a.empty else Interval(f(a.lo), f(a.hi), a.may_nan)


def _exact_end(x: float) -> bool:
    """Ends that a convex combination cannot pass even when rounded: 0 and
    +-2**k (a weight and its rounded complement never sum above 1)."""
    return x == 0.0 or (math.isfinite(x) and abs(x) >= 2.0 ** -1000 and math.frexp(x)[0] in (0.5, -0.5))


def convex_hull(a: Interval, b: Interval) -> Interval:
    """Bounds of ``A * fl(1 - t) + B * t`` computed in float64, for A in
    ``a``, B in ``b``, finite, and t in [0, 1]: the hull, widened by the
    rounding of three operations (4 units of roundoff of the largest
    magnitude), except at ends that rounding cannot pass (:func:`_exact_end`)."""
    h = a.hull(b)
    if h.empty:
        return h
    err = 4.0 * _U * max(abs(h.lo), abs(h.hi)) + _TINY
    lo = h.lo if _exact_end(h.lo) else h.lo - err
    hi = h.hi if _exact_end(h.hi) else h.hi + err
    return Interval(lo, hi, False)


# --------------------------------------------------------------------------- truth

@dataclass(frozen=True)
class Truth:
    """A condition over a set of points: whether it can hold, whether it can fail."""
    can_true: bool
    can_false: bool

    def __and__(self, other: "Truth") -> "Truth":
        return Truth(self.can_true and other.can_true, self.can_false or other.can_false)

    def __bool__(self):
        raise TypeError("an interval condition has no single truth value; use xp.where")


def _compare(a: Interval, b: Interval, holds: Callable, fails: Callable) -> Truth:
    """``holds(a, b)``: some pair satisfies the comparison; ``fails``: some pair
    does not.  NaN makes every comparison false."""
    if a.empty or b.empty:
        return Truth(False, True)
    return Truth(holds(a, b), fails(a, b) or a.may_nan or b.may_nan)


_COMPARISONS = {
    "<": (lambda a, b: a.lo < b.hi, lambda a, b: a.hi >= b.lo),
    "<=": (lambda a, b: a.lo <= b.hi, lambda a, b: a.hi > b.lo),
    ">": (lambda a, b: a.hi > b.lo, lambda a, b: a.lo <= b.hi),
    ">=": (lambda a, b: a.hi >= b.lo, lambda a, b: a.lo < b.hi),
    "==": (lambda a, b: a.lo <= b.hi and b.lo <= a.hi,
           lambda a, b: not (a.lo == a.hi == b.lo == b.hi)),
}


# --------------------------------------------------------------------------- values

class Value:
    """A namespace value: an interval, plus what it was computed from where
    that keeps an identity (see the module text).  ``+``, ``-``, ``*``, unary
    ``-`` and the comparisons are the contract's operators."""
    __slots__ = ("iv", "floor_of", "complement_of", "weights", "unit", "dot")

    def __init__(self, iv: Interval, floor_of=None, complement_of=None, weights=(), unit=None, dot=None):
        self.iv = float32_safe(iv)
        self.unit = unit                    # (vector, i): this is component i of a unit vector
        self.dot = dot                      # (vectors, indices): a partial dot product of two
        self.floor_of = floor_of            # this is floor(floor_of)
        self.complement_of = complement_of  # this is 1 - complement_of
        self.weights = weights              # ((t, factor interval, is 1 - t), ...): this is factor * weight

    def __add__(self, other):
        other = wrap(other)
        got = add(self.iv, other.iv)
        mixed = _mix(self, other)
        if mixed is not None:
            got = got.intersect(mixed)
        dot = None
        if self.dot and other.dot and self.dot[0] == other.dot[0] and not self.dot[1] & other.dot[1]:
            dot = (self.dot[0], self.dot[1] | other.dot[1])
            if len(dot[1]) == 3:            # the dot product of two unit vectors
                got = got.intersect(UNIT_DOT)
        return Value(got, dot=dot)

    __radd__ = __add__

    def __sub__(self, other):
        other = wrap(other)
        if other.floor_of is self and not self.iv.empty:
            finite = not self.iv.may_nan and self.iv.bounded
            return Value(Interval(0.0, 1.0, not finite))
        got = Value(sub(self.iv, other.iv))
        if self.iv.is_point and self.iv.lo == 1.0:
            got.complement_of = other
        return got

    def __rsub__(self, other):
        return wrap(other) - self

    def __mul__(self, other):
        other = wrap(other)
        if other is self:
            return Value(square(self.iv))
        weights = []
        for w, f in ((other, self), (self, other)):
            if w.complement_of is not None:
                weights.append((w.complement_of, f.iv, True))
            weights.append((w, f.iv, False))
        dot = None
        if self.unit and other.unit and self.unit[1] == other.unit[1]:
            dot = (frozenset((self.unit[0], other.unit[0])), frozenset((self.unit[1],)))
        return Value(mul(self.iv, other.iv), weights=tuple(weights), dot=dot)

    __rmul__ = __mul__

    def __neg__(self):
        unit = (("-", self.unit[0]), self.unit[1]) if self.unit else None
        return Value(neg(self.iv), unit=unit)

    def _cmp(self, other, op) -> Truth:
        holds, fails = _COMPARISONS[op]
        return _compare(self.iv, wrap(other).iv, holds, fails)

    def __lt__(self, other):
        return self._cmp(other, "<")

    def __le__(self, other):
        return self._cmp(other, "<=")

    def __gt__(self, other):
        return self._cmp(other, ">")

    def __ge__(self, other):
        return self._cmp(other, ">=")

    def __eq__(self, other):
        return self._cmp(other, "==")

    __hash__ = object.__hash__


def wrap(x) -> Value:
    """A namespace value from a value, an interval or a number.  A number is
    what float32 makes of it too (float32_safe): 1e308 is finite in float64
    and an infinity in a bake, where a ramp mixing it with -1e308 is NaN."""
    if isinstance(x, Value):
        return x
    if isinstance(x, Interval):
        return Value(x)
    return Value(float32_safe(Interval.point(x)))


def _mix(a: Value, b: Value) -> Optional[Interval]:
    """The convex-combination bound of ``a + b`` when they are ``A * (1 - t)``
    and ``B * t`` (either order) of one weight t in [0, 1], A and B finite."""
    for t, fa, comp_a in a.weights:
        for u, fb, comp_b in b.weights:
            if u is t and comp_a != comp_b and t.iv.within(0.0, 1.0) \
                    and fa.within(-INF, INF) and fb.within(-INF, INF) \
                    and not (fa.empty or fb.empty) and fa.bounded and fb.bounded:
                return convex_hull(fa, fb)
    return None


def truth(cond) -> Truth:
    if isinstance(cond, Truth):
        return cond
    return Truth(bool(cond), not bool(cond))


# --------------------------------------------------------------------------- the namespace

@dataclass(frozen=True)
class ImageBounds:
    """What the analysis knows of an image: its size (for the look-up's index
    arithmetic) and each channel's interval."""
    width: int
    height: int
    channels: tuple                     # of Interval


class Scene:
    """The scene primitives an :class:`IntervalMath` reads (matc.passes.ranges
    implements them from a bake context).  Triples are of :class:`Interval`."""

    def surface(self, name: str) -> tuple:
        raise NotImplementedError

    def layer(self, name: str, channel: int) -> Interval:
        raise NotImplementedError

    def lights(self) -> Sequence:
        """Per light: ("directional", unit vector, colour) or ("point", position, colour)."""
        raise NotImplementedError

    def environment_kind(self) -> str:
        raise NotImplementedError

    def environment_color(self, which: str) -> tuple:
        """``color``, ``zenith`` or ``ground``: three numbers."""
        raise NotImplementedError

    def environment_image(self) -> ImageBounds:
        raise NotImplementedError

    def bitmap(self, frag) -> tuple:
        """(ImageBounds, per colour channel the image channel it reads or None)."""
        raise NotImplementedError

    def animation(self, label: str) -> tuple:
        raise NotImplementedError


def _segments(iv: Interval, positions) -> set:
    hits = {i for i in range(len(positions) - 1)
            if not iv.empty and iv.lo < positions[i + 1] and positions[i] <= iv.hi
            and positions[i] < positions[i + 1]}
    outside = iv.may_nan or iv.empty or not (positions[0] <= iv.lo and iv.hi < positions[-1]) \
        or any(not positions[i] < positions[i + 1] for i in range(len(positions) - 1))
    return hits | ({-1} if outside or not hits else set())


class IntervalMath:
    """matc.semantics' ``xp`` over :class:`Value` objects (see the module text)."""

    def __init__(self, scene: Scene):
        self.scene = scene

    # -- arithmetic -------------------------------------------------------
    @staticmethod
    def const(x) -> Value:
        return wrap(x)

    @staticmethod
    def div(a, b) -> Value:
        return Value(div(wrap(a).iv, wrap(b).iv))

    @staticmethod
    def minimum(a, b) -> Value:
        return Value(minimum(wrap(a).iv, wrap(b).iv))

    @staticmethod
    def maximum(a, b) -> Value:
        return Value(maximum(wrap(a).iv, wrap(b).iv))

    @staticmethod
    def relu(a) -> Value:
        iv = wrap(a).iv
        return Value(iv if iv.empty else Interval(max(iv.lo, 0.0), max(iv.hi, 0.0), iv.may_nan))

    @staticmethod
    def sqrt(a) -> Value:
        return Value(sqrt(wrap(a).iv))

    @staticmethod
    def floor(a) -> Value:
        a = wrap(a)
        return Value(floor(a.iv), floor_of=a)

    @staticmethod
    def where(cond, a, b):
        t = truth(cond)
        if not t.can_false:
            return a
        if not t.can_true:
            return b
        return Value(wrap(a).iv.hull(wrap(b).iv))

    @staticmethod
    def isnan(a) -> Truth:
        iv = wrap(a).iv
        return Truth(iv.may_nan, not iv.empty)

    @staticmethod
    def isfinite(a) -> Truth:
        iv = wrap(a).iv
        some_finite = not iv.empty and iv.lo < INF and iv.hi > -INF
        return Truth(some_finite, iv.may_nan or _has_inf(iv))

    @staticmethod
    def segment(v, positions) -> Value:
        """Which segments [p_i, p_i+1) ``v`` can fall in, and -1 if none: at
        the positions and at their float32 roundings (4e-286 is 0 there)."""
        iv = wrap(v).iv
        return Value(Interval.of(sorted(_segments(iv, positions) | _segments(iv, [to_float32(p) for p in positions]))))

    @staticmethod
    def take(seq, i) -> Value:
        iv = wrap(i).iv
        lo = max(int(iv.lo), 0) if not iv.empty else 0
        hi = min(int(iv.hi), len(seq) - 1) if not iv.empty else -1
        # the entries as float32 holds them too (wrap): a ramp's colours and positions
        return Value(float32_safe(Interval.of(seq[lo:hi + 1])) if hi >= lo else Interval(INF, -INF))

    # -- integers (the bitmap look-up's indices) ---------------------------
    @staticmethod
    def to_int(a) -> Value:
        return wrap(a)

    @staticmethod
    def to_float(a) -> Value:
        return wrap(a)

    imin = minimum

    @staticmethod
    def imod(a, m) -> Value:
        iv = wrap(a).iv
        if not iv.empty and 0 <= iv.lo and iv.hi < m:
            return Value(iv)
        return Value(Interval(0.0, float(m - 1)))

    @staticmethod
    def iclamp(a, lo, hi) -> Value:
        iv = wrap(a).iv
        return Value(Interval(min(max(iv.lo, lo), hi), max(min(iv.hi, hi), lo)) if not iv.empty
                     else Interval(lo, hi))

    # -- transcendental (environment coordinates only) --------------------
    @staticmethod
    def atan2(y, x) -> Value:
        nan = wrap(y).iv.may_nan or wrap(x).iv.may_nan
        pi = math.nextafter(math.pi, INF)
        return Value(Interval(-pi, pi, nan))

    @staticmethod
    def asin(x) -> Value:
        iv = wrap(x).iv
        half = math.nextafter(math.pi / 2, INF)
        return Value(Interval(-half, half, iv.may_nan or not iv.within(-1.0, 1.0)))

    # -- the scene ----------------------------------------------------------
    def surface(self, name: str) -> tuple:
        unit = name in ("normal", "eye", "view")
        return tuple(Value(c, unit=((name,), i) if unit else None) for i, c in enumerate(self.scene.surface(name)))

    def layer(self, name: str, channel: int) -> Value:
        return Value(self.scene.layer(name, channel))

    def sum_lights(self, lit) -> tuple:
        from matc.semantics.lighting import point_light
        zero = self.const(0.0)
        total = (zero, zero, zero)
        for k, (kind, vector, colour) in enumerate(self.scene.lights()):
            col = tuple(self.const(c) for c in colour)
            if kind == "directional":
                L = tuple(Value(Interval.point(c), unit=(("light", k), i)) for i, c in enumerate(vector))
                att = self.const(1.0)
            else:
                L, att = point_light(self, tuple(self.const(c) for c in vector), self.surface("position"))
            term = lit(col, L, att)
            total = tuple(total[i] + term[i] for i in range(3))
        return total

    def by_environment(self, uniform, sky, image):
        kind = self.scene.environment_kind()
        got = {"uniform": uniform, "sky": sky, "image": image}[kind]()
        if kind != "sky":
            return got
        # The semantics look along unit directions only, so a sky's weight is
        # in [0, 1] (to within the rounding of a float32 unit vector): its
        # value lies between ground and zenith, which intervals over the
        # components of a reflected direction cannot see.
        out = []
        for v, g, z in zip(got, self.scene.environment_color("ground"), self.scene.environment_color("zenith")):
            lo, hi = min(g, z), max(g, z)
            m = 2e-6 * max(abs(g), abs(z)) + _TINY
            out.append(Value(wrap(v).iv.intersect(Interval(lo - m, hi + m))))
        return tuple(out)

    def env_color(self):
        return tuple(self.const(c) for c in self.scene.environment_color("color"))

    def env_zenith(self):
        return tuple(self.const(c) for c in self.scene.environment_color("zenith"))

    def env_ground(self):
        return tuple(self.const(c) for c in self.scene.environment_color("ground"))

    def env_bitmap(self):
        img = self.scene.environment_image()
        return img, ((0, 1, 2) if len(img.channels) >= 3 else (0, 0, 0))

    def env_irradiance(self):
        """An image's irradiance coefficients (matc.semantics.environment):
        nine numbers per channel, known exactly once the image is read."""
        return tuple(tuple(self.const(c) for c in k) for k in self.scene.environment_irradiance())

    @staticmethod
    def image_size(img: ImageBounds):
        return img.width, img.height

    @staticmethod
    def texel(img: ImageBounds, channel: int, row, column) -> Value:
        return Value(img.channels[channel])

    def bitmap(self, frag):
        return self.scene.bitmap(frag)

    def noise(self, base: str, x, y, z, period: tuple = ()) -> Value:
        """Perlin in [-1, 1] and point in [0, 1] (both clamped there by
        matc.engines.noise, tiled or not: ``period`` changes no bound); NaN
        where a coordinate is not finite."""
        ivs = [wrap(c).iv for c in (x, y, z)]
        nan = any(iv.may_nan or _has_inf(iv) for iv in ivs)
        if any(iv.empty or (iv.lo == iv.hi and not math.isfinite(iv.lo)) for iv in ivs):
            return Value(NAN_ONLY)
        return Value(Interval(-1.0 if base == "perlin" else 0.0, 1.0, nan))

    def animation(self, label: str) -> tuple:
        return tuple(Value(c) for c in self.scene.animation(label))
