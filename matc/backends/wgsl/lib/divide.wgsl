// needs: classify
// xp.div: IEEE 754 division.  Compilers fold a division by a constant 0.0, or
// of one, to 0.0; here x / 0 is a signed infinity, 0 / x a signed zero,
// 0 / 0 and inf / inf NaN, and NaN propagates.  Only finite, non-zero
// operands reach the driver's division, through matc_exact (a driver must not
// see 1 / sqrt(x) and take its approximate reciprocal square root).
fn matc_divide(a: f32, b: f32) -> f32
{
    let sign = (bitcast<u32>(a) ^ bitcast<u32>(b)) & 0x80000000u;
    if (matc_isnan(a) || matc_isnan(b) || (a == 0.0 && b == 0.0) || (matc_isinf(a) && matc_isinf(b))) {
        return matc_f32(0x7fc00000u);
    }
    if (b == 0.0 || matc_isinf(a)) {
        return matc_f32(sign | 0x7f800000u);
    }
    if (a == 0.0 || matc_isinf(b)) {
        return bitcast<f32>(sign);
    }
    return matc_exact(a) / matc_exact(b);
}
