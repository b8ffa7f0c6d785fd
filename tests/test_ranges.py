"""Value-range analysis (matc.passes.ranges): the bounds hold, and are tight
where they are exact.

The property: over random graphs of every fragment type (constants drawn
from NaN, +-inf, -0.0, denormals and the ends of the range), evaluated by the
numpy evaluator in float64 at random surface points of the analysis' surface
model (u, v in [0, 1], position in [-1, 1]^3, unit normal and eye, a unit
view facing the viewer),
every fragment's value lies within its proven range, NaN only where the
range says it may be NaN; in float32 too, its infinities and NaN included,
its finite values within float32's rounding of the bounds.

Set MATC_RANGE_EXAMPLES for a longer run.
"""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from strategies import extreme_floats, materials

from matc.diagnostics import MatcError
from matc.ir.fragments import (Alternative, Animation, Blender, BlendType, Clamp, Color, Geometry, Light,
                               LightType, Material, Matrix, Noise, NoiseType, Output, Ramp, RampPoint,
                               RampType, Texture)
from matc.passes.ranges import UNBOUNDED, Interval, Range, range_of, value_ranges
from matc.ir.context import BakeContext, Environment, LightSource
from matc.engines.evaluate import Image, evaluate

EXAMPLES = int(os.environ.get("MATC_RANGE_EXAMPLES", "150"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
INF, NAN = math.inf, math.nan

NAMES = st.sampled_from(("", "map_u", "map_v", "vertex", "normal", "color_r", "color_g", "temp"))
FLOATS = st.one_of(extreme_floats(), st.floats(-4, 4), st.sampled_from((0.0, 0.5, 1.0, 2.0, -1.0)))
PIXELS = st.one_of(st.floats(0, 1, width=32), st.sampled_from((0.0, 1.0, -2.0, 3.5)))


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def surface_points(seed: int, n: int = 64) -> dict:
    rng = np.random.default_rng(seed)
    u = np.concatenate([[0.0, 1.0, 0.0, 1.0], rng.random(n - 4)])
    v = np.concatenate([[0.0, 0.0, 1.0, 1.0], rng.random(n - 4)])
    pos = np.concatenate([[[-1, -1, -1], [1, 1, 1], [0, 0, 0], [1, -1, 0]], rng.uniform(-1, 1, (n - 4, 3))])
    normal = _unit(rng, n)
    view = _unit(rng, n)
    view[:, 2] = np.abs(view[:, 2])             # a seen surface faces the viewer
    return {"u": u, "v": v, "position": pos, "normal": normal, "eye": _unit(rng, n), "view": view}


def probe(material: Material, fid: int) -> Material:
    """``material`` with an output that shows fragment ``fid``."""
    frags = dict(material.fragments)
    frags[max(frags) + 1] = Output(label="probe", front=fid)
    return material.with_fragments(frags)


def assert_within(values: np.ndarray, r: Range, what: str, rel: float = 0.0):
    """Every value in ``r``; ``rel``: finite values may pass a finite end by
    that much of it (float32 rounds where the bounds are float64's)."""
    for ch, iv in enumerate(r.channels):
        col = values[:, ch].astype(np.float64)
        nan = np.isnan(col)
        assert iv.may_nan or not nan.any(), f"{what} channel {ch}: NaN outside {r}"
        nums = col[~nan]
        lo = iv.lo - rel * (abs(iv.lo) + 1e-30) if math.isfinite(iv.lo) else iv.lo
        hi = iv.hi + rel * (abs(iv.hi) + 1e-30) if math.isfinite(iv.hi) else iv.hi
        assert ((nums >= lo) & (nums <= hi)).all(), \
            f"{what} channel {ch}: {nums[(nums < lo) | (nums > hi)][:4]} outside {r}"


@st.composite
def scenes(draw) -> BakeContext:
    lights = draw(st.lists(st.one_of(
        st.builds(lambda c: LightSource("directional", (0.6, 0.0, 0.8), (c, c * 0.5, 1.0)), st.floats(0, 4)),
        st.builds(lambda z, c: LightSource("point", (0.2, 0.3, z), (c, c, c)),
                  st.floats(-3, 3), st.floats(0, 2))), max_size=2))
    env = draw(st.sampled_from((Environment(), Environment("sky"), Environment("uniform", color=(2.0, 0.0, 0.5)))))
    h, w = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    px = draw(st.lists(PIXELS, min_size=h * w * 3, max_size=h * w * 3))
    img = Image("<test>", np.array(px, dtype=np.float32).reshape(h, w, 3), ("R", "G", "B"))
    return BakeContext(layers={"map_u": "u", "map_v": "v", "vertex": "position", "normal": "normal",
                               "color_r": (0.25,), "color_g": (-3.0, 0.0, 7.0)},
                       lights=tuple(lights), environment=env, bitmaps={n: img for n in range(8)},
                       alternative=draw(st.sampled_from("ab")), animations={"": (0.5, -1.0, INF)})


@SETTINGS
@given(materials(max_fragments=10, floats=FLOATS, names=NAMES), scenes(), st.integers(0, 2 ** 32 - 1),
       st.booleans())
@pytest.mark.slow
def test_every_value_lies_within_its_range(material, context, seed, with_context):
    # texture bitmaps: a few nodes, so that the drawn ones are bound
    frags = {fid: (dataclasses.replace(f, bitmap=f.bitmap % 8) if isinstance(f, Texture) else f)
             for fid, f in material.fragments.items()}
    material = material.with_fragments(frags)
    ranges = value_ranges(material.fragments, context if with_context else None)
    if not with_context:        # the default scene, with what the material reads bound
        context = context.replace(lights=BakeContext().lights, environment=Environment())
    points = surface_points(seed)
    for fid, frag in material.fragments.items():
        if isinstance(frag, Output):
            continue
        for dtype, rel in ((np.float64, 0.0), (np.float32, 1e-4)):
            try:
                got = evaluate(probe(material, fid), "probe", points=points, context=context, dtype=dtype)
            except MatcError:                   # a layer or bitmap layer the scene lacks
                break
            assert_within(got, ranges[fid], f"%{fid} {frag!r} in {np.dtype(dtype)}", rel)


# --------------------------------------------------------------------------- exact cases

def ranges_of(*frags, context=None) -> list:
    m = {i + 1: f for i, f in enumerate(frags)}
    r = value_ranges(m, context)
    return [r.get(i + 1) for i in range(len(frags))]


UV = Geometry(layer_r="map_u", layer_g="map_v")


def test_constants_and_the_plane():
    c, g = ranges_of(Color(red=0.5, green=-0.0, blue=INF), UV)
    assert c == Range.of(Interval(0.5, 0.5), Interval(0.0, 0.0), Interval(INF, INF))
    assert g == Range.of(Interval(0.0, 1.0), Interval(0.0, 1.0), Interval(0.0, 0.0))
    assert str(g) == "([0, 1], [0, 1], 0)"


def test_noise_ranges_are_the_documented_ones():
    got = ranges_of(UV, *[Noise(type=t, mapping=1) for t in NoiseType])
    assert [str(r) for r in got[1:]] == ["[0, 1]", "[-1, 1]", "[0, 1]", "[-1, 1]"]
    # a coordinate that may be infinite or NaN makes noise NaN there
    c, n = ranges_of(Color(red=INF, green=0.0, blue=0.0), Noise(mapping=1))
    assert n.may_nan


def test_clamp_and_blender_arithmetic_is_exact():
    uv, n, lo, hi, add, sub, mul = ranges_of(
        UV, Noise(type=NoiseType.PERLIN_MINUS_ONE_TO_ONE, mapping=1),
        Clamp(min=False, red=-0.5, green=-0.5, blue=-0.5, data=2), Clamp(min=True, red=0.25, green=2, blue=0.25, data=3),
        Blender(type=BlendType.ADD, data_a=4, data_b=1), Blender(type=BlendType.SUBTRACT, data_a=4, data_b=1),
        Blender(type=BlendType.MULTIPLY, data_a=4, data_b=4))
    assert str(hi) == "([-0.5, 0.25], [-0.5, 1], [-0.5, 0.25])"
    assert str(add) == "([-0.5, 1.25], [-0.5, 2], [-0.5, 0.25])"
    assert str(sub) == "([-1.5, 0.25], [-1.5, 1], [-0.5, 0.25])"
    assert str(mul) == "([0, 0.25], [0, 1], [0, 0.25])"        # x * x is never negative


def test_division_by_a_range_holding_zero():
    uv, n, one, q, z, zq = ranges_of(UV, Noise(mapping=1), Color(red=1, green=1, blue=1),
                                     Blender(type=BlendType.DIVIDE, data_a=3, data_b=2),
                                     Color(red=0, green=0, blue=0),
                                     Blender(type=BlendType.DIVIDE, data_a=5, data_b=2))
    assert q.channels[0] == Interval(-INF, INF, False)       # 1 / [0, 1]: 1/-0 is -inf
    assert zq.channels[0] == Interval(0.0, 0.0, True)        # 0 / [0, 1]: 0, or 0/0
    a, b, d = ranges_of(Color(red=2, green=2, blue=2), Color(red=4, green=-1, blue=0.5),
                        Blender(type=BlendType.DIVIDE, data_a=1, data_b=2))
    assert str(d) == "(0.5, -2, 4)"


def test_ieee_special_values_are_tracked():
    inf, ninf, s, m, zero = ranges_of(Color(red=INF, green=INF, blue=INF), Color(red=-INF, green=0, blue=1),
                                      Blender(type=BlendType.ADD, data_a=1, data_b=2),
                                      Blender(type=BlendType.MULTIPLY, data_a=1, data_b=2),
                                      Color(red=0, green=0, blue=0))
    assert str(s) == "(nan, inf, inf)"                       # inf + -inf
    assert str(m) == "(-inf, nan, inf)"                      # inf * 0
    uv, n, big, p = ranges_of(UV, Noise(mapping=1), Color(red=INF, green=1, blue=1),
                              Blender(type=BlendType.MULTIPLY, data_a=2, data_b=3))
    assert p.channels[0] == Interval(INF, INF, True)         # [0, 1] * inf: inf, or NaN (0 * inf)


def test_ramp_is_the_hull_of_the_colours_it_reaches():
    pts = (RampPoint(0, 0, 0, 0), RampPoint(0.5, 1, 0.25, 0.5), RampPoint(1, 0.5, 1, 0.75))
    uv, n, lin, sq = ranges_of(UV, Noise(mapping=1), Ramp(type=RampType.LINEAR, mapping=2, points=pts),
                               Ramp(type=RampType.SQUARE, mapping=2, points=pts))
    assert str(lin) == "([0, 1], [0, 1], [0, 0.75])"
    assert lin.channels[0] == Interval(0.0, 1.0) and sq.channels[2] == Interval(0.0, 0.75)
    # an input in [0.5, 1] reaches only the last two points
    *_, shifted, r = ranges_of(UV, Noise(mapping=1), Color(red=0.5, green=0.5, blue=0.5),
                               Blender(type=BlendType.MULTIPLY, data_a=2, data_b=3),
                               Blender(type=BlendType.ADD, data_a=4, data_b=3),
                               Ramp(type=RampType.SQUARE, mapping=5, points=pts))
    assert shifted.channels[0] == Interval(0.5, 1.0)
    assert r.channels[0] == Interval(0.5, 1.0) and r.channels[1] == Interval(0.25, 1.0)


def test_a_ramp_is_bounded_as_float32_holds_its_points():
    """Found by test_every_value_lies_within_its_range: float64 and float32
    read a ramp's points apart.  1e308 and -3.4028235677973366e38 are finite
    in float64 and opposite infinities in float32, mixed there into NaN; a
    position of 4e-286 is 0 in float32, on the point before it, so an input of
    0 takes that point's colour there and the one before's in float64."""
    big = (RampPoint(0.0, 0.0, 0.0, 1e308), RampPoint(1.0, 0.0, 0.0, -3.4028235677973366e38))
    uv, r = ranges_of(UV, Ramp(type=RampType.LINEAR, mapping=1, points=big))
    assert r.channels[2].may_nan
    tiny = (RampPoint(-1.0, 0, 0, 0), RampPoint(0.0, 0, 0, 0), RampPoint(4.1963342344981995e-286, 0, 0, 2.0),
            RampPoint(6.0, 0, 0, 0))
    for kind in RampType:
        zero, r = ranges_of(Color(red=0.0, green=0.0, blue=0.0), Ramp(type=kind, mapping=1, points=tiny))
        assert r.channels[2].hi >= 2.0, kind
    pts = tiny[:2] + (RampPoint(4.1963342344981995e-286, 0, 0, math.inf),) + tiny[3:]
    zero, r = ranges_of(Color(red=0.0, green=0.0, blue=0.0), Ramp(type=RampType.SQUARE, mapping=1, points=pts))
    assert r.channels[2].hi == math.inf


def test_a_fade_of_two_colours_stays_between_them():
    uv, n, a, b, f = ranges_of(UV, Noise(mapping=1), Color(red=0, green=0.2, blue=1),
                               Color(red=1, green=0.7, blue=1), Blender(type=BlendType.FADE, data_a=3, data_b=4,
                                                                         control=2))
    assert f.channels[0] == Interval(0.0, 1.0) and f.channels[2] == Interval(1.0, 1.0)
    assert f.channels[1].lo == pytest.approx(0.2) and f.channels[1].hi == pytest.approx(0.7)


def test_light_from_the_context():
    lit, = ranges_of(Light(type=LightType.DIRECT_AND_AMBIENT))
    assert lit == Range.of(Interval(0.2, 1.0))               # the default scene: 0.8 direct, 0.2 ambient
    ctx = BakeContext(lights=(LightSource(color=(2.0, 1.0, 0.0)),) * 2, environment=Environment("uniform", color=(0, 0, 0)))
    lit, = ranges_of(Light(type=LightType.DIRECT), context=ctx)
    assert str(lit) == "([0, 4], [0, 2], 0)"
    none, = ranges_of(Light(type=LightType.DIRECT), context=BakeContext(lights=()))
    assert str(none) == "0"


def test_layers_declared_by_the_scene():
    g = Geometry(layer_r="temp", layer_g="map_u", layer_b="")
    r, = ranges_of(g)
    assert r.channels[0] == Interval(-INF, INF, True) and r.channels[1] == Interval(0.0, 1.0)
    ctx = BakeContext(layer_ranges={"temp": ((0.0, 100.0),) * 3, "map_u": ((-2.0, 0.5),) * 3})
    r, = ranges_of(g, context=ctx)
    assert r.channels[0] == Interval(0.0, 100.0) and r.channels[1] == Interval(-2.0, 1.0)


def test_animation_is_unbounded_unless_declared():
    a, = ranges_of(Animation(label="pulse"))
    assert a == UNBOUNDED
    a, = ranges_of(Animation(label="pulse"), context=BakeContext(animations={"pulse": (0.5, 1, 2)}))
    assert str(a) == "(0.5, 1, 2)"


def test_alternative_either_path_without_a_context():
    x, y, alt = ranges_of(Color(red=0, green=0, blue=0), Color(red=1, green=1, blue=1), Alternative(alt_a=1, alt_b=2))
    assert str(alt) == "[0, 1]"
    _, _, alt = ranges_of(Color(red=0, green=0, blue=0), Color(red=1, green=1, blue=1), Alternative(alt_a=1, alt_b=2),
                          context=BakeContext(alternative="b"))
    assert str(alt) == "1"


def test_texture_of_a_bound_image():
    img = Image("<t>", np.array([[[0.25, 0.0, 2.0], [0.5, 1.0, 3.0]]], dtype=np.float32), ("R", "G", "B"))
    ctx = BakeContext(bitmaps={4: img})
    _, t, unbound = ranges_of(UV, Texture(bitmap=4, layer_r="color_r", layer_g="color_g", layer_b="", mapping=1),
                              Texture(bitmap=5, layer_r="color_r", mapping=1), context=ctx)
    assert str(t) == "([0.25, 0.5], [0, 1], 0)"
    assert unbound.channels[0] == Interval(-INF, INF, True)


def test_partial_graphs_dangling_links_and_cycles():
    frags = {1: UV, 2: Noise(mapping=1), 3: Blender(type=BlendType.ADD, data_a=2, data_b=99)}
    assert range_of(frags, 2) == Range.of(Interval(0.0, 1.0))
    assert range_of(frags, 3) == UNBOUNDED                   # %99 does not exist (yet)
    assert range_of(frags, 42) == UNBOUNDED
    cyc = {1: Blender(type=BlendType.ADD, data_a=2), 2: Clamp(data=1), 3: Color(red=1, green=1, blue=1)}
    r = value_ranges(cyc)
    assert r[1] == r[2] == UNBOUNDED and str(r[3]) == "1"


def test_matrix_rows():
    _, m = ranges_of(UV, Matrix(matrix=(2, 1, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1), data=1))
    assert str(m) == "([0, 3], [-1, 0], 0)"


def test_view_faces_the_viewer():
    from matc.ir.fragments import View
    v, = ranges_of(View())
    assert str(v) == "([-1, 1], [-1, 1], [0, 1])"
    # a bake looking at the plane from behind its normal sees view.z down to n . v
    v, = ranges_of(View(), context=BakeContext(view=(0.0, 0.6, -0.8)))
    assert v.channels[2].lo == pytest.approx(-0.8)


def test_an_analysis_kept_across_a_growing_graph_agrees_with_a_fresh_one():
    from matc.passes.ranges import RangeAnalysis
    analysis = RangeAnalysis()
    frags = {1: UV, 2: Color(red=0.5, green=0.25, blue=2)}
    asked = []
    for i in range(3, 400):         # the lowering: add a fragment, ask about it
        frags[i] = (Blender(type=BlendType.MULTIPLY, data_a=i - 1, data_b=2) if i % 3
                    else Clamp(min=True, red=1, green=1, blue=1, data=i - 1))
        asked.append(analysis.range_of(frags, i))
    fresh = value_ranges(frags)
    assert asked == [fresh[i] for i in range(3, 400)]
    # another fragment under an id already asked about is computed again
    frags[2] = Color(red=1, green=1, blue=1)
    assert analysis.range_of(frags, 2) == Range.of(Interval(1.0, 1.0))


def test_analyses_in_the_default_context_share_what_they_computed(monkeypatch):
    # a file's materials compute the same fragments over and over: the second
    # material's analysis computes nothing the first did, and agrees with it
    import matc.passes.ranges as R
    R._SHARED.clear()
    frags = {1: UV, 2: Color(red=0.5, green=0.25, blue=2), 3: Blender(type=BlendType.MULTIPLY, data_a=1, data_b=2)}
    first = value_ranges(frags)
    computed = []
    real = R._fragment_range
    monkeypatch.setattr(R, "_fragment_range", lambda *a, **k: computed.append(a[1]) or real(*a, **k))
    moved = {10 + i: f for i, f in frags.items()}
    moved[13] = Blender(type=BlendType.MULTIPLY, data_a=11, data_b=12)
    assert value_ranges(moved) == {10 + i: r for i, r in first.items()}
    assert computed == []
    # a scene's analysis computes its own: its light is not the default one
    lit = BakeContext(lights=(LightSource(color=(2.0, 2.0, 2.0)),))
    value_ranges(moved, lit)
    assert computed == [11, 12, 13]
    # the memory is bounded: past the most kept, what was kept is dropped
    monkeypatch.setattr(R, "_SHARED_MOST", 2)
    other = {1: Color(red=0.125, green=0.25, blue=2), 2: Color(red=3, green=3, blue=3),
             3: Blender(type=BlendType.ADD, data_a=1, data_b=2)}
    assert value_ranges(other)[3] == Range.of(Interval(3.125, 3.125), Interval(3.25, 3.25), Interval(5.0, 5.0))
    assert len(R._SHARED) <= 2


def _write_image(path, pixels):
    import OpenImageIO as oiio
    h, w, c = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(w, h, c, "float"))
    out.write_image(pixels.astype(np.float32))
    out.close()


def test_an_image_environment_and_a_bitmap_file(tmp_path):
    from matc.ir.fragments import Reflection
    rng = np.random.default_rng(1)
    px = rng.uniform(0.5, 4.0, (4, 8, 3)).astype(np.float32)
    env = tmp_path / "env.exr"
    _write_image(env, px)
    ctx = BakeContext(environment=Environment("image", file=str(env)), bitmaps={3: str(env)})
    frags = {1: Reflection(normal_falloff=0.0), 2: Reflection(normal_falloff=0.5),
             3: Light(type=LightType.AMBIENT), 4: UV,
             5: Texture(bitmap=3, layer_r="R", layer_g="G", layer_b="B", mapping=4)}
    r = value_ranges(frags, ctx)
    lo, hi = px.reshape(-1, 3).min(axis=0), px.reshape(-1, 3).max(axis=0)
    for fid in (1, 5):                  # looked up in the image: within its texels
        for ch in range(3):
            iv = r[fid].channels[ch]
            assert not iv.may_nan and iv.lo == pytest.approx(lo[ch]) and iv.hi == pytest.approx(hi[ch])
    # ambient light, and a blurred reflection's share of it, is the image's
    # irradiance polynomial (nine coefficients): bounded, never NaN
    assert all(r[fid].bounded and not r[fid].may_nan for fid in (2, 3))
    m = Material("m", frags)
    points = surface_points(7)
    for fid in (1, 2, 3, 5):
        assert_within(evaluate(probe(m, fid), "probe", points=points, context=ctx, dtype=np.float64),
                      r[fid], f"%{fid}")


def test_unbounded_origins_name_what_to_bound():
    from matc.passes.ranges import RangeAnalysis
    frags = {1: UV, 2: Geometry(layer_r="temp", layer_g="temp", layer_b="temp"), 3: Animation(label="t"),
             4: Blender(type=BlendType.ADD, data_a=2, data_b=1), 5: Blender(type=BlendType.MULTIPLY, data_a=4, data_b=3),
             6: Noise(mapping=1), 7: Blender(type=BlendType.DIVIDE, data_a=1, data_b=6),
             8: Blender(type=BlendType.ADD, data_a=5, data_b=7), 9: Clamp(min=True, red=1, green=1, blue=1, data=6)}
    a = RangeAnalysis()
    assert a.unbounded_origins(frags, 8) == [2, 3, 7]     # the layer, the animation, the division
    assert a.unbounded_origins(frags, 9) == []
    assert a.unbounded_origins(frags, 42) == []


def test_a_context_the_evaluator_refuses_gives_unbounded_not_an_exception():
    r, = ranges_of(Light(type=LightType.DIRECT), context=BakeContext(lights=(LightSource(vector=(0, 0, 0)),)))
    assert r == UNBOUNDED


def test_the_cosine_of_unit_vectors_stays_in_minus_one_one():
    from matc.ir.fragments import Volume
    from matc.ir.context import normalize
    ctx = BakeContext(lights=(LightSource("directional", normalize((-0.5, 0.6, 0.65)), (0.8, 0.8, 0.8)),))
    lit, vol = ranges_of(Light(type=LightType.DIRECT_AND_AMBIENT), Volume(col_r=0.5), context=ctx)
    # a box of normals would give 0.8 * 1.75 + 0.2: the normal and the light are unit vectors
    assert lit.channels[0].lo == 0.2 and lit.channels[0].hi == pytest.approx(1.0, abs=1e-5)
    assert vol.channels[0].hi == pytest.approx(0.8, abs=1e-5)


def test_a_sky_is_seen_between_its_ground_and_zenith():
    from matc.ir.fragments import Reflection, Transparency
    ctx = BakeContext(environment=Environment("sky", zenith=(0.6, 0.7, 0.9), ground=(0.2, 0.18, 0.15)))
    refl, trans = ranges_of(Reflection(), Transparency(refraction_index=1.5), context=ctx)
    for r in (refl, trans):
        assert r.channels[2].lo == pytest.approx(0.15, abs=1e-5) and r.channels[2].hi == pytest.approx(0.9, abs=1e-5)


def _ramp_sum_leaves_by_walk(frag, fragments):
    """ramp_sum_leaves as first written: the whole add tree walked, no look
    at the inputs first (the specification its shortcut must agree with)."""
    from matc.semantics.arithmetic import is_sum
    if not is_sum(frag):
        return None
    leaves, stack, seen = [], [frag], 0
    while stack:
        f = stack.pop()
        seen += 1
        if seen > 128:
            return None
        if is_sum(f):
            kids = [fragments.get(r) if r is not None else None for r in (f.data_a, f.data_b)]
            if any(k is None or k is f for k in kids):
                return None
            stack.extend(kids)
        elif isinstance(f, Ramp) and f.type == RampType.LINEAR and f.points and 0 <= int(f.channel) < 3:
            leaves.append(f)
        else:
            return None
    return tuple(leaves) if len(leaves) > 1 and len({r.mapping for r in leaves}) == 1 else None


def _summed_ramp_sources():
    from pathlib import Path
    stdlib = Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials"
    yield from ((p.read_text(), str(p)) for p in sorted(stdlib.glob("*.mat")))
    head = 'material m {\n    u = geometry("map_u", "map_u", "map_u")\n'
    for expr in ("sin(u * 6)", "sin(u * 6) + u", "u + sin(u * 6) * 2", "sin(u) + sin(u)", "exp(sin(u * 6))",
                 "sin(u * 6) + cos(u * 6)", "a + b + c"):
        yield head + f"    a = sin(u)\n    b = a * 2\n    c = a\n    x = {expr}\n    output color(x)\n}}\n", "t.mat"


def test_summed_ramps_are_found_as_the_whole_walk_finds_them():
    from matc.frontend.loader import load_source
    from matc.passes.ranges import ramp_sum_leaves
    found = 0
    for text, path in _summed_ramp_sources():
        for m in load_source(text, path).materials:
            for f in m.fragments.values():
                want = _ramp_sum_leaves_by_walk(f, m.fragments)
                assert ramp_sum_leaves(f, m.fragments) == want
                found += want is not None
    assert found > 5        # the sums of a built-in's ramps were among them


@given(materials(max_fragments=12, floats=FLOATS, names=NAMES))
@SETTINGS
@pytest.mark.slow           # 2.5 s alone
def test_summed_ramps_of_random_graphs_are_found_as_the_whole_walk_finds_them(material):
    from matc.passes.ranges import ramp_sum_leaves
    for f in material.fragments.values():
        try:
            want = _ramp_sum_leaves_by_walk(f, material.fragments)
        except (TypeError, ValueError):     # a channel that is no number: the walk raises, the look may not
            continue
        assert ramp_sum_leaves(f, material.fragments) == want


def test_memo_keys_never_meet_another_ranges_number(monkeypatch):
    # memo keys name an input's range by a number (ranges._number); a table
    # of numbers emptied (full, in a long server) while _SHARED keeps keys
    # made before must never let an old number name another range
    import matc.passes.ranges as R

    def squared(c):         # x * x of one input: the key holds its number twice
        return value_ranges({1: Color(red=c, green=c, blue=c), 2: Blender(type=BlendType.MULTIPLY, data_a=1,
                                                                          data_b=1)})[2]
    R._SHARED.clear()
    assert squared(0.5) == Range.of(Interval(0.25, 0.25))
    R._NUMBERS.clear()
    R._NUMBERS[UNBOUNDED.channels] = R._UNBOUNDED_NUMBER
    assert squared(3.0) == Range.of(Interval(9.0, 9.0))
    assert squared(0.5) == Range.of(Interval(0.25, 0.25))
    # and the table stays bounded
    monkeypatch.setattr(R, "_SHARED_MOST", 3)
    for c in (1.0, 2.0, 4.0, 8.0, 16.0):
        assert squared(c) == Range.of(Interval(c * c, c * c))
    assert len(R._NUMBERS) <= 3 and R._NUMBERS[UNBOUNDED.channels] == 0
