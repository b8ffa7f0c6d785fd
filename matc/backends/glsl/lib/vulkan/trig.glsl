// needs: classify
// atan2 and asin to about 2e-7 (Cephes' float kernels; lib/trig.glsl): every
// product and operation on a literal through matc_exact, as the dialect
// prints them (trig.wgsl's pins).
float matc_atan1(float x)       // |x| <= 1
{
    float off = 0.0;
    MATC_PRECISE float y = x;
    if (x > 0.41421356) {
        y = matc_exact(x - 1.0) / matc_exact(x + 1.0);
        off = 0.7853982;
    }
    MATC_PRECISE float z = matc_exact(y * y);
    MATC_PRECISE float r = matc_exact(matc_exact(0.0805374449538 * z) - 0.138776856032);
    r = matc_exact(matc_exact(r * z) + 0.199777106478);
    r = matc_exact(matc_exact(r * z) - 0.333329491539);
    r = matc_exact(matc_exact(r * z) * y) + y;
    return off + r;
}

float matc_atan2(float y, float x)
{
    float ax = abs(x), ay = abs(y);
    if (ax == 0.0 && ay == 0.0)
        return (floatBitsToInt(x) < 0 ? 3.1415927 : 0.0) * (floatBitsToInt(y) < 0 ? -1.0 : 1.0);
    MATC_PRECISE float a = ay <= ax ? matc_atan1(ay / ax) : matc_exact(1.5707964 - matc_atan1(ax / ay));
    if (x < 0.0)
        a = matc_exact(3.1415927 - a);
    return y < 0.0 || (y == 0.0 && floatBitsToInt(y) < 0) ? -a : a;
}

float matc_asin(float x)
{
    float ax = abs(x);
    MATC_PRECISE float z, t;
    bool big = ax > 0.5;
    if (big) {
        z = matc_exact(0.5 * matc_exact(1.0 - ax));
        t = sqrt(z);
    } else {
        z = matc_exact(ax * ax);
        t = ax;
    }
    MATC_PRECISE float r = matc_exact(matc_exact(0.042163199048 * z) + 0.024181311049);
    r = matc_exact(matc_exact(r * z) + 0.045470025998);
    r = matc_exact(matc_exact(r * z) + 0.074953002686);
    r = matc_exact(matc_exact(r * z) + 0.16666752422);
    r = matc_exact(matc_exact(r * z) * t) + t;
    if (big)
        r = matc_exact(1.5707964 - matc_exact(2.0 * r));
    return x < 0.0 ? -r : r;
}
