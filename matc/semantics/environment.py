"""What the environment shows along a direction, and the ambient light it
gives at a normal: read by light, reflection and transparency.

The environment is the scene's: ``xp.by_environment(uniform=, sky=, image=)``
takes the branch of the scene's kind (the evaluator knows it; a shader
branches on a uniform, so an engine may change it), and ``xp.env_color()``,
``env_zenith()``, ``env_ground()``, ``env_bitmap()`` (the equirectangular
image and its RGB channels, looked up bilinearly with v clamped) and
``env_irradiance()`` (its irradiance as nine RGB polynomial coefficients,
computed once per image: see IRRADIANCE_TERMS) are its values.

A sky is linear in z between ground (-z) and zenith (+z), so its irradiance is
exact: a + b * (2/3) n.z; random normals (falloff f) average n to n * (1 - f/2).
An image is equirectangular with z up: u = 1/2 + atan2(y, x) / 2pi, v = 1/2 +
asin(z) / pi.  Its irradiance is that of the image's projection on the
spherical harmonics of orders 0 to 2 (Ramamoorthi and Hanrahan's nine
coefficients: within a few per cent of the exact cosine-weighted integral for
any environment, exact for a uniform or linear one), divided by pi so that a
uniform environment gives its colour.  Falloff f averages each order over the
hemisphere of random normals: order 1 by (1 - f/2), as the sky, order 2 by
(1 - f) (a second-order harmonic averages to 0 over a hemisphere).
"""
from __future__ import annotations

import math
import operator
from functools import reduce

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


#: The polynomial in the normal (x, y, z) whose coefficients ``env_irradiance``
#: gives, in order: order 0, then 1, then 2.
IRRADIANCE_TERMS = ("1", "x", "y", "z", "x*y", "y*z", "x*z", "3*z*z - 1", "x*x - y*y")
IRRADIANCE_ORDER = (0, 1, 1, 1, 2, 2, 2, 2, 2)


def irradiance_terms(xp, n):
    """IRRADIANCE_TERMS at ``n`` (the first, 1, is left out: it is the constant)."""
    x, y, z = n
    return (x, y, z, x * y, y * z, x * z, xp.const(3.0) * z * z - xp.const(1.0), x * x - y * y)


def _image_irradiance(xp, n, falloff):
    k = xp.env_irradiance()
    one = xp.const(1.0)
    scale = (one - falloff * xp.const(0.5), one - falloff)      # orders 1 and 2
    terms = irradiance_terms(xp, n)
    out = []
    for c in range(3):
        first, second = (reduce(operator.add, (k[1 + i][c] * terms[i] for i in span)) for span in (range(3), range(3, 8)))
        out.append(k[0][c] + scale[0] * first + scale[1] * second)
    return tuple(out)


def irradiance(xp, n, falloff):
    """Ambient light at unit normal ``n``: the environment's cosine-weighted
    integral over the hemisphere, divided by pi so a uniform environment gives
    its colour."""
    def sky():
        nz = n[2] * (xp.const(1.0) - falloff * xp.const(0.5))
        return _sky(xp, (xp.const(1.0) + nz * xp.const(2.0 / 3.0)) * xp.const(0.5))
    return xp.by_environment(uniform=xp.env_color, sky=sky, image=lambda: _image_irradiance(xp, n, falloff))
