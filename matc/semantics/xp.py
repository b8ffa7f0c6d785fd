"""The array namespace ``xp`` the fragment meanings are written against, and
its realisation for plain Python floats.

Values are scalars of the namespace (a float, a numpy array, a recorded GLSL
expression); colours are triples of them.  ``+``, ``-``, ``*``, unary ``-`` and
the comparisons are the operators (IEEE 754 for floats, numpy arrays and the
recorder's nodes alike); everything else is a method:

* ``const(x)``: the number ``x`` (a field of the fragment) as a namespace value
  (the evaluator's dtype, a float32 literal in GLSL);
* ``div(a, b)``: IEEE division (no ZeroDivisionError, no driver folding);
* ``minimum``/``maximum``: IEEE 754-2019 (NaN propagates, -0.0 < +0.0);
* ``relu(x)``: ``max(x, 0)``, NaN propagating, +0.0 for -0.0 (numpy's ``maximum(x, 0)``);
* ``sqrt``, ``where(cond, a, b)``, ``isnan``;
* ``segment(v, positions)``: the first i with positions[i] <= v <
  positions[i+1], else -1; ``take(seq, i)``: ``seq[i]`` of a tuple of numbers.

Namespaces that evaluate a surface also provide the scene (the folder's does
not: those fragments are never constant): ``surface(name)`` (a triple:
``position``, ``normal``, ``eye``, ``view``), ``layer(name, channel)``,
``sum_lights(f)`` (the sum over the scene's lights of ``f(colour, L,
attenuation)``, a triple, starting from zero), ``noise(base, x, y, z)``
(``base`` "perlin" or "point", NaN where a coordinate is not finite),
``animation(label)``, the environment's values and branch
(:mod:`matc.semantics.environment`) with ``atan2`` and ``asin``, and the
bitmaps' ``bitmap(frag)``, ``image_size``, ``texel`` with the integer steps of
a look-up (:mod:`matc.semantics.bitmap`).
"""
from __future__ import annotations

import math


class ScalarMath:
    """The ``xp`` namespace for Python floats: IEEE 754 semantics, never raises."""

    @staticmethod
    def const(x) -> float:
        return float(x)

    @staticmethod
    def div(a: float, b: float) -> float:
        try:
            return a / b
        except ZeroDivisionError:
            if a != a or a == 0.0:
                return math.nan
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
    def relu(a: float) -> float:
        return a if a != a or a > 0.0 else 0.0        # as numpy: -0.0 gives +0.0

    @staticmethod
    def sqrt(a: float) -> float:
        return math.sqrt(a) if a >= 0.0 else math.nan if a == a else a

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    @staticmethod
    def isnan(a) -> bool:
        return a != a

    @staticmethod
    def segment(v, positions) -> int:
        for i in range(len(positions) - 1):
            if positions[i] <= v < positions[i + 1]:
                return i
        return -1

    @staticmethod
    def take(seq, i):
        return seq[i]


SCALAR = ScalarMath()

BLACK = (0.0, 0.0, 0.0)


def dot(a, b):
    """a.b summed left to right (the order every namespace computes)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def channelwise(f, *triples) -> tuple:
    """``(f(a[0], b[0], ...), f(a[1], b[1], ...), f(a[2], b[2], ...))`` of the
    triples a, b, ...; where every triple is grey (its channels one object: a
    noise, a grey constant) that is one value, computed once, since every
    operation is pure.  The evaluator's arrays gain (a third of the work on
    grey values); Python floats and the recorder, which prints one node per
    value anyway, get the same values."""
    if all(t[0] is t[1] is t[2] for t in triples):
        v = f(*(t[0] for t in triples))
        return (v, v, v)
    return tuple(f(*(t[i] for t in triples)) for i in range(3))
