// needs: noise_tables classify
// fmod(x, 256), in (-256, 256), exactly, as noise.wrap (lib/noise.glsl), the
// product through matc_exact (noise.wgsl's pin).
float matc_wrap(float x)
{
    MATC_PRECISE float r = x - matc_exact(matc_period * trunc(x / matc_period));
    return r;
}

int matc_hash3(int i, int j, int k)
{
    return matc_perm[(matc_perm[(matc_perm[i & 255] + j) & 255] + k) & 255];
}

// noise.wrap_cell (lib/noise.glsl): cell i (-512 < i < 512) of an axis
// repeating every p cells, in [0, p).
int matc_wrap_cell(int i, int p)
{
    return (p & (p - 1)) == 0 ? i & (p - 1) : (i + 512 * p) % p;
}
