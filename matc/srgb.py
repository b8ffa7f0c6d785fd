"""The sRGB transfer function (IEC 61966-2-1): ``#rrggbb`` literals are
sRGB-encoded, materials compute in linear values, image files store either.

A hex channel's linear value is computed in decimal arithmetic (libmpdec, the
same on every platform) and rounded once to a double, so the colour fragment a
literal makes is the same bytes everywhere, and decompile can find the literal
again from the value by looking it up.
"""
from __future__ import annotations

from decimal import Context, Decimal
from typing import Optional


def _channel_to_linear(k: int) -> float:
    ctx = Context(prec=40)
    v = ctx.divide(Decimal(k), Decimal(255))
    if v <= Decimal("0.04045"):
        return float(ctx.divide(v, Decimal("12.92")))
    base = ctx.divide(ctx.add(v, Decimal("0.055")), Decimal("1.055"))
    return float(ctx.power(base, Decimal("2.4")))


#: HEX_TO_LINEAR[k]: the linear value of the sRGB-encoded channel k / 255.
HEX_TO_LINEAR: tuple = tuple(_channel_to_linear(k) for k in range(256))
_LINEAR_TO_HEX = {v.hex(): k for k, v in enumerate(HEX_TO_LINEAR)}


def hex_to_linear(digits: str) -> tuple[float, float, float]:
    """``rrggbb`` (sRGB-encoded) -> linear (r, g, b)."""
    return tuple(HEX_TO_LINEAR[int(digits[i:i + 2], 16)] for i in (0, 2, 4))


def hex_as_linear(digits: str) -> tuple[float, float, float]:
    """``rrggbb`` read as linear values, k / 255 (``linear(#rrggbb)``)."""
    return tuple(int(digits[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


def linear_to_hex_channel(v: float) -> Optional[int]:
    """The k whose sRGB-encoded k / 255 is exactly the linear ``v`` (None: no such k)."""
    return _LINEAR_TO_HEX.get(float(v).hex())


def srgb_decode(c: float) -> float:
    """sRGB-encoded [0, 1] -> linear, in floats (for a colour picker's value;
    literals use HEX_TO_LINEAR)."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def srgb_encode(x):
    """Linear [0, 1] -> sRGB-encoded [0, 1], for pixels (numpy arrays); clipped, NaN -> 0."""
    import numpy as np      # here: the compiler reads hex literals without numpy
    with np.errstate(all="ignore"):
        x = np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0)
        x = np.clip(x, 0.0, 1.0)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
