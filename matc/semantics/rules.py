"""What each fragment computes: the one table that the constant folder, the
evaluator and the GLSL writer all read, so they cannot disagree.

Values are colour triples ``(r, g, b)``.  Each rule is written once against an
array namespace ``xp`` that provides the few operations IEEE arithmetic in
Python does not: ``div`` (no ZeroDivisionError), ``minimum``/``maximum``
(NaN-propagating, -0.0 < +0.0), ``where`` and ``isnan``.  ``SCALAR`` below is
that namespace for plain Python floats (the folder, with no numpy import); the
evaluator supplies a numpy one.  ``+``, ``-`` and ``*`` are Python's operators,
which are IEEE 754 for floats and numpy arrays alike.

Choices where the published text is open (documented in matc-language(7)):

* FADE selects exactly: control == 1 gives A, control == 0 gives B, unchanged,
  so an inf or NaN on the input that is faded out does not leak through
  (``inf * 0``).  Otherwise ``A*c + B*(1-c)``.
* MATRIX uses the 3x3 upper-left block of the row-major matrix (the fourth
  input element is 0, so the fourth column never contributes) and skips
  coefficients that are exactly 0: the matrix is a compile-time constant, so
  ``0 * inf`` would only be an accident of the encoding.  A row is summed left
  to right starting from its first non-zero term; a row of zeros gives +0.0.
  So the identity matrix is exactly the identity, NaN and -0.0 included.
* CLAMP is IEEE 754-2019 minimum/maximum: NaN in gives NaN out, and -0.0 is
  below +0.0.
* RAMP: below the first position the first colour, above the last the last;
  NaN in gives NaN out.  SQUARE picks the closest point (ties go to the lower
  one), as the published text says; LINEAR interpolates; SMOOTH applies
  smoothstep 3t^2 - 2t^3 within the segment.  A segment whose two positions
  coincide is empty, so coincident positions never divide by zero.
  Non-finite values (ramp_weight, ramp_mix): a weight (after smoothing) of
  exactly 0 or 1 selects that end's colour, so an input exactly on a point
  gives that point's colour even when the neighbour's is inf or NaN; within a
  segment with an infinite end a finite input takes the finite end's colour
  (the weight is 0 below +inf, 1 above -inf), never ``inf / inf``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

from matc.ir.fragments import (Blender, BlendType, Clamp, Fragment, FragmentType,
                 Matrix, Ramp, RampType)


class ScalarMath:
    """The ``xp`` namespace for Python floats: IEEE 754 semantics, never raises."""

    @staticmethod
    def div(a: float, b: float) -> float:
        try:
            return a / b
        except ZeroDivisionError:
            if a != a or a == 0.0:
                return math.nan
            return math.copysign(math.inf, a) * math.copysign(1.0, b)
        except OverflowError:  # pragma: no cover - float division does not overflow
            return math.copysign(math.inf, a) * math.copysign(1.0, b)

    @staticmethod
    def minimum(a: float, b: float) -> float:
        if a != a or b != b:
            return math.nan
        if a < b:
            return a
        if b < a:
            return b
        return a if math.copysign(1.0, a) < 0 else b   # equal: -0.0 wins

    @staticmethod
    def maximum(a: float, b: float) -> float:
        if a != a or b != b:
            return math.nan
        if a > b:
            return a
        if b > a:
            return b
        return b if math.copysign(1.0, a) < 0 else a   # equal: +0.0 wins

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    @staticmethod
    def isnan(a) -> bool:
        return a != a

    @staticmethod
    def mul(a, b):
        return a * b

    segment = staticmethod(lambda v, positions: ramp_segment(v, positions))

    @staticmethod
    def take(seq, i):
        return seq[i]


SCALAR = ScalarMath()


# --------------------------------------------------------------------------- blender

@dataclass(frozen=True)
class BlendOp:
    """How one blend type computes, in Python and in GLSL."""
    symbol: str                          # in the language and in IR dumps
    channel: Callable                    # (xp, a, b, c) -> value, per channel
    glsl: str                            # per-component GLSL expression template


def _fade(xp, a, b, c):
    mixed = a * c + b * (1.0 - c)
    return xp.where(c == 1.0, a, xp.where(c == 0.0, b, mixed))


BLEND_OPS: dict[BlendType, BlendOp] = {
    BlendType.FADE: BlendOp("mix", _fade, "matc_fade({a}, {b}, {c})"),
    BlendType.ADD: BlendOp("+", lambda xp, a, b, c: a + b, "({a} + {b})"),
    BlendType.SUBTRACT: BlendOp("-", lambda xp, a, b, c: a - b, "({a} - {b})"),
    BlendType.MULTIPLY: BlendOp("*", lambda xp, a, b, c: a * b, "({a} * {b})"),
    # GLSL compilers fold x / 0.0 and 0.0 / x to 0.0: the helper spells IEEE out
    BlendType.DIVIDE: BlendOp("/", lambda xp, a, b, c: xp.div(a, b), "matc_divide({a}, {b})"),
}

BLACK = (0.0, 0.0, 0.0)


def blend(xp, frag: Blender, a, b, c):
    """``a``, ``b``, ``c``: triples (missing links read as black)."""
    op = BLEND_OPS[frag.type].channel
    return tuple(op(xp, a[i], b[i], c[i]) for i in range(3))


def clamp(xp, frag: Clamp, x):
    f = xp.minimum if frag.min else xp.maximum
    return tuple(f(x[i], lim) for i, lim in enumerate(frag.limit))


#: GLSL for clamp, by the ``min`` field: helpers of backends/glsl.py that are
#: xp.minimum/xp.maximum (GLSL's own min()/max() leave NaN and -0.0 open).
CLAMP_GLSL = {True: "matc_minimum({x}, {limit})", False: "matc_maximum({x}, {limit})"}


def matrix_rows(frag: Matrix):
    """Per output channel, the (input channel, coefficient) terms that count."""
    m = frag.matrix
    return tuple(tuple((j, m[4 * i + j]) for j in range(3) if m[4 * i + j] != 0.0)
                 for i in range(3))


def matrix(xp, frag: Matrix, x):
    out = []
    for terms in matrix_rows(frag):
        acc = None
        for j, k in terms:
            t = x[j] * k if k != 1.0 else x[j]
            acc = t if acc is None else acc + t
        out.append(0.0 if acc is None else acc)
    return tuple(out)


def ramp_segment(v, positions) -> int:
    """Scalar ``segment``: the first i with positions[i] <= v < positions[i+1], or -1."""
    for i in range(len(positions) - 1):
        if positions[i] <= v < positions[i + 1]:
            return i
    return -1


def ramp_weight(xp, v, p0, p1):
    """How far ``v`` (finite, p0 <= v < p1) is along the segment: (v - p0) /
    (p1 - p0), except at an infinite end, where the finite input is infinitely
    far from it (``inf / inf`` would be NaN): 0 (the lower colour) when p1 is
    +inf, else 1 (the upper colour) when p0 is -inf."""
    t = xp.div(v - p0, p1 - p0)
    t = xp.where(p0 == -math.inf, 1.0, t)
    return xp.where(p1 == math.inf, 0.0, t)


def ramp_mix(xp, c0, c1, t):
    """``c0 * (1 - t) + c1 * t``, except that a weight of exactly 0 or 1 selects
    that colour, so a point's colour is exact at the point and an inf or NaN
    on the other end does not leak in (``inf * 0``)."""
    mixed = c0 * (1.0 - t) + c1 * t
    return xp.where(t == 0.0, c0, xp.where(t == 1.0, c1, mixed))


def ramp(xp, frag: Ramp, x):
    """Ramp lookup, written once for every ``xp`` (the folder's scalars and the
    evaluator's arrays).  Besides the common operations it uses ``xp.segment(v,
    positions)`` (see :func:`ramp_segment`) and ``xp.take(seq, i)``.

    Every branch is computed and then selected with ``where``, so the scalar and
    the array paths perform the same IEEE operations in the same order."""
    v = x[int(frag.channel)]
    pts = frag.points
    if not pts:
        return BLACK
    nan = math.nan
    first, last = pts[0], pts[-1]
    if len(pts) == 1:
        return tuple(xp.where(xp.isnan(v), nan, c) for c in first.rgb)
    pos = tuple(p.pos for p in pts)
    i = xp.segment(v, pos)
    found = i >= 0
    j = xp.where(found, i, 0)
    k = j + 1
    p0, p1 = xp.take(pos, j), xp.take(pos, k)
    if frag.type == RampType.SQUARE:
        lower = (v - p0) <= (p1 - v)
    else:
        t = ramp_weight(xp, v, p0, p1)
        if frag.type == RampType.SMOOTH:
            t = t * t * (3.0 - 2.0 * t)
    out = []
    for ch in range(3):
        col = tuple(p.rgb[ch] for p in pts)
        c0, c1 = xp.take(col, j), xp.take(col, k)
        if frag.type == RampType.SQUARE:
            val = xp.where(lower, c0, c1)
        else:
            val = ramp_mix(xp, c0, c1, t)
        # unordered points (from decoded data): last colour, like "above the end"
        val = xp.where(found, val, last.rgb[ch])
        val = xp.where(v >= last.pos, last.rgb[ch], val)
        val = xp.where(v <= first.pos, first.rgb[ch], val)
        out.append(xp.where(xp.isnan(v), nan, val))
    return tuple(out)


# --------------------------------------------------------------------------- the table

@dataclass(frozen=True)
class Rule:
    #: the value reads the surface, the scene or a bitmap, so it is never constant
    """What the table knows about one fragment type."""
    surface_dependent: bool
    #: scalar evaluation for constant inputs: (xp, frag, inputs) -> triple, or None
    #: where the folder cannot evaluate it
    constant: Optional[Callable] = None


def _inputs(frag, vals, *names):
    return [vals.get(getattr(frag, n), BLACK) if getattr(frag, n) is not None else BLACK for n in names]


RULES: dict[FragmentType, Rule] = {
    FragmentType.COLOR: Rule(False, lambda xp, f, v: f.rgb),
    FragmentType.LIGHT: Rule(True),
    FragmentType.REFLECTION: Rule(True),
    FragmentType.TRANSPARENCY: Rule(True),
    FragmentType.VOLUME: Rule(True),
    FragmentType.VIEW: Rule(True),
    FragmentType.GEOMETRY: Rule(True),
    FragmentType.TEXTURE: Rule(True),
    # Noise of a constant is constant, but the folder leaves it to the evaluator.
    FragmentType.NOISE: Rule(False, None),
    FragmentType.BLENDER: Rule(False, lambda xp, f, v: blend(xp, f, *_inputs(f, v, "data_a", "data_b", "control"))),
    FragmentType.CLAMP: Rule(False, lambda xp, f, v: clamp(xp, f, *_inputs(f, v, "data"))),
    FragmentType.MATRIX: Rule(False, lambda xp, f, v: matrix(xp, f, *_inputs(f, v, "data"))),
    FragmentType.RAMP: Rule(False, lambda xp, f, v: ramp(xp, f, *_inputs(f, v, "mapping"))),
    FragmentType.ANIMATION: Rule(True),
    # Which path is taken is the renderer's (or the scene file's) choice: not constant.
    FragmentType.ALTERNATIVE: Rule(True),
    FragmentType.OUTPUT: Rule(True),
}


def constant_value(frag: Fragment, input_values: dict) -> Optional[tuple]:
    """The fragment's value when all its inputs are the constants in
    ``input_values`` (id -> triple), or None when it cannot be known."""
    rule = RULES[frag.TYPE]
    if rule.surface_dependent or rule.constant is None:
        return None
    return tuple(float(x) for x in rule.constant(SCALAR, frag, input_values))
