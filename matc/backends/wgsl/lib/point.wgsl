// needs: noise
// Cell noise in [0, 1], as noise.point: the value of the nearest jittered
// feature point of the 27 cells around p's (ties: the first, z then y then x);
// the cells repeat every period cells (256: untiled).
fn matc_point(p: vec3<f32>, period: vec3<i32>) -> f32
{
    let fl = floor(p);
    let c = vec3<i32>(fl);
    let f = p - fl;
    var best: f32 = matc_f32(0x7f800000u);
    var value: f32 = 0.0;
    for (var dk: i32 = -1; dk <= 1; dk++) {
        for (var dj: i32 = -1; dj <= 1; dj++) {
            for (var di: i32 = -1; di <= 1; di++) {
                let h = matc_hash3(matc_wrap_cell(c.x + di, period.x), matc_wrap_cell(c.y + dj, period.y),
                                   matc_wrap_cell(c.z + dk, period.z));
                let jitter = vec3<f32>(f32(matc_perm(h + matc_point_salt[0])),
                                       f32(matc_perm(h + matc_point_salt[1])),
                                       f32(matc_perm(h + matc_point_salt[2]))) * matc_point_jitter_scale;
                let d = (vec3<f32>(f32(di), f32(dj), f32(dk)) + matc_exact3(jitter)) - f;
                let dd = matc_exact(d.x * d.x) + matc_exact(d.y * d.y) + matc_exact(d.z * d.z);
                if (dd < best) {
                    best = dd;
                    value = matc_exact(f32(matc_perm(h + matc_point_salt[3])) * matc_point_value_scale);
                }
            }
        }
    }
    return clamp(value, 0.0, 1.0);
}
