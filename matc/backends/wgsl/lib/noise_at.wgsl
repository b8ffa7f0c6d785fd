// needs: perlin point
// xp.noise: the lattice walks at p, wrapped onto their period, the cells
// repeating every period cells; NaN where a coordinate is not finite (there
// is no lattice cell).
fn matc_noise_perlin(p: vec3<f32>, period: vec3<i32>) -> f32
{
    if (!matc_finite3(p)) {
        return matc_f32(0x7fc00000u);
    }
    return matc_perlin(vec3<f32>(matc_wrap(p.x), matc_wrap(p.y), matc_wrap(p.z)), period);
}

fn matc_noise_point(p: vec3<f32>, period: vec3<i32>) -> f32
{
    if (!matc_finite3(p)) {
        return matc_f32(0x7fc00000u);
    }
    return matc_point(vec3<f32>(matc_wrap(p.x), matc_wrap(p.y), matc_wrap(p.z)), period);
}
