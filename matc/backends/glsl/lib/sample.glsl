// needs: sample4
// A texture fragment: components of the RGBA bitmap per channel (-1: none, 0).
vec3 matc_sample(sampler2D img, float u, float v, bool filtered, ivec3 comps)
{
    if (isnan(u) || isinf(u) || isnan(v) || isinf(v))
        return vec3(uintBitsToFloat(0x7fc00000u));
    vec4 t = matc_sample4(img, u, v, filtered, false);
    return vec3(comps.x < 0 ? 0.0 : t[comps.x], comps.y < 0 ? 0.0 : t[comps.y],
                comps.z < 0 ? 0.0 : t[comps.z]);
}
