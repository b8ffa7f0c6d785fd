// atan2 and asin to about 2e-7 (Cephes' float kernels): GLSL's built-ins are
// only required to be within a few 1e-3 and are, on some drivers, which moves
// environment look-ups by a fraction of a texel.
float matc_atan1(float x)       // |x| <= 1
{
    MATC_PRECISE float r;
    float off = 0.0;
    MATC_PRECISE float y = x;
    if (x > 0.41421356) {
        y = (x - 1.0) / (x + 1.0);
        off = 0.7853982;
    }
    MATC_PRECISE float z = y * y;
    r = (((0.0805374449538 * z - 0.138776856032) * z + 0.199777106478) * z - 0.333329491539) * z * y + y;
    return off + r;
}

float matc_atan2(float y, float x)
{
    float ax = abs(x), ay = abs(y);
    if (ax == 0.0 && ay == 0.0)
        return (floatBitsToInt(x) < 0 ? 3.1415927 : 0.0) * (floatBitsToInt(y) < 0 ? -1.0 : 1.0);
    MATC_PRECISE float a = ay <= ax ? matc_atan1(ay / ax) : 1.5707964 - matc_atan1(ax / ay);
    if (x < 0.0)
        a = 3.1415927 - a;
    return y < 0.0 || (y == 0.0 && floatBitsToInt(y) < 0) ? -a : a;
}

float matc_asin(float x)
{
    float ax = abs(x);
    MATC_PRECISE float z, t;
    bool big = ax > 0.5;
    if (big) {
        z = 0.5 * (1.0 - ax);
        t = sqrt(z);
    } else {
        z = ax * ax;
        t = ax;
    }
    MATC_PRECISE float r = ((((0.042163199048 * z + 0.024181311049) * z + 0.045470025998) * z
                            + 0.074953002686) * z + 0.16666752422) * z * t + t;
    if (big)
        r = 1.5707964 - 2.0 * r;
    return x < 0.0 ? -r : r;
}
