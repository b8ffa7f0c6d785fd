"""The noise fragment: Perlin or point noise of the mapping input, as grey.

``xp.noise(base, x, y, z)`` is the lattice walk (numpy: matc.runtime.noise;
GLSL: backends/glsl/lib/noise.glsl, both over :mod:`noise_tables`); NaN where
a coordinate is not finite.  This module maps it to the type's range:
ZERO_TO_ONE of Perlin is ``0.5 * s + 0.5``, which stays in [0, 1] in every
precision because s is in [-1, 1] and both operations are exact at the ends;
point MINUS_ONE_TO_ONE is ``2 * p - 1``, exact for the same reason.
"""
from __future__ import annotations

from matc.ir.fragments import Noise
from matc.semantics.xp import BLACK

#: NoiseType -> (lattice, in the type's range)
KINDS = {
    0: ("perlin", lambda xp, s: s * xp.const(0.5) + xp.const(0.5)),
    1: ("perlin", lambda xp, s: s),
    2: ("point", lambda xp, s: s),
    3: ("point", lambda xp, s: s * xp.const(2.0) - xp.const(1.0)),
}


def in_range(xp, kind: int, x, y, z):
    """The value of noise type ``kind`` at (x, y, z): one channel."""
    base, scale = KINDS[kind]
    return scale(xp, xp.noise(base, x, y, z))


def noise_value(xp, frag: Noise, inputs):
    m = inputs.get("mapping", BLACK)
    n = in_range(xp, int(frag.type), m[0], m[1], m[2])
    return (n, n, n)
