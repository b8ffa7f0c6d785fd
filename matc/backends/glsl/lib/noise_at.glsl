// needs: perlin point
// xp.noise: the lattice walks at p, wrapped onto their period, the cells
// repeating every period cells; NaN where a coordinate is not finite (there
// is no lattice cell).
float matc_noise_perlin(vec3 p, ivec3 period)
{
    if (any(isnan(p)) || any(isinf(p)))
        return uintBitsToFloat(0x7fc00000u);
    return matc_perlin(vec3(matc_wrap(p.x), matc_wrap(p.y), matc_wrap(p.z)), period);
}

float matc_noise_point(vec3 p, ivec3 period)
{
    if (any(isnan(p)) || any(isinf(p)))
        return uintBitsToFloat(0x7fc00000u);
    return matc_point(vec3(matc_wrap(p.x), matc_wrap(p.y), matc_wrap(p.z)), period);
}
