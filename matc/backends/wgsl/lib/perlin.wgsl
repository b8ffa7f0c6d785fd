// needs: noise
// Each product and each operation on a literal through matc_exact, as the
// dialect prints them (no driver rewrite spans two operations).
fn matc_fade1(t: f32) -> f32
{
    let inner = matc_exact(matc_exact(t * matc_exact(matc_exact(t * 6.0) - 15.0)) + 10.0);
    return matc_exact(matc_exact(matc_exact(t * t) * t) * inner);
}

fn matc_lerp1(t: f32, a: f32, b: f32) -> f32
{
    return a + matc_exact(t * (b - a));
}

fn matc_corner(c: vec3<i32>, f: vec3<f32>, di: i32, dj: i32, dk: i32, period: vec3<i32>) -> f32
{
    let g = (matc_hash3(matc_wrap_cell(c.x + di, period.x), matc_wrap_cell(c.y + dj, period.y),
                        matc_wrap_cell(c.z + dk, period.z)) & 15) * 3;
    return matc_exact(f32(matc_grad[g]) * (f.x - f32(di)))
         + matc_exact(f32(matc_grad[g + 1]) * (f.y - f32(dj)))
         + matc_exact(f32(matc_grad[g + 2]) * (f.z - f32(dk)));
}

// Improved Perlin noise in [-1, 1], as noise.perlin; p already wrapped; the
// corners' cells repeat every period cells (256: untiled).
fn matc_perlin(p: vec3<f32>, period: vec3<i32>) -> f32
{
    let fl = floor(p);
    let c = vec3<i32>(fl);          // noise._cells: the cell, unmasked; matc_corner wraps it
    let f = p - fl;
    let u = matc_fade1(f.x);
    let v = matc_fade1(f.y);
    let w = matc_fade1(f.z);
    let x0 = matc_lerp1(u, matc_corner(c, f, 0, 0, 0, period), matc_corner(c, f, 1, 0, 0, period));
    let x1 = matc_lerp1(u, matc_corner(c, f, 0, 1, 0, period), matc_corner(c, f, 1, 1, 0, period));
    let x2 = matc_lerp1(u, matc_corner(c, f, 0, 0, 1, period), matc_corner(c, f, 1, 0, 1, period));
    let x3 = matc_lerp1(u, matc_corner(c, f, 0, 1, 1, period), matc_corner(c, f, 1, 1, 1, period));
    let n = matc_lerp1(w, matc_lerp1(v, x0, x1), matc_lerp1(v, x2, x3));
    return clamp(n, -1.0, 1.0);
}
