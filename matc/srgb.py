"""The sRGB transfer function (IEC 61966-2-1): ``#rrggbb`` literals are
sRGB-encoded, materials compute in linear values, image files store either.

This is the one place the curve is written.  It has three forms, all from the
constants below, because they round differently and each result's bits are
pinned by tests (the bake goldens, GLSL against the evaluator):

* a hex channel's linear value is computed in decimal arithmetic (libmpdec, the
  same on every platform) and rounded once to a double, so the colour fragment
  a literal makes is the same bytes everywhere, and decompile can find the
  literal again from the value by looking it up;
* ``srgb_decode``: Python floats, one value (a colour picker's);
* ``srgb_decode_array`` and ``srgb_encode``: numpy float64 arrays (image
  texels and pixels).
"""
from __future__ import annotations

import functools
from typing import Optional

#: IEC 61966-2-1: an encoded value at or below ENCODED_KNEE (a linear value at
#: or below LINEAR_KNEE) is on the linear segment of slope SLOPE; above, linear
#: = ((encoded + OFFSET) / SCALE) ** GAMMA.
ENCODED_KNEE = 0.04045
LINEAR_KNEE = 0.0031308
SLOPE = 12.92
OFFSET = 0.055
SCALE = 1.055
GAMMA = 2.4


@functools.cache
def channel_to_linear(k: int) -> float:
    """The linear value of the sRGB-encoded channel k / 255 (0 <= k <= 255).
    Computed on first use: the decimal powers of all 256 levels cost ~20 ms,
    and most runs read a handful of hex literals or none."""
    from decimal import Context, Decimal
    ctx = Context(prec=40)

    def dec(x: float):      # the constant as written (repr is its shortest decimal)
        return Decimal(repr(x))
    v = ctx.divide(Decimal(k), Decimal(255))
    if v <= dec(ENCODED_KNEE):
        return float(ctx.divide(v, dec(SLOPE)))
    base = ctx.divide(ctx.add(v, dec(OFFSET)), dec(SCALE))
    return float(ctx.power(base, dec(GAMMA)))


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
    return c / SLOPE if c <= ENCODED_KNEE else ((c + OFFSET) / SCALE) ** GAMMA


def srgb_decode_array(c):
    """sRGB-encoded -> linear, for a float64 numpy array (numpy's power, which
    may round otherwise than Python's ``**``: hence a form of its own)."""
    import numpy as np      # here: the compiler reads hex literals without numpy
    return np.where(c <= ENCODED_KNEE, c / SLOPE, ((c + OFFSET) / SCALE) ** GAMMA)


def srgb_encode(x):
    """Linear [0, 1] -> sRGB-encoded [0, 1], for pixels (numpy arrays); clipped, NaN -> 0."""
    import numpy as np
    with np.errstate(all="ignore"):
        x = np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0)
        x = np.clip(x, 0.0, 1.0)
        return np.where(x <= LINEAR_KNEE, SLOPE * x, SCALE * np.power(x, 1.0 / GAMMA) - OFFSET)
