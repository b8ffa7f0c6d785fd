// needs: noise
// Cell noise in [0, 1], as noise.point: the value of the nearest jittered
// feature point of the 27 cells around p's (ties: the first, z then y then x);
// the cells repeat every period cells (256: untiled).
float matc_point(vec3 p, ivec3 period)
{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl);
    MATC_PRECISE vec3 f = p - fl;
    float best = uintBitsToFloat(0x7f800000u);
    float value = 0.0;
    for (int dk = -1; dk <= 1; dk++)
        for (int dj = -1; dj <= 1; dj++)
            for (int di = -1; di <= 1; di++) {
                int h = matc_hash3(matc_wrap_cell(c.x + di, period.x), matc_wrap_cell(c.y + dj, period.y),
                                   matc_wrap_cell(c.z + dk, period.z));
                MATC_PRECISE vec3 d = (vec3(float(di), float(dj), float(dk))
                    + vec3(float(matc_perm[(h + matc_point_salt[0]) & 255]), float(matc_perm[(h + matc_point_salt[1]) & 255]),
                           float(matc_perm[(h + matc_point_salt[2]) & 255])) * matc_point_jitter_scale) - f;
                MATC_PRECISE float dd = d.x * d.x + d.y * d.y + d.z * d.z;
                if (dd < best) {
                    best = dd;
                    value = float(matc_perm[(h + matc_point_salt[3]) & 255]) * matc_point_value_scale;
                }
            }
    return clamp(value, 0.0, 1.0);
}
