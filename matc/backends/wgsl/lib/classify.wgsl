// WGSL has no isnan or isinf, and x != x may be folded to false under
// fast-math: the class of a float32 is read from its bits.  matc_f32 makes a
// float32 of bits at run time: NaN and the infinities may not be constants.
fn matc_f32(bits: u32) -> f32
{
    return bitcast<f32>(bits);
}

fn matc_isnan(x: f32) -> bool
{
    return (bitcast<u32>(x) & 0x7fffffffu) > 0x7f800000u;
}

fn matc_isinf(x: f32) -> bool
{
    return (bitcast<u32>(x) & 0x7fffffffu) == 0x7f800000u;
}

fn matc_finite3(p: vec3<f32>) -> bool
{
    return !(matc_isnan(p.x) || matc_isnan(p.y) || matc_isnan(p.z) || matc_isinf(p.x) || matc_isinf(p.y)
             || matc_isinf(p.z));
}
