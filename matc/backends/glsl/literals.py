"""GLSL literals: float32 constants that round-trip exactly.

NaN, inf, -0.0 and subnormals are written as ``uintBitsToFloat`` (GLSL has no
literal for them, and drivers may flush subnormal literals); in constant
expressions (uniform initialisers), where that is not allowed,
``const_literal`` writes the nearest thing a constant may hold.
"""
from __future__ import annotations

import math
import struct

from matc.semantics.interval import to_float32  # noqa: F401 (glsl's name for it too)

NAN = "uintBitsToFloat(0x7fc00000u)"


def float32_bits(x: float) -> int:
    if x != x:
        return 0x7FC00000
    x = to_float32(x)
    if x in (float("inf"), float("-inf")):
        return 0x7F800000 | (0x80000000 if x < 0 else 0)
    return struct.unpack("<I", struct.pack("<f", x))[0]


def _f32(bits: int) -> float:
    return struct.unpack("<f", struct.pack("<I", bits))[0]


def _nearest_float32_exact(text: str, f: float) -> bool:
    """Whether the decimal ``text`` lies strictly inside the rounding interval
    of the finite, non-zero float32 ``f``, so that every correct parser
    (strtof, or strtod and then a cast) reads it as ``f``.  In float64, which
    is exact here: the interval's ends (midpoints of float32 neighbours) are
    float64 values, and strtod is monotonic, so float(text) strictly between
    them puts the decimal, and its float64, strictly between them (the
    Fractions this replaced cost most of a shader's generation time)."""
    bits = float32_bits(abs(f))
    mag = abs(f)
    below = _f32(bits - 1)
    above = _f32(bits + 1) if bits < 0x7F7FFFFF else mag + (mag - below)   # FLT_MAX: same spacing
    return (below + mag) / 2 < abs(float(text)) < (above + mag) / 2


def float_literal(x: float) -> str:
    """A GLSL expression for float32(x), exact.  Ordinary values print as the
    shortest decimal that every correctly rounding parser reads back as the
    same float32; NaN, +-inf, -0.0 and subnormals (which have no literal, or
    which drivers flush) are written as their bit pattern."""
    f = to_float32(x)
    bits = float32_bits(f)
    got = _LITERALS.get(bits)       # by bits: 0.0 and -0.0 are equal as keys
    if got is None:
        if len(_LITERALS) > 1 << 16:
            _LITERALS.clear()
        got = _LITERALS[bits] = _literal(f, bits)
    return got


#: float32 bits -> literal: a ramp's positions are printed once per look-up
_LITERALS: dict[int, str] = {}


def _literal(f: float, bits: int) -> str:
    exp = (bits >> 23) & 0xFF
    if f != f or exp == 0xFF or exp == 0 and bits & 0x7FFFFF or bits == 0x80000000:
        return f"uintBitsToFloat(0x{bits:08x}u)"
    if f == 0.0:
        return "0.0"
    for p in range(1, 10):
        s = f"{f:.{p}g}"
        if to_float32(float(s)) == f and _nearest_float32_exact(s, f):
            break
    else:  # pragma: no cover - 9 significant digits always round-trip a float32
        s = f"{f:.9g}"
    if "e" in s:
        mant, e = s.split("e")
        s = f"{mant}e{int(e)}"
    elif "." not in s:
        s += ".0"
    return s


def vec3_literal(rgb) -> str:
    parts = [float_literal(c) for c in rgb]
    if parts[0] == parts[1] == parts[2]:
        return f"vec3({parts[0]})"
    return f"vec3({', '.join(parts)})"


def const_literal(x: float) -> str:
    """A float32 literal usable in a constant expression (uniform initialisers,
    where uintBitsToFloat is not allowed): like float_literal, with -0.0 as
    ``-0.0``, subnormals as decimals and infinities as an overflowing decimal.
    NaN has none: ``0.0``, and the interface says so (an engine sets it)."""
    f = to_float32(x)
    if f != f:
        return "0.0"
    if f in (math.inf, -math.inf):
        return "1e39" if f > 0 else "-1e39"
    if f == 0.0:
        return "-0.0" if math.copysign(1.0, f) < 0 else "0.0"
    lit = float_literal(f)
    if lit.startswith("uintBits"):       # subnormal
        for p in range(1, 10):
            lit = f"{f:.{p}g}"
            if to_float32(float(lit)) == f:
                break
        if "." not in lit and "e" not in lit:
            lit += ".0"
    return lit


def const_value(gtype: str, value) -> str:
    if gtype == "int":
        return str(int(value))
    if gtype in ("vec3", "vec4"):
        return f"{gtype}({', '.join(const_literal(c) for c in value)})"
    raise AssertionError(gtype)
