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

// The value of x, its bits plus matc_scene.exact_zero (0, set by the engine,
// in a storage buffer, whose values no driver inlines): no compiler can
// rewrite an operation across it, as WGSL's missing 'precise' lets Vulkan
// drivers do (see matc-compile(1), WGSL).  An addition, not a XOR: two XORs
// around 1.0 * v cancelled, and 1 - (1 - x) became x.
fn matc_exact(x: f32) -> f32
{
    return bitcast<f32>(bitcast<u32>(x) + matc_scene.exact_zero);
}

fn matc_exact3(v: vec3<f32>) -> vec3<f32>
{
    return vec3<f32>(matc_exact(v.x), matc_exact(v.y), matc_exact(v.z));
}

fn matc_sqrt(x: f32) -> f32
{
    return matc_exact(sqrt(x));
}
