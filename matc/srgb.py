"""The sRGB transfer function (IEC 61966-2-1): ``#rrggbb`` literals are
sRGB-encoded, materials compute in linear values, image files store either.

A hex channel's linear value is computed in decimal arithmetic (libmpdec, the
same on every platform) and rounded once to a double, so the colour fragment a
literal makes is the same bytes everywhere, and decompile can find the literal
again from the value by looking it up.
"""
from __future__ import annotations

import functools
from typing import Optional


@functools.cache
def channel_to_linear(k: int) -> float:
    """The linear value of the sRGB-encoded channel k / 255 (0 <= k <= 255).
    Computed on first use: the decimal powers of all 256 levels cost ~20 ms,
    and most runs read a handful of hex literals or none."""
    from decimal import Context, Decimal
    ctx = Context(prec=40)
    v = ctx.divide(Decimal(k), Decimal(255))
    if v <= Decimal("0.04045"):
        return float(ctx.divide(v, Decimal("12.92")))
    base = ctx.divide(ctx.add(v, Decimal("0.055")), Decimal("1.055"))
    return float(ctx.power(base, Decimal("2.4")))


def hex_levels() -> tuple:
    """The linear values of all 256 levels: ``hex_levels()[k] == channel_to_linear(k)``."""
    return tuple(channel_to_linear(k) for k in range(256))


@functools.cache
def _linear_to_hex() -> dict:
    return {v.hex(): k for k, v in enumerate(hex_levels())}


def hex_to_linear(digits: str) -> tuple[float, float, float]:
    """``rrggbb`` (sRGB-encoded) -> linear (r, g, b)."""
    return tuple(channel_to_linear(int(digits[i:i + 2], 16)) for i in (0, 2, 4))


def hex_as_linear(digits: str) -> tuple[float, float, float]:
    """``rrggbb`` read as linear values, k / 255 (``linear(#rrggbb)``)."""
    return tuple(int(digits[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


def linear_to_hex_channel(v: float) -> Optional[int]:
    """The k whose sRGB-encoded k / 255 is exactly the linear ``v`` (None: no such k)."""
    return _linear_to_hex().get(float(v).hex())


def srgb_decode(c: float) -> float:
    """sRGB-encoded [0, 1] -> linear, in floats (for a colour picker's value;
    literals use channel_to_linear)."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def srgb_encode(x):
    """Linear [0, 1] -> sRGB-encoded [0, 1], for pixels (numpy arrays); clipped, NaN -> 0."""
    import numpy as np      # here: the compiler reads hex literals without numpy
    with np.errstate(all="ignore"):
        x = np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0)
        x = np.clip(x, 0.0, 1.0)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
