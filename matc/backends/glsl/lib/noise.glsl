// needs: noise_tables
// fmod(x, 256), in (-256, 256), exactly, as noise.wrap: for a power of
// two it is x - 256 * trunc(x / 256), every step exact (GLSL's mod() is not
// fmod: it rounds, and its result has the sign of y).
float matc_wrap(float x)
{
    MATC_PRECISE float r = x - matc_period * trunc(x / matc_period);
    return r;
}

int matc_hash3(int i, int j, int k)
{
    return matc_perm[(matc_perm[(matc_perm[i & 255] + j) & 255] + k) & 255];
}

// noise.wrap_cell: cell i (-512 < i < 512) of an axis repeating every p
// cells, in [0, p); the left operand of % is kept positive (GLSL leaves % of
// a negative operand undefined).  p = 256 is the untiled lattice.  A power of
// two masks instead (the same cell; the period is a literal, so compilers
// keep one branch), as noise._wrapped_cells does.
int matc_wrap_cell(int i, int p)
{
    return (p & (p - 1)) == 0 ? i & (p - 1) : (i + 512 * p) % p;
}
