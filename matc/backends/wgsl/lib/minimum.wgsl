// xp.minimum: IEEE 754-2019 minimum.  WGSL's min() leaves NaN and the sign of
// zero to the driver; here NaN in gives NaN out and -0.0 is below +0.0.
fn matc_minimum(a: f32, b: f32) -> f32
{
    if (matc_isnan(a) || matc_isnan(b)) {
        return a + b;
    }
    if (a == b) {
        return select(b, a, bitcast<i32>(a) < 0);
    }
    return select(b, a, a < b);
}
