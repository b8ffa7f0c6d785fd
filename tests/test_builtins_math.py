"""The math built-ins: what each lowers to, that the lowered fragments compute
the function (float64 evaluator) within the error lint reports, and that
the reported error is within the target, for random ranges and targets."""
import math
import re
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from matc.frontend import approximate, fit
from matc.frontend.loader import load_source
from matc.ir import fragments as ir
from matc.ir.fragments import Clamp, Color, Matrix, Ramp
from matc.passes import run_pipeline
from matc.engines.evaluate import evaluate

F64 = np.float64


def lowered(src, approx_error=approximate.DEFAULT_APPROX_ERROR):
    return load_source(src, "t.mat", approx_error=approx_error)


def material(src, **kw):
    r = lowered(src, **kw)
    errors = [d for d in r.diagnostics if d.level >= 2]
    assert not errors, errors
    return r.materials[0], r.diagnostics


def body(expr, pre=""):
    return ('material m {\n    u = geometry("map_u", "map_u", "map_u")\n    uv = geometry("map_u", "map_v", "")\n'
            f'{pre}    x = {expr}\n    output color(x)\n}}\n')


def counts(m):
    live = [f for f in m.fragments.values() if not isinstance(f, ir.Output)]
    out = {}
    for f in live:
        out[type(f).__name__] = out.get(type(f).__name__, 0) + 1
    return out


def at(m, u, v=None):
    u = np.asarray(u, F64)
    pts = {"u": u, "v": np.full_like(u, 0.5) if v is None else np.asarray(v, F64)}
    return evaluate(m, points=pts, dtype=F64)


def reported(diags):
    """The max errors N121 notes report, in source order."""
    return [float(re.search(r"max error ([0-9.e+-]+)", d.message).group(1)) for d in diags if d.code == "N121"]


U = np.concatenate([np.linspace(0.0, 1.0, 4001), np.random.default_rng(1).random(2000)])


# --------------------------------------------------------------------------- exact lowerings


def test_min_max_keep_a_constant_limit_as_one_clamp():
    m, _ = material(body("min(u, 0.25) + max(u, rgb(0.1, 0.2, 0.3))"))
    assert counts(m) == {"Geometry": 2, "Clamp": 2, "Blender": 1}


@pytest.mark.parametrize("func,exact", [("min", np.minimum), ("max", np.maximum)])
def test_min_max_of_two_signals(func, exact):
    m, _ = material(body(f"{func}(u, 1 - u)"))
    c = counts(m)
    assert c["Clamp"] == 1 and c["Blender"] == 3      # 1 - u, a - b, and the sum
    got = at(m, U)
    assert np.array_equal(got[:, 0], exact(U, 1 - U))


def test_abs_is_a_clamp_a_matrix_and_a_blender_and_exact():
    m, _ = material(body("abs(u - 0.5)"))
    frags = [f for f in m.fragments.values() if isinstance(f, (Clamp, Matrix))]
    assert len(frags) == 2
    got = at(m, U)
    assert np.array_equal(got[:, 0], np.abs(U - 0.5))


def test_saturate_and_remap():
    m, _ = material(body("saturate(u * 3 - 1) + remap(u, 0.25, 0.75, 10, 20)"))
    got = at(m, U)
    want = np.clip(U * 3 - 1, 0, 1) + (10 + (U - 0.25) * (20 - 10) / 0.5)
    assert np.allclose(got[:, 0], want, rtol=0, atol=1e-12)


def test_remap_is_per_channel_and_one_matrix():
    m, _ = material(body("remap(uv, rgb(0, 0, 0), rgb(1, 2, 4), 0, 1)"))
    assert counts(m).get("Matrix") == 1
    got = at(m, [0.5], [0.5])
    assert np.allclose(got[0], [0.5, 0.25, 0.0])


def test_step_is_exact_at_and_beside_the_edge():
    m, diags = material(body("step(0.5, u)"))
    ramps = [f for f in m.fragments.values() if isinstance(f, Ramp)]
    assert len(ramps) == 1 and len(ramps[0].points) == 3
    edge = np.array([np.nextafter(0.5, 0), 0.5, np.nextafter(0.5, 1), 0.0, 1.0])
    assert at(m, edge)[:, 0].tolist() == [0.0, 1.0, 1.0, 0.0, 1.0]
    assert not reported(diags)


def test_step_of_a_colour_edge_is_per_channel():
    m, _ = material(body("step(rgb(0.25, 0.5, 0.75), u)"))
    assert counts(m)["Ramp"] == 3
    assert at(m, [0.6])[0].tolist() == [1.0, 1.0, 0.0]


def test_smoothstep_is_glsl_smoothstep():
    m, _ = material(body("smoothstep(0.2, 0.8, u) + smoothstep(1, 0, u) * 10"))
    t = np.clip((U - 0.2) / 0.6, 0, 1)
    s = np.clip(U, 0, 1)
    want = t * t * (3 - 2 * t) + (1 - s * s * (3 - 2 * s)) * 10
    assert np.allclose(at(m, U)[:, 0], want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("func,arg,exact", [
    ("floor", "u * 7.5 - 2", np.floor),
    ("fract", "u * 30 - 3.5", lambda x: x - np.floor(x)),
    ("mod", "u * 3, 0.7", lambda x: np.mod(x, 0.7)),
])
def test_step_functions_are_exact_over_the_proven_range(func, arg, exact):
    m, diags = material(body(f"{func}({arg})"))
    assert not reported(diags)
    xs = at(material(body(arg.split(",")[0]))[0], U)[:, 0]
    assert np.max(np.abs(at(m, U)[:, 0] - exact(xs))) <= 1e-12


def test_mod_by_a_colour_is_per_channel():
    m, _ = material(body("mod(u * 3 - 1, rgb(0.3, 0.5, 0.9))"))
    xs = at(material(body("u * 3 - 1"))[0], U)[:, 0]
    got = at(m, U)
    for c, y in enumerate((0.3, 0.5, 0.9)):
        assert np.max(np.abs(got[:, c] - np.mod(xs, y))) <= 1e-12


def test_pow_by_small_whole_numbers_multiplies():
    m, diags = material(body("pow(u, 3)"))
    assert counts(m) == {"Geometry": 2, "Blender": 2}
    assert not reported(diags)
    assert np.array_equal(at(m, U)[:, 0], U * U * U)


# --------------------------------------------------------------------------- approximations


@pytest.mark.parametrize("expr,exact,lo,hi", [
    ("sin(u * 6.283185307179586)", np.sin, 0.0, 2 * math.pi),
    ("cos(u * 4 - 2)", np.cos, -2.0, 2.0),
    ("pow(u, 2.2)", lambda x: x ** 2.2, 0.0, 1.0),
    ("pow(u, 0.4545)", lambda x: x ** 0.4545, 0.0, 1.0),
    ("sqrt(u * 4)", np.sqrt, 0.0, 4.0),
])
def test_approximation_is_within_the_reported_error(expr, exact, lo, hi):
    m, diags = material(body(expr))
    errs = reported(diags)
    assert len(errs) == 1 and 0 < errs[0] <= approximate.DEFAULT_APPROX_ERROR
    note = next(d for d in diags if d.code == "N121")
    assert note.span is not None and note.span.line == 4
    arg = expr[expr.index("(") + 1:-1].split(", 2.2")[0].split(", 0.4545")[0]
    xs = at(material(body(arg))[0], U)[:, 0]
    assert xs.min() >= lo - 1e-12 and xs.max() <= hi + 1e-12
    got = at(m, U)[:, 0]
    assert np.max(np.abs(got - exact(xs))) <= errs[0]


def test_colour_arguments_are_per_channel():
    m, diags = material(body("sin(uv * 3)"))
    ramps = [f for f in m.fragments.values() if isinstance(f, Ramp)]
    assert {int(r.channel) for r in ramps} == {0, 1}      # blue is 0, and sin(0) adds nothing
    got = at(m, U, 1 - U)
    err = reported(diags)[0]
    assert np.max(np.abs(got[:, 0] - np.sin(U * 3))) <= err
    assert np.max(np.abs(got[:, 1] - np.sin((1 - U) * 3))) <= err
    assert np.all(got[:, 2] == 0.0)


def test_grey_arguments_need_one_chain():
    m, _ = material(body("sin(noise(perlin, uv * 4) * 3)"))
    ramps = [f for f in m.fragments.values() if isinstance(f, Ramp)]
    assert ramps and all(int(r.channel) == 0 for r in ramps)
    assert all(p.red == p.green == p.blue for r in ramps for p in r.points)


def test_long_ranges_chain_ramps_within_the_point_limit():
    m, diags = material(body("sin(u * 40)"))
    ramps = [f for f in m.fragments.values() if isinstance(f, Ramp)]
    assert len(ramps) > 1 and all(len(r.points) <= ir.RAMP_MAX_POINTS for r in ramps)
    got = at(m, U)[:, 0]
    assert np.max(np.abs(got - np.sin(U * 40))) <= reported(diags)[0]


def test_target_error_sets_the_points():
    loose, d1 = material(body("sin(u * 6)"), approx_error=1 / 64)
    tight, d2 = material(body("sin(u * 6)"), approx_error=1 / 65536)
    n = [sum(len(f.points) for f in m.fragments.values() if isinstance(f, Ramp)) for m in (loose, tight)]
    assert n[0] < n[1]
    assert reported(d1)[0] <= 1 / 64 and reported(d2)[0] <= 1 / 65536


def test_constant_arguments_are_exact_and_fold():
    m, diags = material(body("sin(0.5) * u", pre="    p = ramp(u) { 0: #000000  sin(0.5): #ffffff }\n"))
    assert not reported(diags)
    ramp = next(f for f in m.fragments.values() if isinstance(f, Ramp) and len(f.points) == 2)
    assert ramp.points[1].pos == math.sin(0.5)
    m2, _ = run_pipeline(m)
    assert any(isinstance(f, Color) and f.red == math.sin(0.5) for f in m2.fragments.values())


# --------------------------------------------------------------------------- errors


def codes(src):
    return [(d.code, d.message) for d in lowered(src).diagnostics if d.level >= 2]


def test_an_unbounded_argument_says_how_to_bound_it():
    got = codes(body("sin(animation(\"pulse\"))"))
    assert len(got) == 1 and got[0][0] == "E120"
    assert "clamp(x, lo, hi)" in got[0][1] and "scene file" in got[0][1]
    note = next(d for d in lowered(body('sin(animation("pulse"))')).diagnostics if d.code == "E120").notes[0]
    assert note.message == 'animation("pulse") has no bounded range' and note.span.line == 4
    assert codes(body("sin(clamp(animation(\"pulse\"), 0, 3))")) == []


def test_pow_of_a_negative_range_asks_for_max():
    got = codes(body("pow(u - 0.5, 2.2)"))
    assert got[0][0] == "E120" and "max(x, 0)" in got[0][1]


def test_too_many_steps_is_an_error():
    got = codes(body("fract(u * 100000)"))
    assert got[0][0] == "E120" and "ramps" in got[0][1]


#: Built-ins at extreme arguments: each lowers (None) or is refused with a code, at once, never raising.
EXTREMES = [
    ("sin(smoothstep(0.2, 0.8, transparency()) * 0.5)", None),    # a range of +-1.2e-322: the note's bound
    ("mod(u, 5e-324)", "E120"), ("mod(u, 1e308)", None), ("mod(u * 1e308, 1e-308)", "E120"),
    ("sin(u * 1000)", "E120"), ("sin(u * 10000)", "E120"), ("sin(u * 1e6)", "E120"), ("cos(u * 1e308)", "E120"),
    ("sin(u * inf)", "E120"), ("sin(u * -0)", None), ("pow(u * 1e6, 2.2)", "E120"), ("pow(u, 5e-324)", None),
    ("sqrt(u * 5e-324)", None), ("sqrt(u * 1e-300)", None), ("pow(u + 1e-300, -1.5)", "E120"),
    ("pow(u - 0.5, -1)", "E120"), ("step(-1e308, u)", None), ("step(5e-324, u)", None),
    ("smoothstep(-1e308, 1e308, u)", None), ("fract(u * 100000)", "E120"),
    ("floor(remap(u, 0, 1, -1e308, 1e308))", "E107"), ("remap(u, 0, 1, nan, 1)", "E107"),
]


@pytest.mark.parametrize("expr,code", EXTREMES)
def test_extreme_arguments_lower_or_are_refused_at_once(expr, code):
    start = time.process_time()
    assert [c for c, _ in codes(body(expr))] == ([code] if code else [])
    assert time.process_time() - start < 1.0


@pytest.mark.parametrize("target", [1e-9, 1e-16, 1e-300, 5e-324])
def test_a_tiny_target_is_refused_at_once(target):
    start = time.process_time()
    got = [d for d in lowered(body("sin(u) + sqrt(u) + pow(u, 0.1)"), approx_error=target).diagnostics
           if d.level >= 2]
    assert [d.code for d in got] == ["E120"] * 3 and "allow more error" in got[0].message
    assert time.process_time() - start < 1.0


def test_the_error_note_rounds_a_subnormal_bound_up():
    assert approximate._up(1.2e-322) == "1.19e-322" and approximate._up(0.000879) == "0.000879"
    assert approximate._up(9.991e-5) == "0.0001" and approximate._up(4.94e-324) == "4.94e-324"


@pytest.mark.parametrize("expr,word", [("mod(u, 0)", "mod()"), ("remap(u, 1, 1, 0, 1)", "remap()"),
                                       ("smoothstep(0.5, 0.5, u)", "smoothstep()")])
def test_bad_constants_are_bad_arguments(expr, word):
    got = codes(body(expr))
    assert got and got[0][0] == "E107" and word in got[0][1]


def test_a_failed_argument_is_not_reported_again():
    got = codes(body("sin(nosuch + u)"))
    assert [c for c, _ in got] == ["E104"]


# --------------------------------------------------------------------------- the fitting, by property


FUNCS = st.sampled_from(["sin", "cos", "pow", "sqrt"])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(func=FUNCS, lo=st.floats(-12, 12), width=st.floats(1e-3, 20), p=st.floats(0.1, 4.5),
       target_exp=st.floats(2, 14), seed=st.integers(0, 2 ** 16))
@pytest.mark.slow
def test_lowered_ramps_stay_within_the_reported_error(func, lo, width, p, target_exp, seed):
    target = 2.0 ** -target_exp
    if func in ("pow", "sqrt"):
        lo, width = abs(lo) / 2, min(width, 8.0)
    hi = lo + width
    k = (p,) if func == "pow" else ()
    try:
        low = approximate.fit_channel(func, k, lo, hi, target)
    except ValueError as e:
        assume("ramps of" not in str(e))      # too wide for the target: an error, tested above
        raise
    assert low.error <= target
    assert all(len(part) <= ir.RAMP_MAX_POINTS for part in low.chain)
    curve = fit.curve_for(func, k)
    breaks = np.array([x for part in low.chain for x, _ in part])
    xs = np.concatenate([np.linspace(lo, hi, 20001), np.random.default_rng(seed).uniform(lo, hi, 5000),
                         breaks, lo + (hi - lo) * 2.0 ** -np.arange(1, 50)])
    err = np.max(np.abs(fit.chain_value(low.chain, xs) - curve.f(xs)))
    assert err <= low.error


@settings(max_examples=25, deadline=None)
@given(lo=st.floats(-30, 30), width=st.floats(0, 25), y=st.floats(0.1, 3))
def test_stepped_functions_are_exact(lo, width, y):
    hi = lo + width
    for func, k in (("fract", ()), ("floor", ()), ("mod", (y,))):
        low = approximate.fit_channel(func, k, lo, hi, approximate.DEFAULT_APPROX_ERROR)
        curve = fit.curve_for(func, k)
        xs = np.concatenate([np.linspace(lo, hi, 5001), [x for part in low.chain for x, _ in part]])
        assert np.max(np.abs(fit.chain_value(low.chain, xs) - curve.f(xs))) <= 1e-12 * max(1.0, abs(hi), abs(lo))


# --------------------------------------------------------------------------- every stage


def test_remap_without_an_offset_is_one_matrix():
    m, _ = material(body("remap(u, 0, 1, 0, 8)"))
    assert counts(m) == {"Geometry": 2, "Matrix": 1}


def test_lsp_hover_shows_the_lowering_from_the_table():
    from matc.frontend.builtins import BUILTINS
    from matc.lsp.features import builtin_markdown, kind_words
    for name in ("sin", "min", "smoothstep", "remap"):
        text = builtin_markdown(BUILTINS[name])
        assert BUILTINS[name].summary in text
    assert "constant" in kind_words(BUILTINS["min"].params[1])


def test_the_pygments_lexer_knows_the_new_names():
    from pygments.token import Name
    from matc.editors.pygments_lexer import MatcLexer
    toks = list(MatcLexer().get_tokens("x = smoothstep(0, 1, fract(u))\n"))
    assert (Name.Builtin, "smoothstep") in toks and (Name.Builtin, "fract") in toks


def test_import_of_lowered_fragments_gives_valid_source():
    from matc.backends.decompile import decompile
    m, _ = material(body("fract(remap(uv, 0, 1, 0, 8)) + sin(uv * 6) + min(uv, u) + abs(uv - 0.5)"))
    src = decompile([m])
    src = src.text
    again = lowered(src)
    assert not [d for d in again.diagnostics if d.level >= 2], again.diagnostics
    xs = np.random.default_rng(2).random(500)
    assert np.array_equal(at(again.materials[0], xs, 1 - xs), at(m, xs, 1 - xs))


def test_step_and_fract_hold_at_the_edge_in_float32():
    m, _ = material(body("step(0.5, u) + fract(u * 100) * 0"))
    u = np.array([0.5, np.nextafter(np.float32(0.5), np.float32(0)), 0.75], np.float32)
    got = evaluate(m, points={"u": u, "v": u}, dtype=np.float32)
    assert got[:, 0].tolist() == [1.0, 0.0, 1.0]


def test_chains_never_cut_between_the_two_floats_of_a_step():
    low = approximate.fit_channel("fract", (), 0.0, 60.0, approximate.DEFAULT_APPROX_ERROR)
    assert len(low.chain) > 1
    for part in low.chain:
        first, second = part[0][0], part[1][0]
        assert np.nextafter(first, math.inf) != second or first == 0.0


def test_a_scene_declared_layer_range_bounds_the_argument(tmp_path):
    import json
    from matc.compiler import compile_paths
    src = tmp_path / "d.mat"
    src.write_text('material d {\n    t = geometry("temp", "temp", "temp")\n    output color(sin(t))\n}\n')
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"version": 1, "layers": {"temp": {"range": [0, 3]}}}))
    assert [d.code for d in compile_paths([str(src)]).diagnostics] == ["E120"]
    res = compile_paths([str(src)], scene=str(scene))
    assert res.program is not None and [d.code for d in res.diagnostics] == ["N121"]
    assert "[0, 3]" in res.diagnostics[0].message


def test_the_configured_target_error_is_used(tmp_path):
    from matc.compiler import compile_paths
    (tmp_path / "matc.toml").write_text('approx-error = "1/64"\n')
    src = tmp_path / "a.mat"
    src.write_text(body("sin(u * 6)"))
    def note(**kw):
        return next(d.message for d in compile_paths([str(src)], **kw).diagnostics if d.code == "N121")
    assert "target 0.015625" in note()
    assert "target 0.001" in note(approx_error=0.001)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(func=st.sampled_from(["sin", "cos", "sqrt", "pow"]), lo=st.floats(-6, 6), width=st.floats(0.01, 12),
       target_exp=st.sampled_from([6, 10, 14]), grey=st.booleans())
@pytest.mark.slow
def test_compiled_materials_stay_within_the_noted_error(func, lo, width, target_exp, grey):
    if func in ("sqrt", "pow"):
        lo = abs(lo)
    hi = lo + width
    arg = f"remap({'u' if grey else 'uv'}, 0, 1, {lo!r}, {hi!r})"
    call = f"pow({arg}, 1.7)" if func == "pow" else f"{func}({arg})"
    m, diags = material(body(call), approx_error=2.0 ** -target_exp)
    errs = reported(diags)
    assert len(errs) == 1 and errs[0] <= 2.0 ** -target_exp * (1 + 1e-3)
    x_of = material(body(arg))[0]
    exact = {"sin": np.sin, "cos": np.cos, "sqrt": np.sqrt, "pow": lambda x: np.power(x, 1.7)}[func]
    xs = at(x_of, U, 1 - U)
    got = at(m, U, 1 - U)
    channels = (0,) if grey else (0, 1)
    for c in channels:
        assert np.max(np.abs(got[:, c] - exact(xs[:, c]))) <= errs[0]


@pytest.mark.slow
def test_ramps_past_the_fragment_limit_are_e209():
    ramps = len(approximate.fit_channel("sin", (), 0.0, 70.0, approximate.DEFAULT_APPROX_ERROR).chain)
    calls = ir.MAX_FRAGMENTS // (2 * ramps - 1) + 1        # each: its ramps and the blenders adding them
    got = lowered(body(" + ".join(["sin(u * 70)"] * calls)))
    assert [d.code for d in got.diagnostics if d.level >= 2] == ["E209"] and not got.materials


# --------------------------------------------------------------------------- bounded fitting


@pytest.mark.parametrize("curve,lo,hi", [(fit.sin_curve(), 0.0, 4.0), (fit.sin_curve(), -3.0, 50.0),
                                         (fit.cos_curve(), -0.5, 0.5), (fit.cos_curve(), 1.0, 2.0),
                                         (fit.pow_curve(0.1), 0.0, 1.0), (fit.pow_curve(7.5), 0.5, 3.0),
                                         (fit.pow_curve(-1.5), 1.0, 2.0), (fit.pow_curve(2.2), 0.0, 1.0)])
@pytest.mark.parametrize("target", [0.9, 0.3, 1e-2, 1e-3, 1e-4])
def test_the_points_claimed_before_fitting_are_no_more_than_the_fit_needs(curve, lo, hi, target):
    try:
        needed = len(fit.fit(curve, lo, hi, target, 2000))
    except fit.TooManyPoints:
        needed = math.inf
    assert curve.min_points(lo, hi, target) <= needed


def test_the_batched_chord_errors_are_the_chord_errors():
    for curve, a in ((fit.sin_curve(), 0.3), (fit.pow_curve(0.5), 0.0), (fit.pow_curve(0.5), 1e-9)):
        ends = a + np.geomspace(1e-6, 2.0, 9)
        got = fit._chord_errors(curve, a, ends)
        assert np.allclose(got, [fit._chord_error(curve, a, e) for e in ends], rtol=1e-12, atol=0)


def test_the_fit_stops_at_its_point_limit():
    start = time.process_time()
    with pytest.raises(fit.TooManyPoints):
        fit.fit(fit.sin_curve(), 0.0, 1e6, 1e-3, 721)
    assert time.process_time() - start < 1.0


@pytest.mark.parametrize("arg,refused", [("rgb(0.1, 0.2, 0.1)", True), ("rgb(0, -0.0, 0)", True),
                                         ("rgb(0.25, 0.25, 0.25)", False), ("rgb(-0.0, -0.0, -0.0)", False),
                                         ("-0.0", False)])
def test_a_number_argument_is_one_number_by_bit_pattern(arg, refused):
    # -0.0 beside 0.0 is two numbers, as fragment_key tells colours apart
    got = codes(f"material m {{ output color(front: light(direct, falloff: {arg})) }}")
    assert got == ([("E107", "'normal_falloff' of light() must be a single number, not a colour")] if refused else [])
