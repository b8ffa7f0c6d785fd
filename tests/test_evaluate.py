"""The evaluator: every fragment type's documented value, only what is needed,
and the float64 path agreeing bit for bit with the constant folder."""
import math
import struct
import warnings

import numpy as np
import pytest

from matc.ir import fragments as ir
from matc.ir.context import BakeContext, Environment, LightSource
from matc.diagnostics import MatcError
from matc.engines.evaluate import check_context, evaluate, needed, output_root, plane_points
from matc.frontend.loader import load_source
from matc.ir.fragments import (Alternative, Blender, BlendType, Color, Geometry, Material, Output, Ramp, RampChannel,
                     RampPoint, RampType, Texture)
from matc.passes import run_pipeline
from matc.semantics.ramp import ramp as ramp_rule
from matc.semantics.xp import SCALAR

F32, F64 = np.float32, np.float64


def mat(src):
    r = load_source(src, "t.mat")
    assert not [d for d in r.diagnostics if d.level >= 2], r.diagnostics
    return r.materials[0]


def value(src, dtype=F64, context=None, output="color", side="front", n=1):
    m = mat(src)
    pts = plane_points(n, 1, context=context, dtype=dtype, side=side)
    return evaluate(m, output, side, points=pts, context=context, dtype=dtype)


def bits(x):
    x = float(x)
    return -1 if x != x else struct.unpack("<q", struct.pack("<d", x))[0]


# --------------------------------------------------------------------------- API


def test_shape_dtype_and_points():
    for dt in (F32, F64):
        v = value("material m { output color(geometry(\"map_u\", \"map_v\", \"\")) }", dt, n=4)
        assert v.shape == (4, 3) and v.dtype == np.dtype(dt)
        assert np.array_equal(v[:, 0], (np.arange(4) + 0.5).astype(dt) / dt(4)) or \
            np.allclose(v[:, 0], (np.arange(4) + 0.5) / 4)
        assert np.all(v[:, 1] == dt(0.5)) and np.all(v[:, 2] == 0)


def test_points_may_be_n_by_3_arrays_and_layers():
    m = mat('material m { output color(view() + geometry("temp", "", "")) }')
    pts = {"u": np.zeros(2), "v": np.zeros(2), "view": np.array([[1.0, 2, 3], [4, 5, 6]]),
           "layer:temp": np.array([10.0, 20.0])}
    v = evaluate(m, points=pts, context=BakeContext(), dtype=F64)
    assert v.tolist() == [[11, 2, 3], [24, 5, 6]]


def test_missing_output_or_side_is_e701():
    m = mat("material m { output color(front: rgb(1, 1, 1)) }")
    pts = plane_points(1, 1)
    with pytest.raises(MatcError) as e:
        evaluate(m, "displacement", points=pts)
    assert e.value.diagnostics[0].code == "E701" and "has: color" in e.value.diagnostics[0].message
    with pytest.raises(MatcError) as e:
        evaluate(m, "color", "back", points=pts)
    assert e.value.diagnostics[0].code == "E701" and "no back side" in e.value.diagnostics[0].message


def test_last_output_with_a_label_wins():
    m = Material("m", {1: Color(1.0, 1.0, 1.0), 2: Color(2.0, 2.0, 2.0),
                       3: Output("color", 1), 4: Output("color", 2)})
    assert evaluate(m, points=plane_points(1, 1), dtype=F64)[0, 0] == 2.0


# --------------------------------------------------------------------------- float64 == the folder

SPECIALS = (math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, -5e-324, 1e308, -1e308, 1.7976931348623157e308,
            2.2250738585072014e-308, 1.0, -1.0, 0.5, 2.0, 1 / 3, 0.1, 3.0e38, 1e-40)


def _constant_graphs(seed, count):
    rng = np.random.default_rng(seed)
    pick = lambda: float(SPECIALS[rng.integers(len(SPECIALS))])
    for _ in range(count):
        frags = {}
        for i in range(1, 4):
            frags[i] = Color(pick(), pick(), pick())
        nid = 4
        for _ in range(6):
            a, b, c = (int(rng.integers(1, nid)) for _ in range(3))
            kind = rng.integers(4)
            if kind == 0:
                frags[nid] = Blender(BlendType(int(rng.integers(5))), a, b, c)
            elif kind == 1:
                frags[nid] = ir.Clamp(bool(rng.integers(2)), pick(), pick(), pick(), a)
            elif kind == 2:
                frags[nid] = ir.Matrix(tuple(pick() if rng.random() < 0.5 else 0.0 for _ in range(16)), a)
            else:
                pos = sorted({pick() for _ in range(int(rng.integers(1, 4)))} - {math.nan})
                pts = tuple(RampPoint(p, pick(), pick(), pick()) for p in pos or [0.0])
                frags[nid] = Ramp(RampType(int(rng.integers(3))), RampChannel(int(rng.integers(3))), a, pts)
            nid += 1
        frags[nid] = Output("color", nid - 1)
        yield Material("m", frags)


def test_float64_path_is_the_folders_value_bit_for_bit():
    checked = 0
    for m in _constant_graphs(1, 300):
        folded, diags = run_pipeline(m)
        if any(d.level >= 2 for d in diags):
            continue
        out = next(o for _, o in folded.outputs())
        folded_value = folded.fragments[out.front]
        assert isinstance(folded_value, Color)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got = evaluate(m, points=plane_points(1, 1, dtype=F64), dtype=F64)[0]
        assert [bits(x) for x in got] == [bits(x) for x in folded_value.rgb]
        checked += 1
    assert checked > 150


def test_ramp_arrays_match_the_scalar_rule_bit_for_bit():
    vs = np.array(SPECIALS + (0.25, 0.75, 0.4999, 0.5001, -0.5, 1.5, 0.3333), dtype=F64)
    ramps = [
        (0.0, 0.5, 1.0), (0.0, 0.5, 0.5, 1.0),   # coincident positions: an empty segment
        (0.5, 0.5), (-math.inf, 0.0, math.inf), (1.0,), (0.0, 2.0, 1.0, 3.0),   # unordered (decoded data)
        (-1e308, 1e308),
    ]
    for positions in ramps:
        for rtype in RampType:
            pts = tuple(RampPoint(p, 0.1 * i, 1.0 - 0.3 * i, (-1) ** i * 7.0) for i, p in enumerate(positions))
            r = Ramp(rtype, RampChannel.GREEN, 1, pts)
            m = Material("m", {1: Geometry("", "x", ""), 2: r, 3: Output("color", 2)})
            pts_ = {"u": np.zeros(len(vs)), "v": np.zeros(len(vs)), "layer:x": vs}
            got = evaluate(m, points=pts_, context=BakeContext(), dtype=F64)
            for k, v in enumerate(vs):
                want = ramp_rule(SCALAR, r, (0.0, float(v), 0.0))
                assert [bits(x) for x in got[k]] == [bits(x) for x in want], (positions, rtype, v)


def test_ramp_documented_cases():
    src = '''material m { g = geometry("", "x", "")
      r = ramp(g, channel: green, type: %s) { 0: rgb(0, 0, 0)  1: rgb(1, 2, 4) }
      output color(r) }'''
    xs = np.array([np.nan, -5.0, 0.0, 0.25, 0.5, 0.75, 1.0, 9.0])
    pts = {"u": np.zeros(8), "v": np.zeros(8), "layer:x": xs}
    lin = evaluate(mat(src % "linear"), points=pts, dtype=F64)[:, 2]
    sq = evaluate(mat(src % "square"), points=pts, dtype=F64)[:, 2]
    sm = evaluate(mat(src % "smooth"), points=pts, dtype=F64)[:, 2]
    assert np.isnan(lin[0]) and np.isnan(sq[0]) and np.isnan(sm[0])           # NaN in, NaN out
    assert lin[1:].tolist() == [0, 0, 1, 2, 3, 4, 4]                          # ends hold
    assert sq[1:].tolist() == [0, 0, 0, 0, 4, 4, 4]                          # closest; ties to the lower
    assert sm[1:].tolist() == [0, 0, 4 * 0.15625, 2, 4 * 0.84375, 4, 4]      # 3t^2 - 2t^3


# --------------------------------------------------------------------------- extremes


@pytest.mark.parametrize("dtype", [F32, F64])
def test_division_and_limits_without_warnings(dtype):
    tiny = 1e-45 if dtype is F32 else 5e-324
    big = 3e38 if dtype is F32 else 1.7e308
    src = f'''material m {{ g = geometry("a", "b", "c")
      output color(g / rgb(0, -0.0, {tiny!r}))
      output displacement(g * {big!r} * 10) }}'''
    m = mat(src)
    ctx = BakeContext(layers={"a": (1.0,), "b": (1.0,), "c": (1.0,)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = evaluate(m, points=plane_points(1, 1, dtype=dtype), context=ctx, dtype=dtype)[0]
        d = evaluate(m, "displacement", points=plane_points(1, 1, dtype=dtype), context=ctx, dtype=dtype)[0]
    assert v.tolist() == [math.inf, -math.inf, math.inf]
    assert d.tolist() == [math.inf] * 3
    ctx0 = BakeContext(layers={"a": (0.0,), "b": (math.nan,), "c": (-math.inf,)})
    v = evaluate(m, points=plane_points(1, 1, dtype=dtype), context=ctx0, dtype=dtype)[0]
    assert np.isnan(v[0]) and np.isnan(v[1]) and v[2] == -math.inf            # 0/0, NaN/x, -inf/tiny


def test_float32_path_stays_float32():
    v = value("material m { output color(rgb(0.1, 0.2, 0.3) + rgb(0.2, 0.2, 0.2)) }", F32)
    assert v[0, 0] == np.float32(0.1) + np.float32(0.2)      # not float64 0.1 + 0.2 rounded
    assert v[0, 0] != np.float32(0.1 + 0.2) or np.float32(0.1) + np.float32(0.2) == np.float32(0.1 + 0.2)
    big = value("material m { output color(rgb(1e300, 1e-300, 1)) }", F32)
    assert big[0].tolist() == [math.inf, 0.0, 1.0]


def test_fade_selects_exactly_and_clamp_orders_signed_zeros():
    v = value("material m { output color(fade(rgb(inf, nan, 1), rgb(2, 2, 2), rgb(0, 0, 0.5))) }")[0]
    assert v.tolist() == [2.0, 2.0, 1.5]
    m = value("material m { output color(min(rgb(0, -0.0, nan), rgb(-0.0, 0, 1))) }")[0]
    assert [math.copysign(1, x) for x in m[:2]] == [-1, -1] and np.isnan(m[2])
    mx = value("material m { output color(max(rgb(0, -0.0, -0.0), rgb(-0.0, 0, -0.0))) }")[0]
    assert [math.copysign(1, x) for x in mx] == [1, 1, -1]


def test_deep_graph_does_not_hit_the_recursion_limit():
    frags = {0: Geometry("map_u", "", "")}
    for i in range(1, 6000):
        frags[i] = Blender(BlendType.ADD, i - 1, 0)
    frags[6000] = Output("color", 5999)
    v = evaluate(Material("m", frags), points=plane_points(2, 1, dtype=F64), dtype=F64)
    assert v[:, 0].tolist() == [0.25 * 6000, 0.75 * 6000]


# --------------------------------------------------------------------------- only what is needed


def test_only_the_needed_fragments_are_evaluated():
    src = '''material m {
      t = texture(7, geometry("map_u", "map_v"))
      a = alternative(rgb(1, 2, 3), t)
      output color(a + (rgb(1, 1, 1) * geometry("nosuch")))
    }'''
    m = mat(src)
    # the multiply needs both inputs, so a missing layer fails; path B is not needed
    with pytest.raises(MatcError) as e:
        evaluate(m, points=plane_points(1, 1))
    assert e.value.diagnostics[0].code == "E700" and "nosuch" in e.value.diagnostics[0].message
    ok = BakeContext(layers={"map_u": "u", "map_v": "v", "nosuch": (0.5,)})
    assert evaluate(m, points=plane_points(1, 1), context=ok, dtype=F64)[0].tolist() == [1.5, 2.0, 3.0]
    root = output_root(m, "color", "front")
    kinds = {type(m.fragments[i]).__name__ for i in needed(m, root, ok)}
    assert "Texture" not in kinds                     # path B is never evaluated
    assert check_context(m, "color", "front", ok) == []
    assert [d.code for d in check_context(m, "color", "front", ok.replace(alternative="b"))] == ["E700"]


def test_non_fade_blender_does_not_evaluate_its_control():
    m = Material("m", {1: Color(1.0, 1.0, 1.0), 2: Texture(bitmap=9, mapping=1),
                       3: Blender(BlendType.ADD, 1, 1, 2), 4: Output("color", 3)})
    assert evaluate(m, points=plane_points(1, 1), dtype=F64)[0].tolist() == [2, 2, 2]


# --------------------------------------------------------------------------- surface fragments


def test_default_light_head_on():
    for kind, want in (("direct", 0.8), ("ambient", 0.2), ("direct_and_ambient", 1.0), ("back_direct", 0.0),
                       ("back_ambient", 0.2), ("back_direct_and_ambient", 0.2)):
        v = value(f"material m {{ output color(light({kind})) }}")[0]
        assert np.allclose(v, want), kind
    # seen from behind, the default light falls on the back of the plane
    v = value("material m { output color(back: light(back_direct)) }", side="back")[0]
    assert np.allclose(v, 0.8)
    v = value("material m { output color(back: light(direct)) }", side="back")[0]
    assert np.allclose(v, 0.0)


def test_normal_falloff_and_oblique_light():
    ctx = BakeContext(lights=(LightSource("directional", (0.0, 0.6, 0.8), (1.0, 1.0, 1.0)),))
    flat = value("material m { output color(light(direct)) }", context=ctx)[0, 0]
    rough = value("material m { output color(light(direct, falloff: 1)) }", context=ctx)[0, 0]
    half = value("material m { output color(light(direct, falloff: 0.5)) }", context=ctx)[0, 0]
    assert math.isclose(flat, 0.8) and math.isclose(rough, (1 + 0.8) / 4)
    assert math.isclose(half, 0.5 * 0.8 + 0.5 * 0.45)
    below = BakeContext(lights=(LightSource("directional", (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)),))
    assert value("material m { output color(light(direct)) }", context=below)[0, 0] == 0.0
    assert value("material m { output color(light(back_direct)) }", context=below)[0, 0] == 1.0


def test_point_light_falls_off_with_distance_squared():
    ctx = BakeContext(lights=(LightSource("point", (0.5, 0.5, 2.0), (1.0, 1.0, 1.0)),))
    m = mat("material m { output color(light(direct)) }")
    pts = plane_points(1, 1, context=ctx, dtype=F64)   # the one pixel is at (0.5, 0.5, 0)
    assert math.isclose(evaluate(m, points=pts, context=ctx, dtype=F64)[0, 0], 1 / 4)
    inside = BakeContext(lights=(LightSource("point", (0.5, 0.5, 0.0), (1.0, 1.0, 1.0)),))
    assert evaluate(m, points=pts, context=inside, dtype=F64)[0, 0] == 0.0   # no direction, no light


def test_reflection_transparency_and_sky():
    sky = BakeContext(environment=Environment("sky", zenith=(1.0, 1.0, 1.0), ground=(0.0, 0.0, 0.0)))
    assert value("material m { output color(reflection()) }", context=sky)[0].tolist() == [1, 1, 1]
    assert value("material m { output color(transparency()) }", context=sky)[0].tolist() == [0, 0, 0]
    # head-on, refraction does not bend the ray whatever the index
    assert value("material m { output color(transparency(ior: 1.5)) }", context=sky)[0].tolist() == [0, 0, 0]
    # a rough mirror sees the irradiance: (1 + 2/3 * (1 - 1/2)) / 2 of the zenith
    v = value("material m { output color(reflection(1)) }", context=sky)[0, 0]
    assert math.isclose(v, (1 + (2 / 3) * 0.5) / 2)
    amb = value("material m { output color(light(ambient)) }", context=sky)[0, 0]
    assert math.isclose(amb, (1 + 2 / 3) / 2)
    oblique = sky.replace(view=(0.6, 0.0, 0.8))
    r = value("material m { output color(reflection()) }", context=oblique)[0, 0]
    assert math.isclose(r, (1 + 0.8) / 2)           # reflected ray (-0.6, 0, 0.8)


def test_volume_is_wrap_lighting():
    ctx = BakeContext(lights=(LightSource("directional", (1.0, 0.0, 0.0), (1.0, 1.0, 1.0)),))
    v = value("material m { output color(volume(0.3, rgb(0, 1, -1))) }", context=ctx)[0]
    assert v.tolist() == [0.0, 0.5, 0.0]


def test_view_is_the_eye_space_normal():
    assert value("material m { output color(view()) }")[0].tolist() == [0, 0, 1]
    assert value("material m { output color(back: view()) }", side="back")[0].tolist() == [0, 0, 1]
    tilted = BakeContext(normal=(1.0, 0.0, 1.0))
    v = value("material m { output color(view()) }", context=tilted)[0]
    assert np.allclose(v, [math.sqrt(0.5), 0, math.sqrt(0.5)])


def test_geometry_layers_scalar_and_xyz():
    v = value('material m { output color(geometry("vertex", "vertex", "vertex")) }', n=2)
    assert np.allclose(v, [[0.25, 0.5, 0], [0.75, 0.5, 0]])
    v = value('material m { output color(geometry("map_v", "", "map_u")) }', n=2)
    assert np.allclose(v, [[0.5, 0, 0.25], [0.5, 0, 0.75]])
    m = mat('material m { output color(geometry("color_r")) }')
    diags = check_context(m, "color", "front", BakeContext())
    assert [d.code for d in diags] == ["E700"] and "--layer color_r=" in diags[0].message


def test_animation_reads_the_context_time():
    assert value('material m { output color(animation("pulse")) }')[0].tolist() == [0, 0, 0]
    ctx = BakeContext(time=2.5, animations={"glow": (1.0, 2.0, 3.0)})
    assert value('material m { output color(animation("pulse")) }', context=ctx)[0].tolist() == [2.5] * 3
    assert value('material m { output color(animation("glow")) }', context=ctx)[0].tolist() == [1, 2, 3]


def test_alternative_choice_and_fallback():
    src = "material m { output color(alternative(rgb(1, 1, 1), rgb(2, 2, 2))) }"
    assert value(src)[0, 0] == 1.0
    assert value(src, context=BakeContext(alternative="b"))[0, 0] == 2.0
    m = Material("m", {1: Color(3.0, 3.0, 3.0), 2: Alternative(None, 1), 3: Output("color", 2)})
    assert evaluate(m, points=plane_points(1, 1), dtype=F64)[0, 0] == 3.0   # A unlinked: B


def test_noise_fragment_is_grey_and_in_range():
    v = value('material m { output color(noise(perlin, geometry("map_u", "map_v") * 37.3)) }', F32, n=500)
    assert np.all(v[:, 0] == v[:, 1]) and np.all(v[:, 1] == v[:, 2])
    assert v.min() >= 0 and v.max() <= 1 and v.std() > 0.05
    s = value('material m { output color(noise(point_signed, geometry("map_u") * 1e7)) }', F32, n=64)
    assert s.min() >= -1 and s.max() <= 1


def test_transparency_total_internal_reflection_takes_the_mirror():
    sky = BakeContext(environment=Environment("sky", zenith=(1.0, 1.0, 1.0), ground=(0.0, 0.0, 0.0)),
                      view=(0.8, 0.0, 0.6))
    # leaving a denser medium (ior 0.5) at 53 degrees: sin > ior, no refraction, the mirror sees the sky
    v = value("material m { output color(transparency(ior: 0.5)) }", context=sky)[0, 0]
    r = value("material m { output color(reflection()) }", context=sky)[0, 0]
    assert v == r and math.isclose(v, 0.8)
    # ior 1.5 bends the ray towards -N: it sees more ground than the straight ray would
    bent = value("material m { output color(transparency(ior: 1.5)) }", context=sky)[0, 0]
    straight = value("material m { output color(transparency(ior: 1)) }", context=sky)[0, 0]
    assert bent < straight and math.isclose(straight, (1 - 0.6) / 2)
