// xp.maximum: IEEE 754-2019 maximum (NaN propagates, +0.0 is above -0.0).
float matc_maximum(float a, float b)
{
    if (isnan(a) || isnan(b))
        return a + b;
    if (a == b)
        return floatBitsToInt(a) < 0 ? b : a;
    return a > b ? a : b;
}
