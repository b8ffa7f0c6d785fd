"""Noise: documented ranges in both precisions, at every coordinate, and soundness
where naive float32 lattice arithmetic breaks (1e7 and beyond)."""
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from matc.engines import noise
DTYPES = (np.float32, np.float64)
RANGES = {0: (0.0, 1.0), 1: (-1.0, 1.0), 2: (0.0, 1.0), 3: (-1.0, 1.0)}
HUGE = (1e7, 1e7 + 0.5, 2.0 ** 24, 2.0 ** 24 + 3, 1e10, -1e10, 3e9, 1e30, -1e30, 3.4e38, -3.4e38)


def _coords(dtype, n=20000, seed=0, scale=300.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-scale, scale, (3, n)).astype(dtype)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("kind", [0, 1, 2, 3])
def test_every_type_stays_in_its_range(kind, dtype):
    lo, hi = RANGES[kind]
    x = _coords(dtype, seed=kind)
    v = noise.noise_value(kind, *x, dtype=dtype)
    assert v.dtype == np.dtype(dtype)
    assert np.all((v >= lo) & (v <= hi))
    assert v.max() - v.min() > 0.5 * (hi - lo)    # and actually uses the range


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("kind", [0, 1, 2, 3])
def test_huge_tiny_and_signed_zero_coordinates_stay_in_range(kind, dtype):
    lo, hi = RANGES[kind]
    vals = list(HUGE) + [5e-324, -5e-324, 1e-45, -0.0, 0.0, np.finfo(dtype).max, -np.finfo(dtype).max,
                         np.finfo(dtype).tiny]
    g = np.array(np.meshgrid(vals, vals, [0.25, 1e7, -3.5])).reshape(3, -1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = noise.noise_value(kind, *g.astype(dtype), dtype=dtype)
    assert not np.isnan(v).any()
    assert np.all((v >= lo) & (v <= hi))


@pytest.mark.parametrize("dtype", DTYPES)
def test_wrap_is_exact_so_huge_coordinates_are_periodic(dtype):
    # 1e7 = 39062 * 256 + 128 exactly, in float32 too: the noise there is the noise at 128
    x = np.array([1e7, 1e7 + 0.5, 2.0 ** 40 + 3.25, -1e7], dtype=dtype)
    w = noise.wrap(x)
    expect = np.array([math.fmod(float(a), 256.0) for a in x], dtype=dtype)
    assert np.array_equal(w, expect)
    y = np.full(x.shape, 0.375, dtype)
    assert np.array_equal(noise.perlin(x, y, y, dtype), noise.perlin(expect, y, y, dtype))
    # the fraction survives: at 1e7 + 0.5 the noise is not the lattice value
    if dtype is np.float64:
        assert noise.perlin(x[1:2], y[:1], y[:1], dtype)[0] != noise.perlin(x[:1], y[:1], y[:1], dtype)[0]


@pytest.mark.parametrize("dtype", DTYPES)
def test_period_is_256_on_every_axis(dtype):
    x = _coords(dtype, 2000, seed=3, scale=100.0)
    base = noise.perlin(*x, dtype=dtype)
    for axis in range(3):
        shifted = x.copy()
        shifted[axis] = shifted[axis] + dtype(256.0)
        exact = shifted[axis] - dtype(256.0) == x[axis]
        got = noise.perlin(*shifted, dtype=dtype)
        assert np.array_equal(got[exact], base[exact])


def test_perlin_is_zero_on_the_lattice_and_continuous():
    i = np.arange(-5, 6, dtype=np.float64)
    g = np.array(np.meshgrid(i, i, i)).reshape(3, -1)
    assert np.all(noise.perlin(*g) == 0.0)
    x = _coords(np.float64, 5000, seed=4, scale=20.0)
    d = noise.perlin(*(x + 1e-6)) - noise.perlin(*x)
    assert np.abs(d).max() < 1e-4


def test_float32_path_tracks_float64_closely():
    x = _coords(np.float32, 20000, seed=5, scale=16.0)
    for kind in (0, 1):
        a = noise.noise_value(kind, *x, dtype=np.float32).astype(np.float64)
        b = noise.noise_value(kind, *x.astype(np.float64), dtype=np.float64)
        assert np.abs(a - b).max() < 2e-5
    # point noise is piecewise constant: almost every point picks the same cell
    a = noise.point(*x, dtype=np.float32).astype(np.float64)
    b = noise.point(*x.astype(np.float64), dtype=np.float64)
    assert np.mean(np.abs(a - b) < 1e-6) > 0.999


def test_point_noise_values_come_from_the_cell_table():
    x = _coords(np.float64, 3000, seed=6, scale=50.0)
    v = noise.point(*x)
    table = {p * (1.0 / 255.0) for p in noise.PERM}
    assert set(np.unique(v)).issubset(table)


@pytest.mark.parametrize("dtype", DTYPES)
def test_non_finite_coordinates_give_nan(dtype):
    bad = np.array([np.nan, np.inf, -np.inf, 1.0], dtype=dtype)
    ok = np.zeros(4, dtype)
    for kind in range(4):
        v = noise.noise_value(kind, bad, ok, ok, dtype=dtype)
        assert np.isnan(v[:3]).all() and not np.isnan(v[3])
        v = noise.noise_value(kind, ok, ok, bad, dtype=dtype)
        assert np.isnan(v[:3]).all()


def test_constants_are_the_reference_ones():
    assert sorted(noise.PERM) == list(range(256)) and noise.PERM[:4] == (151, 160, 137, 91)
    assert len(noise.GRADIENTS) == 16 and all(sum(abs(c) for c in g) == 2 for g in noise.GRADIENTS)
    assert noise.hash3(np.array([0]), np.array([0]), np.array([0]))[0] == \
        noise.PERM[(noise.PERM[(noise.PERM[0] + 0) & 255] + 0) & 255]


finite = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None)
@given(finite, finite, finite, st.sampled_from([0, 1, 2, 3]), st.sampled_from(DTYPES))
def test_any_coordinate_is_in_range_or_nan(x, y, z, kind, dtype):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the float64 -> float32 cast of the inputs themselves
        xs = [np.array([c]).astype(dtype) for c in (x, y, z)]
    lo, hi = RANGES[kind]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = noise.noise_value(kind, *xs, dtype=dtype)[0]
    if all(np.isfinite(c[0]) for c in xs):
        assert lo <= v <= hi
    else:
        assert np.isnan(v)
