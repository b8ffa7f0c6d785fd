// needs: noise classify
// Cell noise in [0, 1], as noise.point (lib/point.glsl), each product through
// matc_exact (point.wgsl's pins).
float matc_point(vec3 p, ivec3 period)
{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl);
    MATC_PRECISE vec3 f = p - fl;
    float best = matc_f32(0x7f800000u);
    float value = 0.0;
    for (int dk = -1; dk <= 1; dk++)
        for (int dj = -1; dj <= 1; dj++)
            for (int di = -1; di <= 1; di++) {
                int h = matc_hash3(matc_wrap_cell(c.x + di, period.x), matc_wrap_cell(c.y + dj, period.y),
                                   matc_wrap_cell(c.z + dk, period.z));
                vec3 jitter = vec3(float(matc_perm[(h + matc_point_salt[0]) & 255]),
                                   float(matc_perm[(h + matc_point_salt[1]) & 255]),
                                   float(matc_perm[(h + matc_point_salt[2]) & 255])) * matc_point_jitter_scale;
                MATC_PRECISE vec3 d = (vec3(float(di), float(dj), float(dk)) + matc_exact(jitter)) - f;
                MATC_PRECISE float dd = matc_exact(d.x * d.x) + matc_exact(d.y * d.y) + matc_exact(d.z * d.z);
                if (dd < best) {
                    best = dd;
                    value = matc_exact(float(matc_perm[(h + matc_point_salt[3]) & 255]) * matc_point_value_scale);
                }
            }
    return clamp(value, 0.0, 1.0);
}
