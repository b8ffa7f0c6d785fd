// needs: noise
float matc_fade1(float t)
{
    MATC_PRECISE float r = t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    return r;
}

float matc_lerp1(float t, float a, float b)
{
    MATC_PRECISE float r = a + t * (b - a);
    return r;
}

float matc_corner(ivec3 c, vec3 f, int di, int dj, int dk)
{
    int g = (matc_hash3(c.x + di, c.y + dj, c.z + dk) & 15) * 3;
    MATC_PRECISE float r = float(matc_grad[g]) * (f.x - float(di))
                         + float(matc_grad[g + 1]) * (f.y - float(dj))
                         + float(matc_grad[g + 2]) * (f.z - float(dk));
    return r;
}

// Improved Perlin noise in [-1, 1], as noise.perlin; p already wrapped.
float matc_perlin(vec3 p)
{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl) & 255;      // noise._lattice: the cell, also for negative p
    MATC_PRECISE vec3 f = p - fl;
    float u = matc_fade1(f.x), v = matc_fade1(f.y), w = matc_fade1(f.z);
    float x0 = matc_lerp1(u, matc_corner(c, f, 0, 0, 0), matc_corner(c, f, 1, 0, 0));
    float x1 = matc_lerp1(u, matc_corner(c, f, 0, 1, 0), matc_corner(c, f, 1, 1, 0));
    float x2 = matc_lerp1(u, matc_corner(c, f, 0, 0, 1), matc_corner(c, f, 1, 0, 1));
    float x3 = matc_lerp1(u, matc_corner(c, f, 0, 1, 1), matc_corner(c, f, 1, 1, 1));
    float n = matc_lerp1(w, matc_lerp1(v, x0, x1), matc_lerp1(v, x2, x3));
    return clamp(n, -1.0, 1.0);
}
