// needs: noise_tables classify
// fmod(x, 256), in (-256, 256), exactly, as noise.wrap: for a power of two it
// is x - 256 * trunc(x / 256), every step exact.
fn matc_wrap(x: f32) -> f32
{
    return x - matc_exact(matc_period * trunc(x / matc_period));
}

fn matc_hash3(i: i32, j: i32, k: i32) -> i32
{
    return matc_perm(matc_perm(matc_perm(i) + j) + k);
}

// noise.wrap_cell: cell i (-512 < i < 512) of an axis repeating every p
// cells, in [0, p); the left operand of % kept positive.  p = 256 is the
// untiled lattice; a power of two masks instead (the same cell), as
// noise._wrapped_cells does.
fn matc_wrap_cell(i: i32, p: i32) -> i32
{
    return select((i + 512 * p) % p, i & (p - 1), (p & (p - 1)) == 0);
}
