"""The GLSL back-end without a GPU: exact literals, collision-free names, what
gets emitted (and what does not), and glslangValidator accepting every form
for every version."""
from __future__ import annotations

import json
import math
import re
import struct
import subprocess
import sys
from fractions import Fraction

import pytest
from cli_support import matc
from hypothesis import given, settings, strategies as st

from glsl_support import STAGE, assert_glslang_ok, function_harness, functions_harness
from matc.backends.glsl import (FORMS, VERSIONS, emit_glsl, float32_bits, float_literal,
                                function_name, mangle, to_float32)
from matc.diagnostics import MatcError
from matc.ir.fragments import (Blender, BlendType, Clamp, Color, Material, Matrix, Noise, NoiseType, Output,
                     Program, Ramp, RampChannel, RampPoint, RampType, View)

# --------------------------------------------------------------------------- literals


def _bits_of_literal(lit: str) -> int:
    """The float32 a GLSL compiler makes of the literal: decimal through a
    correctly rounded parse, or the bit pattern of uintBitsToFloat."""
    m = re.fullmatch(r"uintBitsToFloat\(0x([0-9a-f]{8})u\)", lit)
    if m:
        return int(m.group(1), 16)
    assert re.fullmatch(r"-?[0-9]+(\.[0-9]*)?(e-?[0-9]+)?", lit), lit
    assert "." in lit or "e" in lit, "a GLSL float literal needs a point or an exponent"
    return float32_bits(float(lit))


@given(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))
@settings(max_examples=400)
def test_float_literal_is_exact_float32(x):
    lit = float_literal(x)
    want = float32_bits(x)
    got = _bits_of_literal(lit)
    if x != x:
        assert (got & 0x7F800000) == 0x7F800000 and got & 0x7FFFFF, lit
    else:
        assert got == want, (x, lit)


@given(st.integers(0, 0xFFFFFFFF))
@settings(max_examples=400)
def test_every_float32_bit_pattern_round_trips(bits):
    x = struct.unpack("<f", struct.pack("<I", bits))[0]
    lit = float_literal(x)
    if x != x:
        assert lit == "uintBitsToFloat(0x7fc00000u)"
        return
    assert _bits_of_literal(lit) == bits, (hex(bits), lit)
    if not lit.startswith("uintBits"):
        # also when parsed straight to float32 (strtof), not through a double:
        d = Fraction(lit)
        nearest = min((abs(Fraction(x) - d), 0), (abs(Fraction(x) - d), 1))[0]
        for nb in (bits - 1, bits + 1):
            if 0 <= nb <= 0xFFFFFFFF:
                y = struct.unpack("<f", struct.pack("<I", nb))[0]
                if y == y and not math.isinf(y):
                    assert abs(Fraction(y) - d) > nearest


@pytest.mark.parametrize("x, lit", [
    (0.5, "0.5"), (1.0, "1.0"), (0.1, "0.1"), (-2.0, "-2.0"), (1e10, "1e10"),
    (0.0, "0.0"), (-0.0, "uintBitsToFloat(0x80000000u)"),
    (math.inf, "uintBitsToFloat(0x7f800000u)"), (-math.inf, "uintBitsToFloat(0xff800000u)"),
    (math.nan, "uintBitsToFloat(0x7fc00000u)"),
    (1e-45, "uintBitsToFloat(0x00000001u)"),          # subnormal: bits, drivers may flush
    (1e300, "uintBitsToFloat(0x7f800000u)"),          # overflows float32
    (3.4028235e38, "3.4028235e38"), (1.1754944e-38, "1.1754944e-38"),
])
def test_float_literal_examples(x, lit):
    assert float_literal(x) == lit


def test_to_float32_rounds_to_nearest_and_overflows_to_inf():
    assert to_float32(0.1) == struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert to_float32(3.402823567e38) == 3.4028234663852886e38   # rounds down to FLT_MAX
    assert to_float32(3.4028235677973366e38) == math.inf         # the tie goes to even: inf
    assert to_float32(3.5e38) == math.inf and to_float32(-3.5e38) == -math.inf


# --------------------------------------------------------------------------- names

_names = st.text(max_size=15)


@given(_names, _names)
@pytest.mark.slow
def test_mangle_is_injective_and_an_identifier(a, b):
    for u in (True, False):
        ma, mb = mangle(a, underscores=u), mangle(b, underscores=u)
        assert re.fullmatch(r"[A-Za-z0-9_]+", ma) and "__" not in ma and not ma.endswith("_")
        assert (ma == mb) == (a == b)
        if not u:
            assert "_" not in ma


@given(_names, _names, _names, _names, st.sampled_from(["front", "back"]), st.sampled_from(["front", "back"]))
def test_function_names_never_collide(m1, l1, m2, l2, s1, s2):
    f1, f2 = function_name(m1, l1, s1), function_name(m2, l2, s2)
    assert (f1 == f2) == ((m1, l1, s1) == (m2, l2, s2))
    assert re.fullmatch(r"matc_[A-Za-z0-9_]+_(front|back)", f1) and "__" not in f1


def test_plain_names_stay_readable():
    assert function_name("marble", "color", "front") == "matc_marble_color_front"
    assert function_name("rusty_metal", "displacement", "back") == "matc_rusty_metal_displacement_back"
    assert function_name("a", "b_c", "front") != function_name("a_b", "c", "front")


# --------------------------------------------------------------------------- what is emitted

def _program(*frags, name="m"):
    return Program((Material(name, dict(enumerate(frags, 1))),))


GRAY = _program(Color(0.5, 0.5, 0.5), Output("color", 1, None))


def _everything():
    """Every fragment type the back-end emits without scene inputs, with
    extreme constants."""
    pts = (RampPoint(-math.inf, 0.0, 0.1, 0.2), RampPoint(0.0, math.nan, -0.0, 1e-45),
           RampPoint(0.5, 3e38, -3e38, 0.25), RampPoint(math.inf, 1.0, 1.0, 1.0))
    return Program((Material("all_of_it", {
        1: View(),
        2: Noise(NoiseType.PERLIN_ZERO_TO_ONE, 1), 3: Noise(NoiseType.PERLIN_MINUS_ONE_TO_ONE, 2),
        4: Noise(NoiseType.POINT_ZERO_TO_ONE, 3), 5: Noise(NoiseType.POINT_MINUS_ONE_TO_ONE, 4),
        6: Blender(BlendType.FADE, 5, 1, 2), 7: Blender(BlendType.DIVIDE, 6, 3, None),
        8: Blender(BlendType.SUBTRACT, 7, 4, None), 9: Blender(BlendType.ADD, 8, None, None),
        10: Clamp(True, math.nan, -0.0, 1e-40, 9), 11: Clamp(False, -math.inf, 0.0, 2.0, 10),
        12: Matrix((0.0, 2.0, 1.0, 9.0, 1.0, 0.0, 0.0, 9.0, 0.0, 0.0, 0.0, 9.0, 9, 9, 9, 9), 11),
        13: Ramp(RampType.SQUARE, RampChannel.RED, 12, pts),
        14: Ramp(RampType.LINEAR, RampChannel.GREEN, 13, pts),
        15: Ramp(RampType.SMOOTH, RampChannel.BLUE, 14, pts[1:3]),
        16: Ramp(RampType.LINEAR, RampChannel.BLUE, 15, pts[:1]),
        17: Blender(BlendType.MULTIPLY, 16, Color(0, 0, 0) and 18, None),
        18: Color(math.nan, math.inf, -0.0),
        19: Output("color", 17, 15),
        20: Output("displacement", 5, 5),
    }),))


def test_plain_gray_is_one_literal():
    src = emit_glsl(GRAY).source
    assert "vec3 matc_m_color_front(MatcSurface s)\n{\n    return vec3(0.5);\n}\n" in src
    assert "matc_m_color_back" not in src            # the back is unlinked: invisible
    for helper in ("matc_divide", "matc_minimum", "matc_perm", "matc_wrap"):
        assert helper not in src                     # only what the output needs


def test_helpers_once_for_many_materials():
    p = _everything()
    two = Program(p.materials + (Material("second", p.materials[0].fragments),))
    src = emit_glsl(two).source
    assert src.count("float matc_divide(") == 1
    assert src.count("float matc_noise_point(vec3 p, ivec3 period)") == 1
    assert src.count("const int matc_perm[256]") == 1
    assert "matc_second_color_front" in src and "matc_all_of_it_color_front" in src


def test_fragment_form_of_a_back_only_output_discards_front_faces():
    src = emit_glsl(_program(View(), Output("color", None, 1)), form="fragment").source
    assert "    if (gl_FrontFacing)\n        discard;" in src and "matc_m_color_back(s)" in src


def test_back_equal_to_front_calls_front():
    p = _program(View(), Output("color", 1, 1))
    src = emit_glsl(p).source
    assert "vec3 matc_m_color_back(MatcSurface s)\n{\n    return matc_m_color_front(s);\n}" in src


def test_constants_are_exact_literals_and_no_dead_code():
    p = _program(View(), Color(0.1, -0.0, math.nan), Blender(BlendType.ADD, 1, 2, None),
                 Color(7, 7, 7), Blender(BlendType.ADD, 1, 4, None),       # 4, 5: dead
                 Output("color", 3, None))
    src = emit_glsl(p).source
    # the constant's channels are exact literals where they are used
    for channel in ("s.view.x + 0.1;", "s.view.y + uintBitsToFloat(0x80000000u);",
                    "s.view.z + uintBitsToFloat(0x7fc00000u);"):
        assert channel in src
    assert "7.0" not in src
    body = src.split("matc_m_color_front(MatcSurface s)")[1]
    assert body.count("MATC_PRECISE vec3") == 1


def test_matrix_skips_zero_coefficients_and_ones():
    p = _program(View(), Matrix((0, 1, 0, 0, 2.5, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 1), 1),
                 Output("color", 2, None))
    src = emit_glsl(p).source
    assert ("s1 = s.view.x * 2.5;\n    MATC_PRECISE float s2 = s1 + s.view.z;\n"
            "    MATC_PRECISE vec3 t3 = vec3(s.view.y, s2, 0.0);") in src


def test_fade_reads_control_other_blends_do_not():
    p = _program(View(), Noise(NoiseType.POINT_ZERO_TO_ONE, 1),
                 Blender(BlendType.ADD, 1, 1, 2), Output("color", 3, None))
    src = emit_glsl(p).source
    assert "matc_point" not in src and "s.view.x + s.view.x" in src


def test_deep_graph_does_not_recurse():
    frags = {0: View()}
    for i in range(1, 5000):
        frags[i] = Blender(BlendType.ADD, i - 1, 0, None)
    frags[5000] = Output("color", 4999, None)
    src = emit_glsl(Program((Material("deep", frags),))).source
    assert src.count("MATC_PRECISE vec3 t") == 4999


def test_deterministic():
    assert emit_glsl(_everything()).source == emit_glsl(_everything()).source


@pytest.mark.parametrize("kw, needle", [
    (dict(version="300"), "not supported"),
    (dict(form="vertex"), "not one of"),
    (dict(form="compute", version="330"), "compute shaders need GLSL 430"),
    (dict(form="points", version="330"), "compute shaders need GLSL 430"),
    (dict(form="fragment", output="audio"), "no 'audio' output with a linked side"),
    (dict(form="compute", side="back"), "back side"),
    (dict(material="nope"), "no material 'nope'"),
])
def test_impossible_requests_are_diagnostics(kw, needle):
    with pytest.raises(MatcError) as e:
        emit_glsl(GRAY, **kw)
    assert [d.code for d in e.value.diagnostics] == ["E901"]
    assert needle in e.value.diagnostics[0].message


def test_interface_lists_functions_and_is_json():
    res = emit_glsl(_everything(), form="fragment")
    itf = json.loads(json.dumps(res.interface))
    assert itf["matc_glsl_interface"] == 1 and itf["form"] == "fragment"
    names = {(f["output"], f["side"]) for f in itf["functions"]}
    assert names == {("color", "front"), ("color", "back")}     # displacement is not drawn
    assert [m["name"] for m in itf["surface"]["members"]][:4] == ["position", "normal", "eye", "view"]
    assert itf["fragment"]["output"]["name"] == "matc_frag_color"


# --------------------------------------------------------------------------- glslangValidator

def _check(program, version, form, **kw):
    res = emit_glsl(program, version=version, form=form, **kw)
    if form == "functions":
        src = functions_harness(res.source, version, [f["name"] for f in res.interface["functions"]])
        assert_glslang_ok(src, "frag")
    elif form == "function":
        assert_glslang_ok(function_harness(res.source, version, res.interface["function"]), "frag")
    else:
        assert res.source.startswith(f"#version {version} core\n")
        assert_glslang_ok(res.source, STAGE[form])
    return res


def _forms(version):
    return [f for f in FORMS if not (f in ("compute", "points") and int(version) < 430)]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.slow
def test_glslang_accepts_every_form(version):
    for form in _forms(version):
        _check(_everything(), version, form)
        _check(GRAY, version, form)


def test_cli_writes_glsl_and_interface(tmp_path):
    src = tmp_path / "m.mat"
    src.write_text("material shiny_2 {\n output color(front: view() * 0.5)\n}\n")
    itf = tmp_path / "i.json"
    out = tmp_path / "m.frag"
    r = matc("compile", "-t", "glsl", "--glsl-form", "fragment", "--glsl-version", "330",
             "--interface-out", itf, "-o", out, src, text=True)
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("#version 330 core\n")
    assert json.loads(itf.read_text())["functions"][0]["name"] == "matc_shiny_2_color_front"
    assert_glslang_ok(out.read_text(), "frag")
    r = matc("compile", "-t", "glsl", "--glsl-form", "compute", "--glsl-version", "330", src, text=True)
    assert r.returncode == 2 and "E901" in r.stderr and "Traceback" not in r.stderr


# --------------------------------------------------------------------------- golden files

from pathlib import Path  # noqa: E402
import os  # noqa: E402

GOLDEN = Path(__file__).parent / "golden" / "glsl"
GOLDEN_SOURCES = sorted(GOLDEN.glob("*.mat"))
#: (file suffix, emit_glsl arguments) of each golden output
GOLDEN_FORMS = {
    "450.glsl": dict(version="450", form="functions"),
    "330.glsl": dict(version="330", form="functions"),
    "330.frag": dict(version="330", form="fragment"),
    "450.comp": dict(version="450", form="compute"),
    "450.alt-b.glsl": dict(version="450", form="functions", alternative="b"),
}


def _golden_context():
    from matc.ir.context import DEFAULT_LAYERS, BakeContext
    return BakeContext(layers={**DEFAULT_LAYERS, "a": "u", "b": "position", "c": (0.25, -0.0, 2.0)})


def _golden_program(path):
    from matc.compiler import compile_paths
    res = compile_paths([str(path)])
    assert res.program is not None, res.diagnostics
    return res.program


@pytest.mark.parametrize("path", GOLDEN_SOURCES, ids=[p.stem for p in GOLDEN_SOURCES])
def test_golden_glsl(path):
    """The GLSL for the golden programs, byte for byte (MATC_UPDATE_GOLDEN=1
    rewrites them after a deliberate change; review the diff)."""
    program = _golden_program(path)
    for suffix, kw in GOLDEN_FORMS.items():
        res = emit_glsl(program, **kw, context=_golden_context())
        texts = {f"{path.stem}.{suffix}": res.source}
        if suffix == "450.glsl":
            texts[f"{path.stem}.interface.json"] = json.dumps(res.interface, indent=2) + "\n"
        for name, text in texts.items():
            gold = GOLDEN / name
            if os.environ.get("MATC_UPDATE_GOLDEN") == "1":
                gold.write_text(text)
            assert gold.read_text() == text, f"{gold} differs; MATC_UPDATE_GOLDEN=1 rewrites it"


def test_compile_path_does_not_import_numpy():
    code = ("import sys, matc.backends.glsl as g\n"
            "from matc.compiler import compile_paths\n"
            f"p = compile_paths([{str(GOLDEN_SOURCES[0])!r}]).program\n"
            "g.emit_glsl(p, form='compute'); g.emit_glsl(p, form='fragment', version='330')\n"
            "bad = [m for m in ('numpy', 'OpenImageIO', 'moderngl') if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_noise_tables_come_from_the_numpy_free_module():
    from matc.semantics import noise_tables
    src = emit_glsl(_everything()).source
    assert ", ".join(str(v) for v in noise_tables.PERM[:16]) in src
    grads = [c for g in noise_tables.GRADIENTS for c in g]
    assert ", ".join(str(v) for v in grads[:16]) in src
    salts = (*noise_tables.POINT_JITTER_SALT, noise_tables.POINT_VALUE_SALT)
    assert f"const int matc_point_salt[4] = int[4]({', '.join(map(str, salts))});" in src


def test_interface_follows_its_schema():
    import jsonschema
    from matc.backends.glsl import INTERFACE_SCHEMA
    jsonschema.Draft202012Validator.check_schema(INTERFACE_SCHEMA)
    v = jsonschema.Draft202012Validator(INTERFACE_SCHEMA)
    for path in GOLDEN_SOURCES:
        program = _golden_program(path)
        for form in FORMS:
            res = emit_glsl(program, form=form, context=_golden_context())
            errors = [e.message for e in v.iter_errors(json.loads(json.dumps(res.interface)))]
            assert not errors, (path.name, form, errors)


def test_cli_scene_gives_the_compute_form_its_layers_and_lights(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"layers": {"a": "u", "b": "v", "c": 0.5},
                                 "lights": [{"type": "point", "position": [0, 0, 2], "color": [1, 0.5, 0.25]}]}))
    src = tmp_path / "m.mat"
    src.write_text('material m {\n output color(front: geometry("a", "b", "c") * light(direct))\n}\n')
    args = ["compile", "-t", "glsl", "--glsl-form", "compute", src]
    r = matc(*args, text=True)
    # a layer the context lacks is the material's fault (exit 1), as for bake and compile --scene
    assert r.returncode == 1 and "E700" in r.stderr and "--scene" in r.stderr
    r = matc(*args, "--scene", scene, text=True)
    assert r.returncode == 0, r.stderr
    assert "s.layer_a = vec3(u);" in r.stdout and "s.layer_c = vec3(0.5);" in r.stdout
    assert "vec4(0.0, 0.0, 2.0, 1.0)" in r.stdout and "vec3(1.0, 0.5, 0.25)" in r.stdout
    assert_glslang_ok(r.stdout, "comp")


# --------------------------------------------------------------------------- a complete shader of a graph with two materials of one name

@pytest.mark.parametrize("form", ["fragment", "compute", "points"])
def test_a_complete_shader_of_an_input_with_two_materials_of_one_name(form):
    # JSON (and byte streams) may hold two materials of one name; a complete
    # shader draws the first (fuzz seed 100, json #7397: ValueError).
    from matc.backends.glsl import emit_glsl
    from matc.frontend.loader import load_source
    from matc.ir.fragments import Program
    m = load_source("material m { output color(front: rgb(1, 0.5, 0.25)) }", "m.mat").materials[0]
    res = emit_glsl(Program((m, m)), form=form)
    assert "void main" in res.source
