"""Bitmap look-up, for the texture fragment and an image environment.

(u, v): u rightwards, v upwards, repeat wrap (v clamps instead when
``clamp_v``: an environment has no pole-to-pole wrap); bilinear between texel
centres when ``filtered``, else the nearest texel; image row 0 is the top.
NaN or infinite coordinates give NaN.

Besides the arithmetic it uses the namespace's ``floor``, ``isfinite``, ``&``
of two conditions, integer operations (``to_int`` of a floored value,
``to_float``, ``imin``, ``imod`` of operands >= 0, ``iclamp``), and the
image's ``image_size(image)`` -> (W, H) and ``texel(image, channel, row,
column)``.
"""
from __future__ import annotations

import math


def lookup(xp, image, channels, u, v, filtered: bool, clamp_v: bool):
    """The look-up of ``image`` at (u, v); ``channels``: per output channel the
    image channel it reads (None: 0)."""
    zero, one, half = xp.const(0.0), xp.const(1.0), xp.const(0.5)
    ok = xp.isfinite(u) & xp.isfinite(v)
    u, v = xp.where(ok, u, zero), xp.where(ok, v, zero)
    fu = u - xp.floor(u)
    fu = xp.where(fu >= one, zero, fu)
    if clamp_v:
        fv = xp.minimum(xp.maximum(v, zero), one)
    else:
        fv = v - xp.floor(v)
        fv = xp.where(fv >= one, zero, fv)
    W, H = xp.image_size(image)
    if not filtered:
        ix = xp.imin(xp.to_int(xp.floor(fu * xp.to_float(W))), W - 1)
        iy = xp.imin(xp.to_int(xp.floor(fv * xp.to_float(H))), H - 1)
        row = H - 1 - iy
        out = tuple(zero if c is None else xp.texel(image, c, row, ix) for c in channels)
    else:
        x = fu * xp.to_float(W) - half
        y = fv * xp.to_float(H) - half
        x0, y0 = xp.floor(x), xp.floor(y)
        tx, ty = x - x0, y - y0
        ix0 = xp.imod(xp.to_int(x0) + W, W)          # x0 >= -1
        ix1 = xp.imod(ix0 + 1, W)
        if clamp_v:
            iy0 = xp.iclamp(xp.to_int(y0), 0, H - 1)
            iy1 = xp.iclamp(xp.to_int(y0) + 1, 0, H - 1)
        else:
            iy0 = xp.imod(xp.to_int(y0) + H, H)
            iy1 = xp.imod(iy0 + 1, H)
        r0, r1 = H - 1 - iy0, H - 1 - iy1
        out = []
        for c in channels:
            if c is None:
                out.append(zero)
                continue
            a = xp.texel(image, c, r0, ix0) * (one - tx) + xp.texel(image, c, r0, ix1) * tx
            b = xp.texel(image, c, r1, ix0) * (one - tx) + xp.texel(image, c, r1, ix1) * tx
            out.append(a * (one - ty) + b * ty)
        out = tuple(out)
    nan = xp.const(math.nan)
    return tuple(xp.where(ok, o, nan) for o in out)
