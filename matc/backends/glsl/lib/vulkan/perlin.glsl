// needs: noise
// lib/perlin.glsl with each product and each operation on a literal through
// matc_exact, as the dialect prints them (perlin.wgsl's pins).
float matc_fade1(float t)
{
    MATC_PRECISE float inner = matc_exact(matc_exact(t * matc_exact(matc_exact(t * 6.0) - 15.0)) + 10.0);
    MATC_PRECISE float r = matc_exact(matc_exact(matc_exact(t * t) * t) * inner);
    return r;
}

float matc_lerp1(float t, float a, float b)
{
    MATC_PRECISE float r = a + matc_exact(t * (b - a));
    return r;
}

float matc_corner(ivec3 c, vec3 f, int di, int dj, int dk, ivec3 period)
{
    int g = (matc_hash3(matc_wrap_cell(c.x + di, period.x), matc_wrap_cell(c.y + dj, period.y),
                        matc_wrap_cell(c.z + dk, period.z)) & 15) * 3;
    MATC_PRECISE float r = matc_exact(float(matc_grad[g]) * (f.x - float(di)))
                         + matc_exact(float(matc_grad[g + 1]) * (f.y - float(dj)))
                         + matc_exact(float(matc_grad[g + 2]) * (f.z - float(dk)));
    return r;
}

// Improved Perlin noise in [-1, 1], as noise.perlin; p already wrapped; the
// corners' cells repeat every period cells (256: untiled).
float matc_perlin(vec3 p, ivec3 period)
{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl);            // noise._cells: the cell, unmasked; matc_corner wraps it
    MATC_PRECISE vec3 f = p - fl;
    float u = matc_fade1(f.x), v = matc_fade1(f.y), w = matc_fade1(f.z);
    float x0 = matc_lerp1(u, matc_corner(c, f, 0, 0, 0, period), matc_corner(c, f, 1, 0, 0, period));
    float x1 = matc_lerp1(u, matc_corner(c, f, 0, 1, 0, period), matc_corner(c, f, 1, 1, 0, period));
    float x2 = matc_lerp1(u, matc_corner(c, f, 0, 0, 1, period), matc_corner(c, f, 1, 0, 1, period));
    float x3 = matc_lerp1(u, matc_corner(c, f, 0, 1, 1, period), matc_corner(c, f, 1, 1, 1, period));
    float n = matc_lerp1(w, matc_lerp1(v, x0, x1), matc_lerp1(v, x2, x3));
    return clamp(n, -1.0, 1.0);
}
