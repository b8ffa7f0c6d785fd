"""Perlin (gradient) noise and point (cell) noise over numpy arrays.

Both are functions of a 3-D point, periodic with period PERIOD on every axis,
and written with plain numpy arithmetic in the dtype of their input, so the
float32 path is exactly what a float32 GLSL shader computes from the same
constants (matc.semantics.noise_tables, which the GLSL writer imports too).

Soundness at huge coordinates: each coordinate is first wrapped into
(-PERIOD, PERIOD) with ``fmod``, which is exact in every precision (the
remainder of two floats is always representable), so the lattice index
``floor(x) & 255`` comes from a small integer and ``x - floor(x)`` is a true
fraction even at 1e7, 1e30 or the largest float.  A naive ``int(floor(x))`` overflows there, and float32
``x - floor(x)`` is 0 above 2**24.  No float64 is used in the float32 path.

Results:

* ``perlin(x, y, z)``: Ken Perlin's improved noise (2002): his permutation,
  his 16 gradients (12 cube edges, 4 repeated), quintic fade 6t^5-15t^4+10t^3,
  trilinear blend of the 8 corner dot products; then clamped to [-1, 1]
  (unclamped, gradient noise comes close to or slightly past +-1, so the clamp is what
  *guarantees* the documented range).  0 at every lattice point.
* ``point(x, y, z)``: one feature point per unit cell, jittered inside it by
  three permutation look-ups; the result is the value (in [0, 1]) of the
  nearest feature point among the 27 cells around the point's own cell
  (ties: the first in z, y, x order from -1 to +1).
* ``noise_value(kind, x, y, z)``: the four fragment types, mapped to their
  ranges by matc.semantics.noise.
* ``period``: per axis the cells after which a tiled noise repeats
  (matc.semantics.noise.wrap_cell; UNTILED is the lattice's own 256).  Perlin
  noise of another period takes :func:`_perlin_tiled`, the textbook walk with
  its corners' cells wrapped: the same operations as the fast path on the
  same values, so a period of 256 gives the untiled bits (a test holds it).
* NaN or an infinity in any coordinate gives NaN: there is no lattice cell
  there.  Every finite input gives a value in the type's range.
"""
from __future__ import annotations

import numpy as np

from matc.semantics.numpy_xp import NumpyMath
from matc.semantics.noise import UNTILED, in_range, wrap_cell

from matc.semantics.noise_tables import (GRADIENTS, PERIOD, PERM, POINT_JITTER_SALT,  # noqa: F401
                                     POINT_JITTER_SCALE, POINT_VALUE_SALT, POINT_VALUE_SCALE)

_PERM = np.array(PERM, dtype=np.intp)
_PERM2 = np.concatenate([_PERM, _PERM])       # P2[n] == PERM[n & 255]: saves the masks
_GRAD_TABLES: dict = {}


def _grad_tables(dtype):
    """Per hash value 0..255, the x, y, z of GRADIENTS[h & 15], in ``dtype``."""
    got = _GRAD_TABLES.get(dtype)
    if got is None:
        g = np.array([GRADIENTS[h & 15] for h in range(PERIOD)], dtype=dtype)
        got = _GRAD_TABLES[dtype] = (g[:, 0].copy(), g[:, 1].copy(), g[:, 2].copy())
    return got


def wrap(x: np.ndarray) -> np.ndarray:
    """``fmod(x, PERIOD)``, in (-PERIOD, PERIOD): exact in every precision, and
    never larger in magnitude than ``x``, so no precision is lost near 0 (adding
    PERIOD to negative values would cost float32 seven bits there)."""
    return np.fmod(x, x.dtype.type(PERIOD))


_POINT_TABLES: dict = {}


def _point_tables(dtype):
    """Per cell hash h: the jitter x, y, z and the value, in ``dtype``."""
    got = _POINT_TABLES.get(dtype)
    if got is None:
        h = np.arange(PERIOD)
        jit = tuple(_PERM[(h + s) & 255].astype(dtype) * dtype.type(POINT_JITTER_SCALE)
                    for s in POINT_JITTER_SALT)
        val = _PERM[(h + POINT_VALUE_SALT) & 255].astype(dtype) * dtype.type(POINT_VALUE_SCALE)
        got = _POINT_TABLES[dtype] = (*jit, val)
    return got


def _at(table, index, out=None):
    """``table[index]`` (into ``out``, of index's shape, where given) for indices
    in range by construction (every hash here is masked or bounded by its
    table): ``take``'s wrap mode leaves such an index as it is and skips the
    bounds check's error path, a quarter faster than indexing."""
    return table.take(index, mode="wrap", out=out)


def hash3(i, j, k):
    """Perlin's lattice hash of integer cells (arrays of ints in 0..255, any shape)."""
    return _at(_PERM, _at(_PERM, _at(_PERM, i & 255) + j & 255) + k & 255)


def _lattice(c):
    """(cell index in 0..255, fraction in [0, 1)) of wrapped coordinates."""
    f = np.floor(c)
    return f.astype(np.intp) & (PERIOD - 1), c - f


def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def _lerp(t, a, b):
    return a + t * (b - a)


def _prepare(x, y, z, dtype):
    """Coordinates wrapped for the lattice, and where they are all finite (None:
    everywhere).  A coordinate already inside (-PERIOD, PERIOD) is used as it is:
    fmod would return it unchanged, so this is only a shortcut."""
    x, y, z = (np.asarray(c, dtype=dtype) for c in (x, y, z))
    x, y, z = np.broadcast_arrays(x, y, z)
    return _wrapped((x, y, z), dtype)


def _wrapped(coords, dtype):
    zero = dtype.type(0)
    out, finite = [], None
    for c in coords:
        if c.size == 0 or np.abs(c).max() < PERIOD:    # NaN fails the test: slow path
            out.append(c)
            continue
        f = np.isfinite(c)
        finite = f if finite is None else finite & f
        out.append(wrap(np.where(f, c, zero)))
    return out[0], out[1], out[2], finite


def _finish(value, finite, dtype):
    return value if finite is None else np.where(finite, value, dtype.type(np.nan))


# Perlin noise, fast: the same operations on the same values in the same order
# as the textbook form (see _perlin_reference in tests/test_engine_auto.py), so
# bit for bit the same results, with fewer gathers and temporaries.  The hash
# of corner (i+di, j+dj, k+dk) is P[P[P[i+di]+j+dj]+k+dk]; with P2 (the table
# twice) and P2 shifted by one, no index needs a mask or an addition of 1.  A
# constant z (noise over a plane: the bake's uv mapping) makes the last two
# look-ups and the z term a function of the row hash alone: 511-entry tables,
# made once per z, replace two of the three gathers a corner would cost.
_PERM2_NEXT = np.concatenate([_PERM2[1:], _PERM2[:1]])     # [n] == _PERM2[n + 1]


def _fraction(c):
    """_lattice, in place on its own floor where it can."""
    f = np.floor(c)
    if np.ndim(f) == 0:
        return f.astype(np.intp) & (PERIOD - 1), c - f
    i = f.astype(np.intp)
    i &= PERIOD - 1
    np.subtract(c, f, out=f)
    return i, f


def _fade_fast(t):
    """_fade, t * t * t * (t * (t * 6 - 15) + 10), with two temporaries."""
    dt = t.dtype.type
    if np.ndim(t) == 0:
        return _fade(t)
    a = t * t
    a *= t
    b = t * dt(6)
    b -= dt(15)
    b *= t
    b += dt(10)
    a *= b
    return a


def _lerp_into(t, a, b):
    """_lerp, a + t * (b - a), computed in b's storage."""
    if np.ndim(b) == 0:
        return _lerp(t, a, b)
    np.subtract(b, a, out=b)
    b *= t
    b += a
    return b


_PLANE_TABLES: dict = {}


def _plane_tables(zi, zf, dtype):
    """For a constant z: per row hash n (P[xi] + yi, plus dj) and dk, the corner's
    x and y gradients and its z term gz * (zf - dk), as 512-entry tables.  A
    bake's plane has one z in every band: made once (keyed by zf's bits, so
    -0.0 keeps its own)."""
    key = (zi, dtype, zf.tobytes())
    got = _PLANE_TABLES.get(key)
    if got is None:
        if len(_PLANE_TABLES) >= 64:
            _PLANE_TABLES.clear()
        got = _PLANE_TABLES[key] = _make_plane_tables(zi, zf, dtype)
    return got


def _make_plane_tables(zi, zf, dtype):
    gx, gy, gz = _grad_tables(dtype)
    n = np.arange(2 * PERIOD - 1)
    out = {}
    for dj in (0, 1):
        for dk in (0, 1):
            h = _PERM2[_PERM2[n + dj] + zi + dk]
            out[dj, dk] = (gx[h], gy[h], gz[h] * (zf - dtype.type(dk)))
    return out


def _cells(c):
    """(the integer cell floor(c), unmasked, in -PERIOD..PERIOD - 1 for a
    wrapped coordinate; the fraction c - floor(c))."""
    f = np.floor(c)
    return f.astype(np.intp), c - f


def _wrapped_cells(c, period: int, steps) -> dict:
    """{d: wrap_cell(c + d, period)} for each step d; for a power of two, the
    same cells by a mask (two's complement), which numpy does faster than %."""
    if period & (period - 1) == 0:
        return {d: (c + d) & (period - 1) for d in steps}
    return {d: wrap_cell(c + d, period) for d in steps}


def _perlin_tiled(x, y, z, period, dtype) -> np.ndarray:
    """Perlin noise whose corner cells repeat with ``period`` (per axis)."""
    x, y, z, finite = _prepare(x, y, z, dtype)
    (cx, xf), (cy, yf), (cz, zf) = _cells(x), _cells(y), _cells(z)
    cells = [_wrapped_cells(c, p, (0, 1)) for c, p in zip((cx, cy, cz), period)]
    u, v, w = _fade_fast(xf), _fade_fast(yf), _fade_fast(zf)
    one = dtype.type(1)
    fracs = ((xf, xf - one), (yf, yf - one), (zf, zf - one))
    gx, gy, gz = _grad_tables(dtype)

    def corner(di, dj, dk):
        h = hash3(cells[0][di], cells[1][dj], cells[2][dk])
        return gx[h] * fracs[0][di] + gy[h] * fracs[1][dj] + gz[h] * fracs[2][dk]

    x0 = _lerp(u, corner(0, 0, 0), corner(1, 0, 0))
    x1 = _lerp(u, corner(0, 1, 0), corner(1, 1, 0))
    x2 = _lerp(u, corner(0, 0, 1), corner(1, 0, 1))
    x3 = _lerp(u, corner(0, 1, 1), corner(1, 1, 1))
    n = np.clip(_lerp(w, _lerp(v, x0, x1), _lerp(v, x2, x3)), -one, one)
    return _finish(n, finite, dtype)


_SOLID_TABLES: dict = {}


def _solid_tables(dtype):
    """For a z that varies: per dk and axis, the gradient of P2[n + dk] for
    each n (512 entries), made once per dtype."""
    got = _SOLID_TABLES.get(dtype)
    if got is None:
        grads = _grad_tables(dtype)
        got = _SOLID_TABLES[dtype] = (tuple(g[_PERM2] for g in grads), tuple(g[_PERM2_NEXT] for g in grads))
    return got


def perlin(x, y, z, dtype=np.float64, period: tuple = UNTILED) -> np.ndarray:
    """Improved Perlin noise in [-1, 1] (NaN where a coordinate is not finite)."""
    dtype = np.dtype(dtype)
    if tuple(period) != UNTILED:
        with np.errstate(all="ignore"):
            return _perlin_tiled(x, y, z, tuple(period), dtype)
    with np.errstate(all="ignore"):
        x, y, z = (np.asarray(c, dtype=dtype) for c in (x, y, z))
        shape = np.broadcast_shapes(x.shape, y.shape, z.shape)
        x, y = (c if c.shape == shape else np.broadcast_to(c, shape) for c in (x, y))
        if z.ndim and z.shape != shape:
            z = np.broadcast_to(z, shape)
        x, y, z, finite = _wrapped((x, y, z), dtype)
        (xi, xf), (yi, yf), (zi, zf) = _fraction(x), _fraction(y), _fraction(z)
        u, v, w = _fade_fast(xf), _fade_fast(yf), _fade_fast(zf)
        one = dtype.type(1)
        P, P_next = _PERM2, _PERM2_NEXT
        a = _at(P, xi)
        a += yi
        b = _at(P_next, xi)
        b += yi
        xs = (xf, xf - one)
        ys = (yf, yf - one)
        del xi, yi
        # one scratch array for every corner's second and third terms: it stays
        # in the core's cache, where a new temporary each time would not
        scratch = np.empty(shape, dtype) if shape else None
        if np.ndim(zf) == 0:
            corner = _plane_corner(_plane_tables(int(zi), zf, dtype), (a, b), xs, ys, scratch)
        else:
            corner = _solid_corner(_solid_tables(dtype), a, b, zi, (zf, zf - one), xs, ys, scratch)
        x0 = _lerp_into(u, corner(0, 0, 0), corner(1, 0, 0))
        x1 = _lerp_into(u, corner(0, 1, 0), corner(1, 1, 0))
        x2 = _lerp_into(u, corner(0, 0, 1), corner(1, 0, 1))
        x3 = _lerp_into(u, corner(0, 1, 1), corner(1, 1, 1))
        n = _lerp_into(w, _lerp_into(v, x0, x1), _lerp_into(v, x2, x3))
        n = np.clip(n, -one, one, out=n if n.ndim else None)
        return _finish(n, finite, dtype)


def _plane_corner(tables, row: tuple, xs: tuple, ys: tuple, scratch):
    """perlin's corner term where z is one number: the z gradient's term is
    in the plane's tables, so each corner is two lookups and a third added."""
    def corner(di, dj, dk):
        gx, gy, gz_term = tables[dj, dk]
        r = row[di]
        t = _at(gx, r)
        t *= xs[di]
        s = _at(gy, r, scratch)
        s *= ys[dj]
        t += s
        t += _at(gz_term, r, scratch)
        return t
    return corner


def _solid_corner(g_at, a, b, zi, zs: tuple, xs: tuple, ys: tuple, scratch):
    """perlin's corner term where z varies: three gradient lookups per corner."""
    rows = {(0, 0): _at(_PERM2, a), (0, 1): _at(_PERM2_NEXT, a), (1, 0): _at(_PERM2, b), (1, 1): _at(_PERM2_NEXT, b)}
    for r in rows.values():
        r += zi

    def corner(di, dj, dk):
        r = rows[di, dj]
        gx, gy, gz = g_at[dk]
        t = _at(gx, r)
        t *= xs[di]
        s = _at(gy, r, scratch)
        s *= ys[dj]
        t += s
        s = _at(gz, r, scratch)
        s *= zs[dk]
        t += s
        return t
    return corner


def point(x, y, z, dtype=np.float64, period: tuple = UNTILED) -> np.ndarray:
    """Cell noise in [0, 1]: the value of the nearest jittered feature point."""
    dtype = np.dtype(dtype)
    with np.errstate(all="ignore"):
        x, y, z, finite = _prepare(x, y, z, dtype)
        (cx, xf), (cy, yf), (cz, zf) = _cells(x), _cells(y), _cells(z)
        xi, yi, zi = (_wrapped_cells(c, p, (-1, 0, 1)) for c, p in zip((cx, cy, cz), tuple(period)))
        jx, jy, jz, cellv = _point_tables(dtype)
        best = np.full(x.shape, np.inf, dtype=dtype)
        value = np.zeros(x.shape, dtype=dtype)
        for dk in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    h = hash3(xi[di], yi[dj], zi[dk])
                    dx = (dtype.type(di) + _at(jx, h)) - xf
                    dy = (dtype.type(dj) + _at(jy, h)) - yf
                    dz = (dtype.type(dk) + _at(jz, h)) - zf
                    d = dx * dx + dy * dy + dz * dz
                    closer = d < best
                    best = np.where(closer, d, best)
                    value = np.where(closer, _at(cellv, h), value)
        return _finish(np.clip(value, dtype.type(0), dtype.type(1)), finite, dtype)


def noise_value(kind: int, x, y, z, dtype=np.float64) -> np.ndarray:
    """The noise fragment's value (one channel; the fragment emits it as grey)
    for a NoiseType ``kind`` (matc.semantics.noise): 0 Perlin [0,1], 1 Perlin
    [-1,1], 2 point [0,1], 3 point [-1,1]."""
    with np.errstate(all="ignore"):
        return in_range(NoiseMath(dtype), kind, x, y, z)


class NoiseMath(NumpyMath):
    """The numpy namespace with the lattice walks of this module."""

    def noise(self, base: str, x, y, z, period: tuple = UNTILED):
        return (perlin if base == "perlin" else point)(x, y, z, self.dtype, period)
