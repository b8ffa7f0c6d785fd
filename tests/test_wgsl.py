"""The WGSL back-end (``matc compile --target wgsl``): every stdlib material
and random graphs, in every form, through naga (wgpu's shader compiler, as
browsers' and wgpu-native's front end); its literals, its scene layout, and
the command.  Running it against the evaluator is tests/test_wgpu_engine.py."""
from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from cli_support import matc
from matc.backends.wgsl import FORMS, emit_wgsl, struct_layout, wgsl_literal
from matc.compiler import compile_paths
from matc.ir.context import DEFAULT_LAYERS, BakeContext
from matc.ir.fragments import Geometry, Program
from wgsl_support import assert_naga_ok

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat") if p.name != "common.mat")


def _program(path) -> Program:
    res = compile_paths([str(path)])
    assert res.program is not None, res.diagnostics
    return res.program


def _layer_context(program: Program) -> BakeContext:
    names = {l for m in program.materials for f in m.fragments.values() if isinstance(f, Geometry)
             for l in (f.layer_r, f.layer_g, f.layer_b) if l}
    return BakeContext(layers={**{n: "position" for n in names}, **DEFAULT_LAYERS})


def wgsl_results(program: Program) -> list:
    """The functions form, and each output side's complete shaders."""
    ctx = _layer_context(program)
    res = emit_wgsl(program)
    out = [res]
    for f in res.interface["functions"]:
        for form in FORMS[1:]:
            if form == "fragment" and f["side"] == "back":
                continue        # the fragment form draws both sides of the output
            out.append(emit_wgsl(program, form=form, material=f["material"], output=f["output"], side=f["side"],
                                 context=ctx))
    return out


def wgsl_sources(program: Program) -> list[str]:
    return [res.source for res in wgsl_results(program)]


@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
@pytest.mark.wgpu
def test_stdlib_passes_naga(path):
    for src in wgsl_sources(_program(path)):
        assert_naga_ok(src)


@st.composite
def _graphs(draw):
    from test_glsl_gl import _graphs as glsl_graphs
    return draw(glsl_graphs())


@given(_graphs())
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@pytest.mark.wgpu
def test_random_graphs_pass_naga(m):
    """CI's share; bench/fuzz_wgsl.py runs 500."""
    from matc.diagnostics import MatcError
    try:
        sources = wgsl_sources(Program((m,)))
    except MatcError as e:          # a request the back-end refuses (a link to an output): an E-code, not a crash
        assert all(d.code.startswith("E") for d in e.diagnostics)
        return
    for src in sources:
        assert_naga_ok(src)


def test_no_local_shadows_a_wgsl_type():
    """Locals were named like GLSL's (i32, f16 ...) and shadowed WGSL's types:
    lod.mat has over 32 integer locals, and naga refused `let i33: i32 = i32(...)`."""
    src = emit_wgsl(_program(ROOT / "matc" / "data" / "stdlib_materials" / "lod.mat")).source
    assert not re.search(r"\b(let|var) [fiu](8|16|32|64)\b", src)
    assert re.search(r"let k\d+: i32", src)


@pytest.mark.parametrize("value, text", [
    (float("nan"), "matc_f32(0x7fc00000u)"), (float("inf"), "matc_f32(0x7f800000u)"),
    (float("-inf"), "matc_f32(0xff800000u)"), (-0.0, "bitcast<f32>(0x80000000u)"),
    (1e-45, "bitcast<f32>(0x00000001u)"), (0.1, "0.1"), (3.4028235e38, "3.4028235e38"), (2.0, "2.0")])
def test_literals_are_exact_and_never_a_non_finite_constant(value, text):
    assert wgsl_literal(value) == text


def test_scene_layout_follows_the_uniform_address_space_rules():
    layout, size = struct_layout([("a", "uint", 0), ("b", "int", 0), ("c", "vec3", 0), ("d", "vec4", 8),
                                  ("e", "vec3", 9), ("f", "int", 0), ("g", "ivec2", 0)])
    got = [(e["name"], e["offset"], e["stride"]) for e in layout]
    assert got == [("a", 0, None), ("b", 4, None), ("c", 16, None), ("d", 32, 16), ("e", 160, 16),
                   ("f", 304, None), ("g", 312, None)]
    assert size == 320


def test_the_scene_struct_always_holds_the_exact_zero_first():
    res = emit_wgsl(_program(ROOT / "matc" / "data" / "stdlib_materials" / "plain_gray.mat"))
    first = res.interface["scene"]["members"][0]
    assert (first["name"], first["offset"], first["value"]) == ("matc_exact_zero", 0, 0)
    # storage, not uniform: lavapipe inlined a uniform zero and undid matc_exact (1 - (1 - x) became x)
    assert "var<storage, read> matc_scene: MatcScene;" in res.source


@functools.lru_cache(maxsize=None)
def _interface_validator():
    """The schema is checked once (against its metaschema: 90 % of the time of
    checking it before each of some 190 interfaces)."""
    import jsonschema
    from matc.backends.wgsl import INTERFACE_SCHEMA
    jsonschema.Draft202012Validator.check_schema(INTERFACE_SCHEMA)
    return jsonschema.Draft202012Validator(INTERFACE_SCHEMA)


def _schema_errors(interface) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
            for e in _interface_validator().iter_errors(json.loads(json.dumps(interface)))]


@pytest.mark.slow      # every stdlib material in every form through the schema: ~10 s
def test_interfaces_follow_their_schema():
    """Every stdlib material's interface in every form (bitmaps' textures
    included) follows INTERFACE_SCHEMA, and the schema is not vacuous."""
    forms_seen, textures_seen = set(), 0
    for path in STDLIB:
        for res in wgsl_results(_program(path)):
            errors = _schema_errors(res.interface)
            assert not errors, (path.name, res.interface["form"], errors[:5])
            forms_seen.add(res.interface["form"])
            textures_seen += len(res.interface["textures"])
    assert forms_seen == set(FORMS) and textures_seen > 0
    itf = emit_wgsl(_program(ROOT / "matc" / "data" / "stdlib_materials" / "wood.mat"), form="compute",
                    material="wood").interface
    broken = [dict(itf, extra=1), dict(itf, form="points"), {k: v for k, v in itf.items() if k != "compute"},
              dict(itf, scene=dict(itf["scene"], members=itf["scene"]["members"][1:]))]
    for bad in broken:
        assert _schema_errors(bad), bad.keys()


def test_products_go_through_matc_exact():
    src = emit_wgsl(_program(ROOT / "matc" / "data" / "stdlib_materials" / "glass.mat")).source
    body = src[src.index("fn matc_glass_"):]
    assert "matc_exact(" in body
    assert not re.search(r"= [a-z0-9_.\[\]]+ \* [a-z0-9_.\[\]]+;", body), "a bare product"


def test_cli_compile_wgsl_with_its_interface(tmp_path):
    out, iface = tmp_path / "m.wgsl", tmp_path / "m.json"
    r = matc("compile", "-t", "wgsl", "--glsl-form", "compute", ROOT / "matc" / "data" / "stdlib_materials" /
             "wood.mat", "-o", out, "--interface-out", iface)
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert text.startswith("// Generated by matc") and "@compute @workgroup_size(8, 8)" in text
    info = json.loads(iface.read_text())
    assert info["matc_wgsl_interface"] == 1 and info["form"] == "compute"
    assert [t["name"] for t in info["textures"]] == [] and info["scene"]["members"][0]["name"] == "matc_exact_zero"
    assert {m["name"] for m in info["compute"]["bake"]["members"]} == {"normal", "eye", "view", "origin", "whole"}


def test_cli_compile_wgsl_refuses_what_it_cannot_build(tmp_path):
    out = tmp_path / "m.wgsl"
    r = matc("compile", "-t", "wgsl", "--glsl-form", "compute", "--glsl-label", "nosuch",
             ROOT / "matc" / "data" / "stdlib_materials" / "wood.mat", "-o", out, text=True)
    assert r.returncode == 2 and "E901" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()

