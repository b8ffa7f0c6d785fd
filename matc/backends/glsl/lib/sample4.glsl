// Bitmap look-up at (u, v), as evaluate's sample: u rightwards, v upwards,
// repeat (v clamps when clamp_v), bilinear between texel centres or the
// nearest texel, texels fetched (so no driver filtering or wrap applies).
// Image row 0 is the top and sits at texel row 0.  NaN/inf coordinates: NaN.
vec4 matc_sample4(sampler2D img, float u, float v, bool filtered, bool clamp_v)
{
    if (isnan(u) || isinf(u) || isnan(v) || isinf(v))
        return vec4(uintBitsToFloat(0x7fc00000u));
    ivec2 size = textureSize(img, 0);
    int W = size.x, H = size.y;
    MATC_PRECISE float fu = u - floor(u);
    if (fu >= 1.0)
        fu = 0.0;
    MATC_PRECISE float fv;
    if (clamp_v) {
        fv = clamp(v, 0.0, 1.0);
    } else {
        fv = v - floor(v);
        if (fv >= 1.0)
            fv = 0.0;
    }
    if (!filtered) {
        MATC_PRECISE float sx = fu * float(W), sy = fv * float(H);
        int ix = min(int(floor(sx)), W - 1);
        int iy = min(int(floor(sy)), H - 1);
        return texelFetch(img, ivec2(ix, H - 1 - iy), 0);
    }
    MATC_PRECISE float x = fu * float(W) - 0.5;
    MATC_PRECISE float y = fv * float(H) - 0.5;
    float x0 = floor(x), y0 = floor(y);
    MATC_PRECISE float tx = x - x0;
    MATC_PRECISE float ty = y - y0;
    int ix0 = (int(x0) + W) % W;        // x0 >= -1: GLSL's % wants operands >= 0
    int ix1 = (ix0 + 1) % W;
    int iy0, iy1;
    if (clamp_v) {
        iy0 = clamp(int(y0), 0, H - 1);
        iy1 = clamp(int(y0) + 1, 0, H - 1);
    } else {
        iy0 = (int(y0) + H) % H;
        iy1 = (iy0 + 1) % H;
    }
    int r0 = H - 1 - iy0, r1 = H - 1 - iy1;
    MATC_PRECISE vec4 a = texelFetch(img, ivec2(ix0, r0), 0) * (1.0 - tx) + texelFetch(img, ivec2(ix1, r0), 0) * tx;
    MATC_PRECISE vec4 b = texelFetch(img, ivec2(ix0, r1), 0) * (1.0 - tx) + texelFetch(img, ivec2(ix1, r1), 0) * tx;
    MATC_PRECISE vec4 r = a * (1.0 - ty) + b * ty;
    return r;
}
