"""The array namespace ``xp`` the fragment meanings are written against (the
contract, as ``typing.Protocol`` classes), and its realisation for plain
Python floats.

Values are scalars of the namespace (a float, a numpy array, a recorded GLSL
expression, an interval, a tiling shape); colours are triples of them.  ``+``,
``-``, ``*``, unary ``-`` and the comparisons are the operators (IEEE 754 for
floats, numpy arrays and the recorder's nodes alike); everything else is a
method of one of three layers of the contract:

* :class:`Arithmetic`: what the folded meanings use (matc.passes.fold folds in
  ScalarMath); every namespace has it;
* :class:`Scene`: the surface, the lights and the environment's colours, for
  namespaces that evaluate a surface (the folder's does not: those fragments
  are never constant);
* :class:`Namespace`: also noise, bitmap and image look-ups (the tiling
  analysis reads noise and textures itself, so its namespace stops at Scene).

tests/test_semantics.py checks that the Protocols are exactly what the
meanings use, and that each namespace implements its layer.
"""
from __future__ import annotations

import math
from typing import Callable, Protocol


class Arithmetic(Protocol):
    """The operations of the meanings that fold (semantics.arithmetic, .ramp)."""

    def const(self, x):
        """The number ``x`` (a field of the fragment) as a namespace value (the
        evaluator's dtype, a float32 literal in GLSL)."""

    def div(self, a, b):
        """IEEE division (no ZeroDivisionError, no driver folding)."""

    def minimum(self, a, b):
        """IEEE 754-2019 minimum (NaN propagates, -0.0 < +0.0)."""

    def maximum(self, a, b):
        """IEEE 754-2019 maximum."""

    def relu(self, a):
        """``max(a, 0)``, NaN propagating, +0.0 for -0.0 (numpy's ``maximum(a, 0)``)."""

    def sqrt(self, a):
        """IEEE square root (NaN below zero)."""

    def where(self, cond, a, b):
        """``a`` where ``cond`` holds, else ``b``."""

    def isnan(self, a):
        """Whether ``a`` is NaN."""

    def segment(self, v, positions):
        """The first i with positions[i] <= v < positions[i+1], else -1."""

    def take(self, seq, i):
        """``seq[i]`` of a tuple of numbers."""


class Scene(Arithmetic, Protocol):
    """The surface point, the lights and the environment's colours."""

    def surface(self, name: str):
        """A triple: ``position``, ``normal``, ``eye`` or ``view``."""

    def layer(self, name: str, channel: int):
        """Channel ``channel`` of geometry layer ``name``."""

    def sum_lights(self, lit: Callable):
        """The sum over the scene's lights of ``lit(colour, L, attenuation)``,
        a triple, starting from zero."""

    def animation(self, label: str):
        """The animated value ``label``, a triple."""

    def by_environment(self, uniform: Callable, sky: Callable, image: Callable):
        """The result of the branch for the environment's kind
        (matc.semantics.environment)."""

    def env_color(self):
        """A uniform environment's colour."""

    def env_zenith(self):
        """A sky's colour at the zenith."""

    def env_ground(self):
        """A sky's colour at the ground."""


class Namespace(Scene, Protocol):
    """Also noise, bitmaps, an image environment and the integer steps of a
    look-up (matc.semantics.bitmap)."""

    def noise(self, base: str, x, y, z, period: tuple = ()):
        """``base`` "perlin" or "point"; NaN where a coordinate is not finite;
        ``period``: the lattice's period per axis (matc.semantics.noise)."""

    def bitmap(self, frag):
        """A texture's image and the channel each of its layers reads."""

    def image_size(self, image):
        """(width, height) of an image."""

    def texel(self, image, channel: int, row, column):
        """One channel of the texel at integer (row, column)."""

    def env_bitmap(self):
        """An image environment's image and the channel of each colour channel."""

    def env_irradiance(self):
        """An image environment's irradiance coefficients."""

    def atan2(self, y, x):
        """The angle of (x, y)."""

    def asin(self, x):
        """The arc sine."""

    def floor(self, a):
        """The largest whole number at most ``a``."""

    def isfinite(self, a):
        """Whether ``a`` is neither infinite nor NaN."""

    def to_int(self, a):
        """A whole value as an integer of the namespace."""

    def to_float(self, n):
        """An integer of the namespace as a value."""

    def imin(self, a, b):
        """Integer minimum."""

    def imod(self, a, b):
        """Integer modulo, the sign of ``b`` (Python's ``%``)."""

    def iclamp(self, a, low, high):
        """``a`` clamped to [low, high], integers."""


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
