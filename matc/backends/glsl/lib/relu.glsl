// xp.relu, numpy's maximum(x, 0): NaN propagates (GLSL's max() need not), +-0 gives +0.
float matc_relu(float x)
{
    return isnan(x) ? x : (x > 0.0 ? x : 0.0);
}
