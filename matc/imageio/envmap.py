"""Equirectangular (latitude-longitude) environment images: the direction of
each texel and the irradiance coefficients of matc.semantics.environment.

The convention is matc.ir.context.Environment's: z up, u = 0.5 +
atan2(y, x) / 2pi, v = 0.5 + asin(z) / pi, image row 0 at the top (v = 1).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from matc.semantics.environment import IRRADIANCE_ORDER

#: Per IRRADIANCE_TERMS: the square of the spherical harmonic's constant
#: (the term is that harmonic over its constant), so that each coefficient is
#: the harmonic's projection times the harmonic at n.
_BASIS_SQUARED = (1 / (4 * math.pi), 3 / (4 * math.pi), 3 / (4 * math.pi), 3 / (4 * math.pi),
                  15 / (4 * math.pi), 15 / (4 * math.pi), 15 / (4 * math.pi), 5 / (16 * math.pi),
                  15 / (16 * math.pi))
_COSINE_LOBE = (1.0, 2.0 / 3.0, 0.25)      # the clamped cosine's harmonics per order, over pi


#: Texels whose terms are summed at once: the terms of a band (a dozen float64
#: arrays of its size) stay some 100 MB whatever the image's size.
BAND_TEXELS = 1 << 20


def texel_directions(width: int, height: int, rows: Optional[tuple] = None) -> np.ndarray:
    """The unit direction at each texel centre of rows ``rows`` (first, end;
    default all), (rows, width, 3) float64."""
    y0, y1 = rows if rows is not None else (0, height)
    u = (np.arange(width, dtype=np.float64) + 0.5) / width
    v = 1.0 - (np.arange(y0, y1, dtype=np.float64) + 0.5) / height
    lon = (u - 0.5) * (2.0 * math.pi)
    lat = (v - 0.5) * math.pi
    cl = np.cos(lat)[:, None]
    return np.stack([cl * np.cos(lon)[None, :], cl * np.sin(lon)[None, :],
                     np.broadcast_to(np.sin(lat)[:, None], (y1 - y0, width))], axis=2)


def irradiance_coefficients(pixels: np.ndarray) -> tuple:
    """The nine RGB coefficients of matc.semantics.environment.IRRADIANCE_TERMS
    for an environment of linear ``pixels`` (H, W, C; one or two channels:
    grey), in float64: each texel weighted by its solid angle.  Summed over
    bands of BAND_TEXELS (an image of one band sums as it always did)."""
    h, w = pixels.shape[:2]
    chans = (0, 1, 2) if pixels.shape[2] >= 3 else (0, 0, 0)
    step = max(1, BAND_TEXELS // w)
    sums: list = [[None, None, None] for _ in _BASIS_SQUARED]
    for y0 in range(0, h, step):
        y1 = min(h, y0 + step)
        d = texel_directions(w, h, (y0, y1))
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        solid = np.hypot(x, y) * (2 * math.pi / w) * (math.pi / h)       # cos(latitude) dlon dlat
        terms = (np.ones_like(x), x, y, z, x * y, y * z, x * z, 3 * z * z - 1, x * x - y * y)
        px = pixels[y0:y1].astype(np.float64)
        for row, term in zip(sums, terms):
            for j, c in enumerate(chans):
                band = float((px[..., c] * term * solid).sum())
                row[j] = band if row[j] is None else row[j] + band
    return tuple(tuple(float(_COSINE_LOBE[order] * b2 * s) for s in row)
                 for row, b2, order in zip(sums, _BASIS_SQUARED, IRRADIANCE_ORDER))
