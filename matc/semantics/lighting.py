"""Light, volume, reflection and transparency: the fragments that read the
scene's lights and environment at the surface point.

Field clean-ups (documented in matc-language(7)): a normal falloff is clamped
to [0, 1] (NaN: 0); a refraction index that is not a positive finite number
refracts nothing (eta 1); a volume's wrap colour is 0 where it is not a
positive number.  Falloff f mixes (1 - f) of the flat surface with f of a
hemisphere of random normals: for direct light whose mean of max(0, n.L) is
(1 + n.L) / 4, for reflection and transparency the diffuse irradiance.
"""
from __future__ import annotations

import math

from matc.ir.fragments import Light, LightType, Reflection, Transparency, Volume
from matc.semantics import environment
from matc.semantics.xp import dot

_DIRECT = (LightType.DIRECT, LightType.DIRECT_AND_AMBIENT, LightType.BACK_DIRECT,
           LightType.BACK_DIRECT_AND_AMBIENT)
_AMBIENT = (LightType.AMBIENT, LightType.DIRECT_AND_AMBIENT, LightType.BACK_AMBIENT,
            LightType.BACK_DIRECT_AND_AMBIENT)
_BACK = (LightType.BACK_DIRECT, LightType.BACK_AMBIENT, LightType.BACK_DIRECT_AND_AMBIENT)


def falloff(frag) -> float:
    """The normal falloff, in [0, 1] (NaN reads as 0)."""
    f = frag.normal_falloff
    return min(max(f, 0.0), 1.0) if f == f else 0.0


def eta(frag: Transparency) -> float:
    """1 / refraction index, or 1 where the index is not a positive finite number."""
    ior = frag.refraction_index
    return 1.0 / ior if (ior == ior and 0.0 < ior < math.inf) else 1.0


def refraction_index(frag: Transparency) -> float:
    """The refraction index the value uses: 1 / eta (1 where the field is not a positive finite number)."""
    return 1.0 / eta(frag)


def lobe_shape(frag) -> tuple:
    """(roughness, index of refraction or None) of a reflection's or a
    transparency's lobe, as a physically based material holds it: the
    normal fall-off, which mixes (1 - f) of the sharp look-up with f of the
    diffuse irradiance, stands for roughness f (0 a mirror, 1 diffuse; a
    microfacet lobe of that roughness is a different shape, matc-bake(1));
    a transparency's index is its refraction index."""
    return (falloff(frag), refraction_index(frag) if isinstance(frag, Transparency) else None)


def wrap(frag: Volume) -> tuple:
    """The volume's per-channel wrap: its colour, 0 where not a positive number."""
    return tuple(c if c == c and c > 0 else 0.0 for c in (frag.col_r, frag.col_g, frag.col_b))


def point_light(xp, light_position, p):
    """(unit direction L towards a point light, attenuation 1/d^2) from ``p``;
    both 0 at the light itself."""
    d = tuple(light_position[i] - p[i] for i in range(3))
    d2 = dot(d, d)
    inv = xp.div(xp.const(1.0), xp.sqrt(d2))
    zero = xp.const(0.0)
    near = d2 > 0.0
    return (tuple(xp.where(near, di * inv, zero) for di in d),
            xp.where(near, xp.div(xp.const(1.0), d2), zero))


def light_value(xp, frag: Light, inputs):
    f = xp.const(falloff(frag))
    n = xp.surface("normal")
    if frag.type in _BACK:
        n = tuple(-c for c in n)
    zero = xp.const(0.0)
    total = (zero, zero, zero)
    if frag.type in _DIRECT:
        def lit(col, L, att):
            cosine = dot(n, L)
            d = (xp.const(1.0) - f) * xp.relu(cosine) + f * (xp.const(1.0) + cosine) * xp.const(0.25)
            w = d * att
            return tuple(col[i] * w for i in range(3))
        total = xp.sum_lights(lit)
    if frag.type in _AMBIENT:
        amb = environment.irradiance(xp, n, f)
        total = tuple(total[i] + amb[i] for i in range(3))
    return total


def volume_value(xp, frag: Volume, inputs):
    n = xp.surface("normal")
    w = tuple(xp.const(c) for c in wrap(frag))
    one = xp.const(1.0)

    def lit(col, L, att):
        cosine = dot(n, L)
        return tuple(col[i] * xp.relu(xp.div(cosine + w[i], one + w[i])) * att for i in range(3))
    return xp.sum_lights(lit)


def _rough(xp, sharp, diffuse_normal, f: float):
    """(1 - f) of the sharp look-up and f of the irradiance around ``diffuse_normal``."""
    if f == 0:
        return sharp
    fc = xp.const(f)
    diffuse = environment.irradiance(xp, diffuse_normal, fc)
    return tuple((xp.const(1.0) - fc) * sharp[i] + fc * diffuse[i] for i in range(3))


def reflection_value(xp, frag: Reflection, inputs):
    n, e = xp.surface("normal"), xp.surface("eye")
    ne = dot(n, e)
    r = tuple(xp.const(2.0) * ne * n[i] - e[i] for i in range(3))
    return _rough(xp, environment.seen(xp, r), n, falloff(frag))


def transparency_value(xp, frag: Transparency, inputs):
    n, e = xp.surface("normal"), xp.surface("eye")
    k_eta = xp.const(eta(frag))
    one = xp.const(1.0)
    cosi = dot(n, e)
    k = one - k_eta * k_eta * (one - cosi * cosi)
    root = xp.sqrt(xp.relu(k))
    t = tuple(-k_eta * e[i] + (k_eta * cosi - root) * n[i] for i in range(3))
    refl = tuple(xp.const(2.0) * cosi * n[i] - e[i] for i in range(3))
    inside = k < 0.0
    d = tuple(xp.where(inside, refl[i], t[i]) for i in range(3))   # total internal reflection
    return _rough(xp, environment.seen(xp, d), tuple(-c for c in n), falloff(frag))
