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

// Component ``axis`` of gradient h & 15 (matc.semantics.noise_tables.GRADIENTS),
// from its word of two-bit fields: the integer the table holds, without a load.
fn matc_gradient(word: u32, h: i32) -> f32
{
    return f32(i32((word >> (u32(h & 15) * 2u)) & 3u) - 1);
}

// The corner's gradient (h: its hash) dotted with its offset d, as noise.perlin sums it.
fn matc_corner(h: i32, d: vec3<f32>) -> f32
{
    return matc_exact(matc_gradient(matc_grad_x, h) * d.x)
         + matc_exact(matc_gradient(matc_grad_y, h) * d.y)
         + matc_exact(matc_gradient(matc_grad_z, h) * d.z);
}

// Improved Perlin noise in [-1, 1], as noise.perlin; p already wrapped; the
// corners' cells repeat every period cells (256: untiled).  The eight corners'
// hashes (matc_hash3 of their wrapped cells) share their inner lookups, as
// Perlin's reference does: 14 table reads, not 24 (each a gather on lavapipe).
fn matc_perlin(p: vec3<f32>, period: vec3<i32>) -> f32
{
    let fl = floor(p);
    let c = vec3<i32>(fl);          // noise._cells: the cell, unmasked; wrapped here
    let f = p - fl;
    let u = matc_fade1(f.x);
    let v = matc_fade1(f.y);
    let w = matc_fade1(f.z);
    let i0 = matc_wrap_cell(c.x, period.x);
    let i1 = matc_wrap_cell(c.x + 1, period.x);
    let j0 = matc_wrap_cell(c.y, period.y);
    let j1 = matc_wrap_cell(c.y + 1, period.y);
    let k0 = matc_wrap_cell(c.z, period.z);
    let k1 = matc_wrap_cell(c.z + 1, period.z);
    let a0 = matc_perm(i0);
    let a1 = matc_perm(i1);
    let b00 = matc_perm(a0 + j0);
    let b10 = matc_perm(a1 + j0);
    let b01 = matc_perm(a0 + j1);
    let b11 = matc_perm(a1 + j1);
    let g = f - vec3<f32>(1.0);     // the far corners' offsets, f - 1 exactly as f - f32(1)
    let x0 = matc_lerp1(u, matc_corner(matc_perm(b00 + k0), f),
                        matc_corner(matc_perm(b10 + k0), vec3<f32>(g.x, f.y, f.z)));
    let x1 = matc_lerp1(u, matc_corner(matc_perm(b01 + k0), vec3<f32>(f.x, g.y, f.z)),
                        matc_corner(matc_perm(b11 + k0), vec3<f32>(g.x, g.y, f.z)));
    let x2 = matc_lerp1(u, matc_corner(matc_perm(b00 + k1), vec3<f32>(f.x, f.y, g.z)),
                        matc_corner(matc_perm(b10 + k1), vec3<f32>(g.x, f.y, g.z)));
    let x3 = matc_lerp1(u, matc_corner(matc_perm(b01 + k1), vec3<f32>(f.x, g.y, g.z)),
                        matc_corner(matc_perm(b11 + k1), g));
    let n = matc_lerp1(w, matc_lerp1(v, x0, x1), matc_lerp1(v, x2, x3));
    return clamp(n, -1.0, 1.0);
}
