// xp.maximum: IEEE 754-2019 maximum (NaN propagates, +0.0 is above -0.0).
fn matc_maximum(a: f32, b: f32) -> f32
{
    if (matc_isnan(a) || matc_isnan(b)) {
        return a + b;
    }
    if (a == b) {
        return select(a, b, bitcast<i32>(a) < 0);
    }
    return select(b, a, a > b);
}
