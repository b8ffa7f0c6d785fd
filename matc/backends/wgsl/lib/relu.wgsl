// xp.relu, numpy's maximum(x, 0): NaN propagates (WGSL's max() need not), +-0 gives +0.
fn matc_relu(x: f32) -> f32
{
    return select(select(0.0, x, x > 0.0), x, matc_isnan(x));
}
