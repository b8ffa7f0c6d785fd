// needs: sample4 trig
// What the environment shows along unit direction d.
vec3 matc_environment(vec3 d)
{
    if (matc_env_kind == 0)
        return matc_env_color;
    if (matc_env_kind == 1) {
        MATC_PRECISE float t = (1.0 + d.z) * 0.5;
        MATC_PRECISE vec3 r = matc_env_ground + (matc_env_zenith - matc_env_ground) * t;
        return r;
    }
    MATC_PRECISE float u = 0.5 + matc_atan2(d.y, d.x) * 0.15915494;
    MATC_PRECISE float v = 0.5 + matc_asin(clamp(d.z, -1.0, 1.0)) * 0.31830987;
    return matc_sample4(matc_env_image, u, v, true, true).rgb;
}
