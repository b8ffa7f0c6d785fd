// Ambient light at normal n: the environment's cosine-weighted mean over the
// hemisphere (exact for uniform and sky; precomputed for an image).
vec3 matc_irradiance(vec3 n, float f)
{
    if (matc_env_kind == 0)
        return matc_env_color;
    if (matc_env_kind == 1) {
        MATC_PRECISE float nz = n.z * (1.0 - f * 0.5);
        MATC_PRECISE float t = (1.0 + nz * 0.6666667) * 0.5;
        MATC_PRECISE vec3 r = matc_env_ground + (matc_env_zenith - matc_env_ground) * t;
        return r;
    }
    return matc_env_irradiance;
}
