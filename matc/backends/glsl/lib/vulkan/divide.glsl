// needs: classify
// xp.div: IEEE 754 division (lib/divide.glsl), the operands through
// matc_exact (a driver must not see 1 / sqrt(x) and take its approximate
// reciprocal square root).
float matc_divide(float a, float b)
{
    uint sign = (floatBitsToUint(a) ^ floatBitsToUint(b)) & 0x80000000u;
    if (matc_isnan(a) || matc_isnan(b) || (a == 0.0 && b == 0.0) || (matc_isinf(a) && matc_isinf(b)))
        return matc_f32(0x7fc00000u);
    if (b == 0.0 || matc_isinf(a))
        return uintBitsToFloat(sign | 0x7f800000u);
    if (a == 0.0 || matc_isinf(b))
        return uintBitsToFloat(sign);
    MATC_PRECISE float q = matc_exact(a) / matc_exact(b);
    return q;
}
