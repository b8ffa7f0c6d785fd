// xp.minimum: IEEE 754-2019 minimum.  GLSL's min() leaves NaN and the sign of
// zero to the driver; here NaN in gives NaN out and -0.0 is below +0.0.
float matc_minimum(float a, float b)
{
    if (isnan(a) || isnan(b))
        return a + b;
    if (a == b)
        return floatBitsToInt(a) < 0 ? a : b;
    return a < b ? a : b;
}
