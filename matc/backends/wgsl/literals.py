"""WGSL literals: a float32 as WGSL text, exact (below the dialect and the
library, which both print them)."""
from __future__ import annotations

from matc.backends.glsl.literals import float32_bits, float_literal


def wgsl_literal(f: float) -> str:
    """float32 ``f`` as WGSL, exact: the GLSL literal where that is a decimal;
    NaN and infinities through ``matc_f32`` (no constant may hold them); -0.0
    and subnormals as ``bitcast<f32>`` of their bits."""
    text = float_literal(f)
    if not text.startswith("uintBitsToFloat"):
        return text
    bits = float32_bits(f)
    if (bits >> 23) & 0xFF == 0xFF:
        return f"matc_f32(0x{bits:08x}u)"
    return f"bitcast<f32>(0x{bits:08x}u)"
