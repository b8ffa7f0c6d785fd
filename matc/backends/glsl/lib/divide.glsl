// xp.div: IEEE 754 division.  Compilers fold a division by a constant
// 0.0, or of one, to 0.0 (Mesa does, in precise code too); here x / 0 is a
// signed infinity, 0 / x a signed zero, 0 / 0 and inf / inf NaN, and NaN
// propagates.  Only finite, non-zero operands reach the driver's division.
float matc_divide(float a, float b)
{
    uint sign = (floatBitsToUint(a) ^ floatBitsToUint(b)) & 0x80000000u;
    if (isnan(a) || isnan(b) || (a == 0.0 && b == 0.0) || (isinf(a) && isinf(b)))
        return uintBitsToFloat(0x7fc00000u);
    if (b == 0.0 || isinf(a))
        return uintBitsToFloat(sign | 0x7f800000u);
    if (a == 0.0 || isinf(b))
        return uintBitsToFloat(sign);
    MATC_PRECISE float q = a / b;
    return q;
}
