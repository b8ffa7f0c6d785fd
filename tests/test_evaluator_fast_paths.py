"""The numpy evaluator's shortcuts give what the plain computation gives: a
grey channel computed once (semantics.xp.channelwise), a ramp segment
counted instead of searched, a uniform ``where`` answered by one side, the
plan and noise tables kept between bands (and told apart by context, dtype
and the sign of a zero)."""
from __future__ import annotations

import numpy as np
import pytest

from matc.frontend.loader import load_source
from matc.engines import noise
from matc.semantics import numpy_xp
from matc.ir.context import BakeContext
from matc.engines.evaluate import evaluate, plane_points
from matc.semantics.numpy_xp import NumpyMath
from matc.semantics.xp import SCALAR, channelwise


def bits(a):
    a = np.asarray(a)
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint64)


def test_channelwise_computes_grey_operands_once():
    calls = []

    def add(a, b):
        calls.append((a, b))
        return a + b

    grey, k = np.arange(4.0), np.float32(2.0)
    out = channelwise(add, (grey, grey, grey), (k, k, k))
    assert len(calls) == 1 and out[0] is out[1] is out[2]
    assert np.array_equal(out[0], grey + k)
    calls.clear()
    red = np.ones(4)
    out = channelwise(add, (red, grey, grey), (k, k, k))
    assert len(calls) == 3 and np.array_equal(out[0], red + k) and np.array_equal(out[2], grey + k)
    assert channelwise(lambda a: SCALAR.relu(a), (-1.0, 2.0, -0.0)) == (0.0, 2.0, 0.0)


def _searched(v, positions):
    pos = np.asarray(positions, dtype=np.float32)
    i = np.searchsorted(pos, v, side="right") - 1
    return np.where(i >= len(pos) - 1, -1, i)


@pytest.mark.parametrize("positions", [(0.0, 0.45, 1.0), (0.0, 0.0, 1.0), (-0.0, 0.0), (-np.inf, 0.0, np.inf),
                                       (0.0, 1.0, 1.0, 2.0), tuple(np.linspace(-1, 1, 16))])
def test_segment_counted_is_segment_searched(positions):
    v = np.array([np.nan, -np.inf, np.inf, -0.0, 0.0, 0.45, 0.4499, 1.0, 1.1, -1, 0.5, 2.0, -2.0, 1e30],
                 dtype=np.float32)
    assert np.array_equal(NumpyMath(np.float32).segment(v, positions), _searched(v, positions))


def test_segment_of_many_positions_searches(monkeypatch):
    positions = tuple(np.linspace(0, 1, 40))
    v = np.linspace(-0.5, 1.5, 301).astype(np.float32)
    counted = NumpyMath(np.float32).segment(v, positions)
    monkeypatch.setattr(numpy_xp, "_FEW_POSITIONS", 1000)
    assert np.array_equal(NumpyMath(np.float32).segment(v, positions), counted)
    assert np.array_equal(counted, _searched(v, positions))


def test_where_of_a_uniform_condition_is_where():
    xp = NumpyMath(np.float32)
    a = np.arange(5, dtype=np.float32)
    b = -a
    for cond in (np.zeros(5, bool), np.ones(5, bool), np.array([1, 0, 1, 0, 0], bool)):
        for x, y in ((a, b), (1.0, b), (a, np.float32(7)), (np.float32(3), 4.0), (np.nan, a)):
            want = np.where(cond, x, y)
            got = xp.where(cond, x, y)
            assert got.shape == want.shape and got.dtype == want.dtype
            assert np.array_equal(bits(got), bits(want))
    ints = np.arange(5)
    assert xp.where(np.ones(5, bool), ints, 0) is ints       # the side taken as it is
    assert xp.where(np.zeros(5, bool), ints, 0).tolist() == [0] * 5


def test_fades_of_one_control_compute_its_parts_once_and_give_the_plain_fades_bits():
    """A set's lighting variants fade by the same mask one after another: the mask's 1 - c, c == 1 and
    c == 0 are computed once, and each fade has the bits of the plain computation (a namespace without
    fade_control), the control's ends, NaN and a signed zero included."""
    from matc.ir.fragments import Blender, BlendType
    from matc.semantics.arithmetic import blend

    class Plain(NumpyMath):
        fade_control = None
    xp, plain = NumpyMath(np.float32), Plain(np.float32)
    c = np.array([0.0, -0.0, 1.0, 0.3, np.nan, 0.7, 2.0, 1e-30], dtype=np.float32)
    a = np.array([1.1, 2.0, -3.0, np.inf, 4.0, -0.0, 0.5, 7.0], dtype=np.float32)
    b = np.linspace(-1, 1, 8).astype(np.float32)
    fade = Blender(BlendType.FADE)
    first = blend(xp, fade, (a, b, a), (b, b, np.float32(-0.5)), (c, c, c))
    parts = xp.fade_control(c)
    assert xp.fade_control(c) is parts
    again = blend(xp, fade, (b, a, a), (a, np.float32(3), b), (c, c, c))
    for got, x, y in ((first, (a, b, a), (b, b, np.float32(-0.5))), (again, (b, a, a), (a, np.float32(3), b))):
        want = blend(plain, fade, x, y, (c, c, c))
        assert all(np.array_equal(bits(g), bits(w)) for g, w in zip(got, want))
    # c == 1 and c == 0 are counted once, where fade_control makes them: every fade's where reads the counts
    assert [xp._counts[id(p)] for p in parts[1:]] == [(parts[1], 1), (parts[2], 2)]
    for k in range(NumpyMath.FADE_CONTROLS + 1):    # the oldest controls' parts go, and their counts
        xp.fade_control(np.full(3, k, dtype=np.float32))
    assert xp.fade_control(c) is not parts and len(xp._controls) <= NumpyMath.FADE_CONTROLS
    assert all(id(p) not in xp._counts or xp._counts[id(p)][0] is not p for p in parts[1:])
    assert len(xp._counts) <= 2 * NumpyMath.FADE_CONTROLS


def test_plane_noise_tables_tell_signed_zeros_apart():
    x = np.linspace(-3, 3, 97, dtype=np.float32)
    for z in (np.float32(0.0), np.float32(-0.0), np.float32(-0.0), np.float32(0.25)):
        noise._PLANE_TABLES.clear()
        fresh = noise.perlin(x, x[::-1], z, np.float32)
        noise.perlin(x, x, np.float32(-z), np.float32)          # the other sign's tables are made too
        assert np.array_equal(bits(noise.perlin(x, x[::-1], z, np.float32)), bits(fresh))


def test_plan_is_per_context_and_dtype():
    m = load_source("material m { output color(alternative(rgb(1, 0.1, 0.2), rgb(2, 2, 2))) }", "t.mat").materials[0]
    a, b = BakeContext(), BakeContext(alternative="b")
    pts = plane_points(4, 2, context=a)
    for _ in range(2):                      # the second time from the kept plans
        assert evaluate(m, points=pts, context=a)[0].tolist() == [1.0, np.float32(0.1), np.float32(0.2)]
        assert evaluate(m, points=pts, context=b)[0].tolist() == [2.0, 2.0, 2.0]
        assert evaluate(m, points=pts, context=a, dtype=np.float64)[0].tolist() == [1.0, 0.1, 0.2]


def test_numpy_bands_run_on_one_thread_unless_asked(monkeypatch):
    from matc.engines import bands as bake
    monkeypatch.delenv("MATC_BAKE_THREADS", raising=False)
    assert bake._threads() == 1
    monkeypatch.setenv("MATC_BAKE_THREADS", "3")
    assert bake._threads() == 3
    monkeypatch.setenv("MATC_BAKE_THREADS", "many")
    assert bake._threads() == 1


def test_bands_on_several_threads_are_the_bands_on_one():
    from matc.engines.bands import BakeSettings, bake_bands
    from matc.compiler import compile_paths
    from pathlib import Path
    (m,) = compile_paths([str(Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials" / "marble.mat")]) \
        .program.materials
    s = BakeSettings(width=64, height=40)
    one = [(y0, y1, px) for y0, y1, px in bake_bands(m, s, band_points=64 * 3, threads=1)]
    three = [(y0, y1, px) for y0, y1, px in bake_bands(m, s, band_points=64 * 3, threads=3)]
    assert [b[:2] for b in one] == [b[:2] for b in three] and len(one) == 14
    assert all(np.array_equal(bits(a[2]), bits(b[2])) for a, b in zip(one, three))
