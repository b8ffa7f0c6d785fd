"""What the environment shows along a direction, and the ambient light it
gives at a normal: read by light, reflection and transparency.

The environment is the scene's: ``xp.by_environment(uniform=, sky=, image=)``
takes the branch of the scene's kind (the evaluator knows it; a shader
branches on a uniform, so an engine may change it), and ``xp.env_color()``,
``env_zenith()``, ``env_ground()``, ``env_bitmap()`` (the equirectangular
image and its RGB channels, looked up bilinearly with v clamped) and
``env_mean()`` (its cosine-weighted mean, computed once per image) are its
values.

A sky is linear in z between ground (-z) and zenith (+z), so its irradiance is
exact: a + b * (2/3) n.z; random normals (falloff f) average n to n * (1 - f/2).
An image is equirectangular with z up: u = 1/2 + atan2(y, x) / 2pi, v = 1/2 +
asin(z) / pi.
"""
from __future__ import annotations

import math

from matc.semantics.bitmap import lookup


def _sky(xp, t):
    return tuple(g + (z - g) * t for z, g in zip(xp.env_zenith(), xp.env_ground()))


def _equirectangular(xp, d):
    z = xp.minimum(xp.maximum(d[2], xp.const(-1.0)), xp.const(1.0))
    u = xp.const(0.5) + xp.atan2(d[1], d[0]) * xp.const(1.0 / (2.0 * math.pi))
    v = xp.const(0.5) + xp.asin(z) * xp.const(1.0 / math.pi)
    return u, v


def seen(xp, d):
    """The environment along unit direction ``d``."""
    return xp.by_environment(
        uniform=xp.env_color,
        sky=lambda: _sky(xp, (xp.const(1.0) + d[2]) * xp.const(0.5)),
        image=lambda: lookup(xp, *xp.env_bitmap(), *_equirectangular(xp, d), filtered=True, clamp_v=True))


def irradiance(xp, n, falloff):
    """Ambient light at unit normal ``n``: the environment's cosine-weighted mean
    over the hemisphere, normalised so a uniform environment gives its colour."""
    def sky():
        nz = n[2] * (xp.const(1.0) - falloff * xp.const(0.5))
        return _sky(xp, (xp.const(1.0) + nz * xp.const(2.0 / 3.0)) * xp.const(0.5))
    return xp.by_environment(uniform=xp.env_color, sky=sky, image=xp.env_mean)
