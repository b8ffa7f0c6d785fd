"""Numbers at the extremes and option ranges (issue 8).

* -O0 and the optimised graph give the same pixels in a float32 bake: the
  evaluator and the GLSL writer take a constant subgraph's value from the
  folder (float64, rounded once), never from float32 arithmetic.
* GLSL division is IEEE 754 on a driver that folds x / 0.0 and 0.0 / x to 0.
* Ramps with non-finite colours and positions: one definition in semantics.py,
  the same in the folder, the evaluator and GLSL.
* Ramp positions the reference sender does not send as they are: E208.
* Every numeric option of bake, preview and bench is range-checked (exit 2,
  a usage message, no traceback), and the largest accepted bake does not run
  out of memory up front.
"""
from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from glsl_support import require_gl
from cli_support import matc
from matc import limits
from matc.backends.glsl import emit_glsl
from matc.backends.wire import EncodeError, encode_material
from matc.engines.bands import sample_mean
from matc.ir.context import BakeContext
from matc.engines.evaluate import evaluate
from matc.ir.fragments import (Blender, BlendType, Clamp, Color, Geometry, Material, Matrix, Output, Program,
                     Ramp, RampChannel, RampPoint, RampType)
from matc.passes import run_pipeline, validate
from matc.semantics.table import constant_value

ROOT = Path(__file__).resolve().parent.parent
INF, NAN = math.inf, math.nan


def f32_bits(a) -> np.ndarray:
    """float32 bit patterns, every NaN as one value."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    bits = a.view(np.uint32).copy()
    bits[np.isnan(a)] = 0x7FC00000
    return bits


def _layer_points(values) -> dict:
    """Points whose layer 'k' holds ``values`` (and 'j' the same, reversed)."""
    k = np.asarray(values, dtype=np.float32)
    return {"u": np.zeros(len(k), np.float32), "v": np.zeros(len(k), np.float32),
            "layer:k": k, "layer:j": k[::-1].copy()}


SURFACE_VALUES = (0.0, -0.0, 1.0, -1.0, 0.5, NAN, INF, -INF, 1e-45, -1e-45, 3.4028235e38, 16777217.0, 2.0)


def _same_at_o0_and_optimised(frags, values=SURFACE_VALUES, glsl=False):
    m = Material("m", frags)
    assert validate(m) == []
    opt, diags = run_pipeline(m)
    assert not any(d.code.startswith("E") for d in diags)
    pts = _layer_points(values)
    ctx = BakeContext()
    at_o0 = evaluate(m, points=pts, context=ctx, dtype=np.float32)
    optimised = evaluate(opt, points=pts, context=ctx, dtype=np.float32)
    np.testing.assert_array_equal(f32_bits(at_o0), f32_bits(optimised))
    if glsl:
        from matc.engines.gl_compute import evaluate_gl
        np.testing.assert_array_equal(f32_bits(evaluate_gl(m, points=pts, context=ctx)),
                                      f32_bits(evaluate_gl(opt, points=pts, context=ctx)))
    return optimised


# --------------------------------------------------------------------------- 1. -O0 == optimised

def _issue_case(name):
    """The three cases of the issue, each added to a surface value k * 0 + c
    shape (k + c) so that the output is not itself constant."""
    g = {1: Geometry("k", "k", "k")}
    c = lambda x: Color(x, x, x)   # noqa: E731
    if name == "overflow":          # 1e30 * 1e30 / 1e30: inf in float32, 1e30 exactly
        body = {2: c(1e30), 3: Blender(BlendType.MULTIPLY, 2, 2), 4: Blender(BlendType.DIVIDE, 3, 2)}
    elif name == "rounding":        # 16777216 + 1 + 1: 16777216 in float32, 16777218 exactly
        body = {2: c(16777216.0), 5: c(1.0), 3: Blender(BlendType.ADD, 2, 5), 4: Blender(BlendType.ADD, 3, 5)}
    else:                           # 1e-300 / 5e-324: 0 / 0 in float32, 2.0e23 exactly
        body = {2: c(1e-300), 5: c(5e-324), 4: Blender(BlendType.DIVIDE, 2, 5)}
    return {**g, **body, 6: Blender(BlendType.ADD, 1, 4), 9: Output("color", 6)}


@pytest.mark.parametrize("name, exact", [("overflow", 1e30), ("rounding", 16777218.0),
                                         ("under", 1e-300 / 5e-324)])
def test_issue_cases_give_the_same_float32_pixels(name, exact):
    out = _same_at_o0_and_optimised(_issue_case(name), values=(0.0,))
    assert out[0, 0] == np.float32(exact)


@pytest.mark.parametrize("name", ["overflow", "rounding", "under"])
def test_glsl_of_o0_writes_the_folded_constant(name):
    m = Material("m", _issue_case(name))
    src = emit_glsl(Program((m,))).source
    # one literal, the folder's value rounded once; no arithmetic on constants
    # (the layer is read as it is; the sum is the one local)
    assert "matc_divide(" not in src and src.count("MATC_PRECISE vec3 t") == 1


@pytest.mark.parametrize("name", ["overflow", "rounding", "under"])
@pytest.mark.gl
def test_issue_cases_on_gl(name):
    require_gl()
    _same_at_o0_and_optimised(_issue_case(name), values=(0.0, 1.0, -0.0), glsl=True)


EXTREMES = (NAN, INF, -INF, 0.0, -0.0, 5e-324, -5e-324, 1e-45, 1.4e-45, 1e-300, 1e300, 1e308, -1e308,
            1e30, 3.4028235e38, 3.4028236e38, 16777216.0, 16777217.0, 16777215.0, 1.0, -1.0, 0.5, 3.0)


# What constant_subgraph_materials draws from, made once: a strategy made anew at
# each draw works out its properties and validates itself again; the same objects
# draw the same values from the same choices.
_TRIPLES = st.tuples(*[st.sampled_from(EXTREMES)] * 3)
_KINDS = st.sampled_from(["blend"] * 4 + ["clamp", "matrix", "ramp"])
_BLEND_TYPES = st.sampled_from(list(BlendType))
_MATRIX_ENTRIES = st.sampled_from((0.0, 1.0, -1.0, 0.5, 1e30, 3.0, NAN, INF))
_RAMP_POSITIONS = st.lists(st.sampled_from((-1e15, -1.0, 0.0, 0.5, 1.0, 1e30, 1e300, INF)), min_size=1, max_size=4)
_RAMP_TYPES = st.sampled_from(list(RampType))
_RAMP_CHANNELS = st.sampled_from(list(RampChannel))


@st.composite
def constant_subgraph_materials(draw):
    """A random constant subgraph (colours of extreme values through every
    arithmetic fragment) mixed with a surface value by a random blend, and
    sometimes the surface value fed into it too (so identities apply)."""
    frags = {1: Geometry("k", "j", "k")}
    consts = []
    for _ in range(draw(st.integers(1, 4))):
        fid = len(frags) + 1
        frags[fid] = Color(*draw(_TRIPLES))
        consts.append(fid)
    for _ in range(draw(st.integers(1, 7))):
        fid = len(frags) + 1
        pick = lambda: draw(st.sampled_from(consts))   # noqa: E731
        kind = draw(_KINDS)
        if kind == "blend":
            t = draw(_BLEND_TYPES)
            frags[fid] = Blender(t, pick(), pick(), pick() if t == BlendType.FADE else None)
        elif kind == "clamp":
            frags[fid] = Clamp(draw(st.booleans()), *draw(_TRIPLES),
                               data=pick())
        elif kind == "matrix":
            frags[fid] = Matrix(tuple(draw(_MATRIX_ENTRIES) for _ in range(16)), pick())
        else:
            pos = sorted(set(draw(_RAMP_POSITIONS)))
            if not pos[0] > pos[0] - 1:         # no ramp starts where the sender drops it (E208)
                pos = [0.5] + [p for p in pos if p > 0.5]
            pts = tuple(RampPoint(p, *draw(_TRIPLES)) for p in pos)
            frags[fid] = Ramp(draw(_RAMP_TYPES), draw(_RAMP_CHANNELS),
                              pick(), pts)
        consts.append(fid)
    top = consts[-1]
    fid = len(frags) + 1
    t = draw(_BLEND_TYPES)
    a, b = (1, top) if draw(st.booleans()) else (top, 1)
    frags[fid] = Blender(t, a, b, draw(st.sampled_from(consts)) if t == BlendType.FADE else None)
    frags[fid + 1] = Output("color", fid)
    return frags


@settings(max_examples=int(os.environ.get("MATC_NUMERICS_EXAMPLES", "150")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(constant_subgraph_materials())
@pytest.mark.slow
def test_float32_bake_at_o0_is_the_optimised_bake_bit_for_bit(frags):
    _same_at_o0_and_optimised(frags)


# --------------------------------------------------------------------------- 2. GLSL division

DIVISION_VALUES = (1.0, -1.0, 0.0, -0.0, INF, -INF, NAN, 1e-45, -1e-45, 1e-40, 3e38, 2.0, 3.0)


def _division(a_const=None, b_const=None):
    """k / j, with one side a constant where asked."""
    frags = {1: Geometry("k", "k", "k"), 2: Geometry("j", "j", "j")}
    a, b = 1, 2
    if a_const is not None:
        frags[3], a = Color(a_const, a_const, a_const), 3
    if b_const is not None:
        frags[4], b = Color(b_const, b_const, b_const), 4
    frags[5] = Blender(BlendType.DIVIDE, a, b)
    frags[9] = Output("color", 5)
    return Material("m", frags)


def _gl_equals_evaluator(m, pts):
    from matc.engines.gl_compute import evaluate_gl
    ref = evaluate(m, points=pts, dtype=np.float32)
    got = evaluate_gl(m, points=pts)
    bad = np.argwhere(f32_bits(got) != f32_bits(ref))
    assert bad.size == 0, [(pts["layer:k"][i], pts["layer:j"][i], got[i, 0], ref[i, 0]) for i, _ in bad[:8]]


@pytest.mark.gl
def test_gl_division_is_ieee_for_every_pair():
    require_gl()
    k = [x for x in DIVISION_VALUES for _ in DIVISION_VALUES]
    j = [y for _ in DIVISION_VALUES for y in DIVISION_VALUES]
    pts = {"u": np.zeros(len(k), np.float32), "v": np.zeros(len(k), np.float32),
           "layer:k": np.float32(k), "layer:j": np.float32(j)}
    _gl_equals_evaluator(_division(), pts)


@pytest.mark.parametrize("side", ["dividend", "divisor"])
@pytest.mark.parametrize("c", [0.0, -0.0, INF, -INF, NAN, 1e-45, 2.0])
@pytest.mark.gl
def test_gl_division_by_and_of_constants(side, c):
    require_gl()
    m = _division(a_const=c) if side == "dividend" else _division(b_const=c)
    vals = np.float32(DIVISION_VALUES)
    _gl_equals_evaluator(m, {"u": np.zeros(len(vals), np.float32), "v": np.zeros(len(vals), np.float32),
                             "layer:k": vals, "layer:j": vals})


@pytest.mark.gl
def test_bake_engine_gl_divides_like_the_evaluator(tmp_path):
    require_gl()
    import OpenImageIO as oiio
    for expr, want in (("k / 0", (INF, -INF, NAN)), ("0 / k", (0.0, -0.0, NAN))):
        src = tmp_path / "d.mat"
        src.write_text(f'material m {{\n    k = geometry("k", "k", "k")\n    output color(front: {expr})\n}}\n')
        for engine in ("numpy", "gl"):
            out = tmp_path / f"{engine}.exr"
            r = matc("bake", str(src), "-o", str(out), "--size", "2", "--layer", "k=1,-1,0",
                     "--engine", engine, "--pixel-type", "float", "-q", text=True)
            assert r.returncode == 0, r.output
            px = oiio.ImageInput.open(str(out)).read_image("float")[0, 0, :3]
            assert list(f32_bits(px)) == list(f32_bits(want)), (expr, engine, px)


# --------------------------------------------------------------------------- 3. ramps

def _ramp(points, rtype=RampType.LINEAR):
    return Ramp(rtype, RampChannel.RED, 1, tuple(RampPoint(p, *c) for p, c in points))


RAMP_CASES = [
    # (points, input, expected red): a point exactly under an inf neighbour
    (((0.0, (2.0,) * 3), (1.0, (INF,) * 3)), 0.0, 2.0),
    (((0.0, (INF,) * 3), (1.0, (3.0,) * 3), (2.0, (NAN,) * 3)), 1.0, 3.0),
    # a segment ending at +inf: the finite end's colour for a finite input
    (((0.0, (2.0,) * 3), (INF, (5.0,) * 3)), 7.0, 2.0),
    (((0.0, (2.0,) * 3), (INF, (INF,) * 3)), 1e30, 2.0),
    (((0.0, (2.0,) * 3), (INF, (5.0,) * 3)), INF, 5.0),
    # ordinary interpolation still interpolates (linear, smooth, square), and NaN in gives NaN
    (((0.0, (0.0,) * 3), (2.0, (4.0,) * 3)), 0.5, (1.0, 0.625, 0.0)),
    (((0.0, (0.0,) * 3), (2.0, (4.0,) * 3)), NAN, NAN),
]
_BY_TYPE = {RampType.LINEAR: 0, RampType.SMOOTH: 1, RampType.SQUARE: 2}


@pytest.mark.parametrize("rtype", [RampType.LINEAR, RampType.SMOOTH, RampType.SQUARE])
@pytest.mark.parametrize("points, x, want", RAMP_CASES)
def test_ramps_with_non_finite_values_folder_and_evaluator(points, x, want, rtype):
    frag = _ramp(points, rtype)
    if isinstance(want, tuple):
        want = want[_BY_TYPE[rtype]]
    folded = constant_value(frag, {1: (x, x, x)})[0]
    assert (folded != folded) if want != want else folded == want
    m = Material("m", {1: Geometry("k", "k", "k"), 2: frag, 9: Output("color", 2)})
    assert validate(m) == []
    for dtype in (np.float64, np.float32):
        got = evaluate(m, points=_layer_points([x]), dtype=dtype)[0, 0]
        assert (got != got) if want != want else got == np.float32(want), (dtype, got)


def test_ramps_with_an_infinite_start_are_defined_for_api_callers():
    # validation refuses a ramp that starts at -inf (E208), but semantics is total
    frag = _ramp(((-INF, (1.0,) * 3), (0.0, (6.0,) * 3)))
    assert constant_value(frag, {1: (-5.0, -5.0, -5.0)})[0] == 6.0
    assert constant_value(frag, {1: (-INF,) * 3})[0] == 1.0


@pytest.mark.parametrize("rtype", [RampType.LINEAR, RampType.SMOOTH, RampType.SQUARE])
@pytest.mark.gl
def test_ramps_with_non_finite_values_on_gl(rtype):
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    for points, x, want in RAMP_CASES:
        want = want[_BY_TYPE[rtype]] if isinstance(want, tuple) else want
        m = Material("m", {1: Geometry("k", "k", "k"), 2: _ramp(points, rtype), 9: Output("color", 2)})
        pts = _layer_points([x, 0.0, 0.25, 1.0, 7.0, -3.0, INF, -INF, NAN])
        ref = evaluate(m, points=pts, dtype=np.float32)
        got = evaluate_gl(m, points=pts)
        np.testing.assert_array_equal(f32_bits(got), f32_bits(ref))
        assert f32_bits(got[:1, 0])[0] == f32_bits([want])[0], (points, x, got[0, 0])


# --------------------------------------------------------------------------- 4. ramp positions

def _ramp_material(positions):
    pts = tuple(RampPoint(p, 0.0, 0.0, 0.0) for p in positions)
    return Material("m", {1: Geometry("k"), 2: Ramp(mapping=1, points=pts), 9: Output("color", 2)})


@pytest.mark.parametrize("positions", [(0.0, NAN), (NAN, 1.0), (NAN,), (0.0, 1.0, NAN)])
def test_nan_ramp_position_is_e208(positions):
    ds = validate(_ramp_material(positions))
    assert [d.code for d in ds] == ["E208"] and "nan" in ds[0].message


@pytest.mark.parametrize("first", [-INF, INF, 1e17, -1e17, 2.0 ** 54, -(2.0 ** 53), 2.0 ** 53 + 4, 1e308])
def test_first_ramp_position_the_sender_drops_is_e208(first):
    m = _ramp_material((first,) if first == INF or first > 0 and first > 1e300 else (first, INF))
    ds = validate(m)
    assert [d.code for d in ds] == ["E208"], ds
    assert "0 points" in ds[0].message and "p - 1 == p" in ds[0].message
    with pytest.raises(EncodeError) as e:
        encode_material(m, 1)
    assert [d.code for d in e.value.diagnostics] == ["E208"]


@pytest.mark.parametrize("first", [2.0 ** 53, -(2.0 ** 53) + 2, 2.0 ** 53 + 2, 1e15, -1e15, -0.0, 5e-324])
def test_first_ramp_positions_the_sender_keeps(first):
    m = _ramp_material((first, INF))
    assert validate(m) == []
    encode_material(m, 1)


def test_ramp_order_is_still_e203():
    assert [d.code for d in validate(_ramp_material((0.0, 0.0)))] == ["E203"]
    assert [d.code for d in validate(_ramp_material((1.0, -INF)))] == ["E203"]


def test_lint_names_the_ramp_rule(tmp_path):
    src = tmp_path / "r.mat"
    src.write_text('material m {\n    r = ramp(geometry("u", "v", "")) {\n        -inf: rgb(0, 0, 0)\n'
                   '        1: rgb(1, 1, 1)\n    }\n    output color(front: r)\n}\n')
    r = matc("lint", str(src), text=True)
    assert r.returncode == 1 and "E208" in r.output and "0 points" in r.output


# --------------------------------------------------------------------------- 5. option ranges

@pytest.fixture
def mat_file(tmp_path):
    p = tmp_path / "m.mat"
    p.write_text('material m {\n    output color(front: geometry("map_u", "map_v", ""))\n}\n')
    return p


BAD_OPTIONS = [
    ("bake", ["--samples", "-4"]), ("bake", ["--samples", "1000000000000"]), ("bake", ["--samples", "0"]),
    ("bake", ["--samples", "8"]), ("bake", ["--samples", "1089"]),
    ("bake", ["--size", "0"]), ("bake", ["--size", "-5x4"]), ("bake", ["--size", "70000x1"]),
    ("bake", ["--size", "40000x40000"]), ("bake", ["--size", "65536x4", "--samples", "16"]),
    ("bake", ["--size", "9" * 5000]), ("bake", ["--size", "1x"]),
    ("bake", ["--time", "nan"]), ("bake", ["--time", "inf"]), ("bake", ["--normal", "nan,0,1"]),
    ("bake", ["--view", "0,0,0"]), ("bake", ["--light", "point:inf,0,0"]),
    ("bake", ["--light", "directional:0,0,1:nan,1,1"]), ("bake", ["--environment", "uniform:1,inf,1"]),
    ("bake", ["--environment", "sky:1,1,1:0,nan,0"]),
    ("preview", ["--size", "0"]), ("preview", ["--size", "8192"]), ("preview", ["--samples", "-1"]),
    ("preview", ["--samples", "4000000"]), ("preview", ["--size", "4096", "--samples", "256"]),
    ("preview", ["--time", "-inf"]),
    ("bench", ["--sizes", "0"]), ("bench", ["--sizes", "-3"]), ("bench", ["--sizes", "70000"]),
    ("bench", ["--sizes", "8192"]), ("bench", ["--samples", "-4"]), ("bench", ["--samples", "1000000000000"]),
    ("bench", ["--repeat", "0"]), ("bench", ["--time", "nan"]),
]


@pytest.mark.parametrize("command, args", BAD_OPTIONS)
def test_out_of_range_options_are_usage_errors(mat_file, tmp_path, command, args):
    out = ["-o", str(tmp_path / ("o.exr" if command == "bake" else "o.png"))] if command != "bench" else []
    r = matc(command, str(mat_file), *out, *args, text=True)
    assert r.returncode == 2, r.output
    assert "internal error" not in r.output and "Traceback" not in r.output
    errors = [line for line in r.output.splitlines() if "rror" in line]
    assert len(errors) == 1 and len(errors[0]) < 400, r.output
    assert not any(p.name.startswith(("o.", ".o.")) for p in tmp_path.iterdir())


@pytest.mark.parametrize("dtype, big", [(np.float64, 1e308), (np.float32, np.float32(3e38))])
def test_the_mean_of_equal_samples_is_that_sample_even_past_the_largest_sum(dtype, big):
    vals = np.array([[big] * 4, [-big] * 4, [INF] * 4, [INF, -INF, 1.0, 1.0], [5e-324] * 4, [1.0, 2.0, 3.0, 4.0]],
                    dtype=dtype)
    got = sample_mean(vals, 1, dtype)
    assert got.dtype == dtype and list(got[:3]) == [big, -big, INF] and math.isnan(got[3])
    assert got[4] == vals[4, 0] and got[5] == 2.5


@pytest.mark.parametrize("samples, engine", [("1", "numpy"), ("4", "numpy"), ("auto", "numpy"), ("4", "gl")])
@pytest.mark.parametrize("scale, signs, constant", [
    # each channel past the largest value: every sample's height is inf, and so is their mean (it was NaN)
    ("10", ("", "", ""), {"numpy": "inf", "gl": "inf"}),
    # channels near the largest value whose sum overflows: the height is their mean, not inf
    ("1", ("", "", "-"), {"numpy": "3.33333333e+307", "gl": "9.99999968e+37"})])
def test_a_supersampled_constant_infinity_stays_infinite(tmp_path, samples, engine, scale, signs, constant):
    if engine == "gl":
        require_gl()
    src = tmp_path / "k.mat"
    src.write_text(f'material m {{\n    output displacement(front: geometry("k", "k", "k") * {scale})\n}}\n')
    out = tmp_path / "k.exr"
    big, precision = ("1e308", "float64") if engine == "numpy" else ("3e38", "float32")
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # numpy's overflow warning was printed raw (the cast to the file's float32)
        r = matc("bake", str(src), "-o", str(out), "--label", "displacement", "--size", "4",
                 "--layer", "k=" + ",".join(s + big for s in signs), "--precision", precision, "--samples", samples,
                 "--engine", engine, text=True)
    assert r.returncode == 0, r.output
    assert f"constant ({constant[engine]})" in r.output, r.output


@pytest.mark.parametrize("args", [["--samples", str(limits.MAX_SAMPLES), "--size", "16x2"],
                                  ["--size", f"{limits.MAX_ROW_SAMPLES // 4}x1", "--samples", "4"]])
def test_the_largest_accepted_rows_bake(mat_file, tmp_path, args):
    out = tmp_path / "o.exr"
    r = matc("bake", str(mat_file), "-o", str(out), *args, text=True)
    assert r.returncode == 0, r.output
    assert out.exists()


_BOUNDED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
from matc.compiler import compile_paths
from matc.engines.bands import BakeSettings
from matc.run.set_baker import bake_to_file
m = compile_paths([sys.argv[1]]).program.materials[0]
class Enough(Exception):
    pass
def progress(done, total):
    if done >= 2:
        raise Enough
for w, h, s, ext in ((32768, 32768, 1, "exr"), (65536, 16384, 4, "png"), (256, 4096, 1024, "exr")):
    try:
        bake_to_file(m, BakeSettings(width=w, height=h, samples=s), sys.argv[2] + "." + ext,
                     progress=progress)
    except Enough:
        pass
print("ok")
"""


@pytest.mark.skipif(not hasattr(os, "fork") or sys.platform != "linux", reason="RLIMIT_AS is Linux's")
@pytest.mark.slow
def test_largest_accepted_bakes_start_in_bounded_memory(mat_file, tmp_path):
    # the largest sizes and rows accepted start streaming bands at once: no
    # allocation up front of the image or of a row beyond matc.limits
    assert 32768 * 32768 <= limits.MAX_IMAGE_PIXELS and 65536 * 4 <= limits.MAX_ROW_SAMPLES
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MATC_BAKE_THREADS": "2"}
    script = _BOUNDED.format(limit=3 << 30)
    r = subprocess.run([sys.executable, "-c", script, str(mat_file), str(tmp_path / "big")],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


def test_sample_offsets_refuses_what_isqrt_cannot_take():
    from matc.diagnostics import MatcError
    from matc.engines.evaluate import sample_offsets
    for n in (-4, 0, 2, limits.MAX_SAMPLES + 1, 10 ** 12, 33 * 33):
        with pytest.raises(MatcError) as e:
            sample_offsets(n)
        assert e.value.diagnostics[0].code == "E901"
    assert len(sample_offsets(limits.MAX_SAMPLES)) == 32


def test_float32_bits_helper():
    assert f32_bits([NAN])[0] == f32_bits([-NAN])[0]
    assert f32_bits([0.0])[0] != f32_bits([-0.0])[0]
    assert struct.pack("<f", 1.0) == np.float32(1.0).tobytes()
