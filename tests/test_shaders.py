"""The shader targets beyond OpenGL GLSL (matc.backends.shaders): GLSL for
Vulkan accepted by ``glslangValidator -V``, SPIR-V accepted by spirv-val, HLSL
compiled back to SPIR-V by glslang's HLSL front end, MSL checked for shape
(no Metal compiler runs on Linux), for the golden programs, every stdlib
material and random graphs; --stage and the tools' absence on the command
line."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings

from cli_support import matc
from glsl_support import functions_harness
from shader_support import (SPIRV_MAGIC, assert_hlsl_compiles, assert_msl_parses,
                            assert_vulkan_glsl_ok, assert_vulkan_glsl_stages_ok, hlsl_entry, need)
from matc.backends.glsl import emit_glsl
from matc.backends.shaders import emit_shader, emit_shaders, resolve_form
from matc.backends.shaders.spirv import harness
from matc.compiler import compile_paths
from matc.diagnostics import MatcError
from matc.ir.context import DEFAULT_LAYERS, BakeContext

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat") if p.name != "common.mat")
GOLDEN = sorted((ROOT / "tests" / "golden" / "glsl").glob("*.mat"))
#: the golden programs' layers (as test_glsl's golden context)
CONTEXT = BakeContext(layers={**DEFAULT_LAYERS, "a": "u", "b": "position", "c": (0.25, -0.0, 2.0)})


@pytest.fixture(scope="module", autouse=True)
def _tool_runs_remembered_for_the_module():
    """matc's tools remember their last 16 runs (tools.run, keyed by the tool,
    its arguments and its input bytes): here every run of the module, so a
    shader one test has compiled and validated is not compiled again by a
    later one (the scene block's marble, the small material's toon, the
    pinned glass and the wgpu tests' points forms each again in the
    every-stdlib-material ones).  A tool's answer is a function of what it
    was given; only successful runs are remembered."""
    from matc.backends.shaders import tools
    before = tools._REMEMBERED
    tools._REMEMBERED = 1 << 12
    yield
    tools._REMEMBERED = before
    with tools._RUNS_LOCK:
        while len(tools._RUNS) > before:
            tools._RUNS.popitem(last=False)


def _program(path):
    res = compile_paths([str(path)])
    assert res.program is not None, res.diagnostics
    return res.program


def _side(program):
    """(label, side) of the first linked output side."""
    from matc.backends.glsl.emit import sides
    _, label, side, _, _ = next(iter(sides(program)))
    return label, side


# --------------------------------------------------------------------------- GLSL for Vulkan

@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_vulkan_glsl_every_form_is_accepted_by_glslang_for_vulkan(path):
    program = _program(path)
    made = {}
    for form in ("fragment", "compute", "points"):
        res = emit_glsl(program, form=form, dialect="vulkan", context=CONTEXT)
        assert "layout(push_constant)" in res.source or form == "fragment"
        assert not re.search(r"^uniform (int|uint|vec3|vec4) ", res.source, re.M), form
        made[form] = res.source
    res = emit_glsl(program, form="function", dialect="vulkan", context=CONTEXT)
    made["function"] = harness(res.source, res.interface["function"])
    res = emit_glsl(program, form="functions", dialect="vulkan", context=CONTEXT)
    every = functions_harness(res.source, "450", [f["name"] for f in res.interface["functions"]])
    made["functions"] = every.replace("\nout vec4", "\nlayout(location = 0) out vec4")
    # a fragment and a compute shader a glslang run (one a stage: two of one stage would be linked)
    for frag, comp in (("fragment", "compute"), ("function", "points"), ("functions", None)):
        assert_vulkan_glsl_stages_ok({"frag": made[frag], **({"comp": made[comp]} if comp else {})})
    # the OpenGL dialect is what glslang -V refuses: the reason for the Vulkan one
    gl = emit_glsl(program, form="fragment", context=CONTEXT)
    if not gl.interface["uniforms"]:
        return
    with pytest.raises(AssertionError, match="uniforms outside a block|requires layout\\(binding"):
        assert_vulkan_glsl_ok(gl.source, "frag")


def test_scene_block_offsets_are_the_ones_spirv_reflects(tmp_path):
    """The interface's std140 offsets are where the compiled module reads (SPIRV-Cross's reflection)."""
    need("spirv-cross")
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat")
    res = emit_shader(program, "spirv")
    block = res.interface["vulkan"]["scene_block"]
    (tmp_path / "m.spv").write_bytes(res.output)
    r = subprocess.run(["spirv-cross", str(tmp_path / "m.spv"), "--reflect"], capture_output=True)
    reflected = json.loads(r.stdout)
    (ubo,) = reflected["ubos"]
    assert (ubo["set"], ubo["binding"], ubo["block_size"]) == (0, 0, block["size"])
    members = reflected["types"][ubo["type"]]["members"]
    assert [(m["name"], m["offset"]) for m in members] == [(m["name"], m["offset"]) for m in block["members"]]
    # sampled images without a sampler (naga, wgpu's SPIR-V reader, takes no combined image sampler)
    assert {s["name"]: s["binding"] for s in res.interface["vulkan"]["samplers"]} == \
        {t["name"]: t["binding"] for t in reflected["separate_images"]} == {"matc_env_image": 1}
    assert not reflected.get("textures") and not reflected.get("separate_samplers")


def test_vulkan_noise_tables_are_indexed_in_place(tmp_path):
    """The tables are Private variables in the Vulkan dialect: glslang copies a
    const array into a function variable at each index with a variable (256
    stores each, 11 s of lavapipe's CPU to compile marble), but HLSL and MSL,
    whose pasted function has no entry point to fill a Private variable, keep
    them constant."""
    need("glslangValidator", "spirv-val", "spirv-cross")
    if shutil.which("spirv-dis") is None:
        pytest.skip("spirv-dis is not installed (Debian: spirv-tools)")
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat")
    (tmp_path / "m.spv").write_bytes(emit_shader(program, "spirv", glsl_form="points").output)
    text = subprocess.run(["spirv-dis", str(tmp_path / "m.spv")], capture_output=True, text=True, check=True).stdout
    assert "OpVariable %_ptr_Private__arr_int_uint_256 Private" in text
    assert not re.search(r"OpVariable %_ptr_Function__arr_int", text)
    assert "static const int matc_perm[256] = {" in emit_shader(program, "hlsl").output.decode()
    assert "constant spvUnsafeArray<int, 256> matc_perm = " in emit_shader(program, "msl").output.decode()


# --------------------------------------------------------------------------- every target, end to end

def _check_every_target(program, label="color", side="front", context=None, stages_back=True):
    """Every target and stage of ``program`` made and checked; its HLSL
    compiled back by glslang's HLSL front end: the function form's always,
    the fragment and compute stages' where ``stages_back`` (their material
    functions are the function form's; what differs is the entry point
    around them, which one material with a scene and the random graphs
    compile back: glslang's HLSL front end takes ~0.5 CPU s a shader); the
    points form's SPIR-V too.  All made by one emit_shaders (the fragment
    and compute shaders' GLSL compiled together: the points form's with the
    function form's harness, a run that compiles one shader otherwise, so
    the wgpu tests find the points form's module made), each as emit_shader
    makes it."""
    kw = dict(output=label, side=side, context=context)
    asked = [dict(target=t, stage=stage, **kw) for stage in ("fragment", "compute") for t in ("spirv", "hlsl", "msl")]
    asked += [dict(target="hlsl", hlsl_model=model, **kw) for model in ("5.0", "6.0")] + [dict(target="msl", **kw)]
    asked.append(dict(target="spirv", glsl_form="points", **kw))
    made = iter(emit_shaders(program, asked))
    for stage in ("fragment", "compute"):
        res = next(made)        # spirv-val has accepted it (tools.run)
        assert res.output[:4] == SPIRV_MAGIC
        hlsl = next(made).output.decode()
        assert "void main(" in hlsl or "void frag_main(" in hlsl or "void comp_main(" in hlsl, hlsl[-2000:]
        if stages_back:
            assert_hlsl_compiles(hlsl, {"fragment": "frag", "compute": "comp"}[stage])
        assert_msl_parses(next(made).output.decode(), None)
    compiled = set()
    for _model in ("5.0", "6.0"):
        res = next(made)
        fn = res.interface["function"]
        text = res.output.decode()
        assert f"void {fn['name']}_float(" in text and "register(" not in text
        code = "\n".join(line for line in text.splitlines() if not line.startswith("//"))
        if code not in compiled:     # the two models' code is often the same but for the header: compile it once
            compiled.add(code)
            assert_hlsl_compiles(text + hlsl_entry(fn), "frag", "matc_check_main")
    res = next(made)
    assert_msl_parses(res.output.decode(), res.interface["function"])
    res = next(made)        # spirv-val has accepted it (tools.run)
    assert res.output[:4] == SPIRV_MAGIC and res.interface["form"] == "points", res.interface["form"]


def test_every_target_for_a_small_material_with_a_scene():
    need("glslangValidator", "spirv-val", "spirv-cross")
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "toon.mat")
    assert emit_glsl(program, form="function", dialect="vulkan").interface["vulkan"]["scene_block"]
    _check_every_target(program)     # SM 6.0's register(b0, space0) included


def test_vulkan_interfaces_follow_the_schema():
    import jsonschema
    from matc.backends.glsl import INTERFACE_SCHEMA
    v = jsonschema.Draft202012Validator(INTERFACE_SCHEMA)
    for path in GOLDEN:
        for form in ("function", "fragment", "compute", "points"):
            res = emit_glsl(_program(path), form=form, dialect="vulkan", context=CONTEXT)
            errors = [e.message for e in v.iter_errors(json.loads(json.dumps(res.interface)))]
            assert not errors, (path.name, form, errors)
    # the vulkan key is closed: an image's type is the samplerless texture2D, and nothing else is there
    itf = emit_glsl(_program(GOLDEN[0]), form="points", dialect="vulkan", context=CONTEXT).interface
    assert [s["type"] for s in itf["vulkan"]["samplers"]] == ["texture2D", "texture2D"]
    for broken in ({"type": "sampler2D"}, {"filter": "linear"}):
        bad = json.loads(json.dumps(itf))
        bad["vulkan"]["samplers"][0].update(broken)
        assert not v.is_valid(bad), broken
    # matc_exact's zero is always there, after the images, and holds 0
    assert itf["vulkan"]["exact_zero"]["binding"] == 3
    for broken in ({"value": 1}, {"set": 1}, {"binding": 0}):
        bad = json.loads(json.dumps(itf))
        bad["vulkan"]["exact_zero"].update(broken)
        assert not v.is_valid(bad), broken
    bad = json.loads(json.dumps(itf))
    del bad["vulkan"]["exact_zero"]
    assert not v.is_valid(bad)


def test_vulkan_pins_what_the_wgsl_pins_and_opengl_keeps_its_text():
    """The Vulkan dialect reads the WGSL one's decision (dialect.pins): every
    product through matc_exact, class tests on the bits; OpenGL's GLSL has
    neither (its precise reaches its driver)."""
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "glass.mat")
    vk = emit_glsl(program, dialect="vulkan").source
    body = vk[vk.index("vec3 matc_glass_"):]
    assert "matc_exact(" in body and "readonly buffer MatcExact" in vk
    assert not re.search(r"= [a-z0-9_.\[\]]+ \* [a-z0-9_.\[\]]+;", body), "a bare product"
    assert not re.search(r"\bis(nan|inf)\(", vk), "a built-in class test"
    gl = emit_glsl(program).source
    assert "matc_exact" not in gl and re.search(r"= [a-z0-9_.]+ \* [a-z0-9_.]+;", gl)
    # NaN and the infinities made at run time (naga refuses a NaN constant, which glslang's HLSL
    # front end folds an inlined asfloat(0x7fc00000u) into); -0.0 and subnormals are still their bits
    from matc.backends.glsl.dialect import VULKAN
    assert [VULKAN.float_literal(f) for f in (float("nan"), float("-inf"), -0.0, 1e-45, 0.5)] == [
        "matc_f32(0x7fc00000u)", "matc_f32(0xff800000u)", "uintBitsToFloat(0x80000000u)",
        "uintBitsToFloat(0x00000001u)", "0.5"]
    assert not re.search(r"uintBitsToFloat\(0x[7f]f[8c]00000u\)", vk)
    # the translations name the zero's buffer, not by an id
    need("glslangValidator", "spirv-val", "spirv-cross")
    hlsl = emit_shader(program, "hlsl").output.decode()
    assert "ByteAddressBuffer MatcExact;" in hlsl and "MatcExact.Load(0)" in hlsl
    assert "const device MatcExact& matc_exact_buffer" in emit_shader(program, "msl").output.decode()


@pytest.mark.slow
@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB], scope="module")
def test_every_target_for_every_stdlib_material(path):
    need("glslangValidator", "spirv-val", "spirv-cross")
    _check_every_target(_program(path), stages_back=False)


def _displacement_whose_back_is_an_output():
    """A graph hypothesis found: the front side is sound, the back links to
    an output, which the fragment stage (both sides) refuses."""
    from matc.ir.fragments import Color, Material, Output
    black = Color(red=0.0, green=0.0, blue=0.0)
    return Material(name="m", fragments={0: black, 2: Output(label="color", front=None, back=None),
                                         3: Output(label="displacement", front=0, back=2)})


@pytest.mark.slow
@settings(max_examples=int(os.environ.get("MATC_SHADER_EXAMPLES", "4")), deadline=None,
          suppress_health_check=list(HealthCheck))
@given(__import__("test_glsl_gl")._graphs())
@example(_displacement_whose_back_is_an_output())
def test_every_target_for_random_graphs(material):
    from matc.ir.fragments import Program
    need("glslangValidator", "spirv-val", "spirv-cross")
    program = Program((material,), None)
    try:
        label, side = _side(program)
    except StopIteration:
        return          # nothing linked: nothing to draw
    context = BakeContext(layers={**DEFAULT_LAYERS, **{n: "position" for n in _layers(material)}})
    try:            # the fragment form reads both sides: a wrong link on the other side is refused there
        for form in ("function", "fragment"):
            emit_glsl(program, form=form, output=label, side=side, context=context)
    except MatcError:
        return          # what the GLSL back-end refuses (test_glsl_gl checks it refuses as the evaluator)
    _check_every_target(program, label, side, context)


def _layers(material):
    from matc.ir.fragments import Geometry
    return {n for f in material.fragments.values() if isinstance(f, Geometry)
            for n in (f.layer_r, f.layer_g, f.layer_b) if n}


# --------------------------------------------------------------------------- the function form

def test_function_form_names_one_function_of_plain_arguments():
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "wood.mat")
    res = emit_glsl(program, form="function", dialect="vulkan")
    fn = res.interface["function"]
    assert fn["name"] == "matc_wood" and fn["calls"] == "matc_wood_color_front"
    assert [p["name"] for p in fn["parameters"]][:5] == ["uv", "position", "normal", "eye", "view"]
    assert "vec3 matc_wood(vec2 uv, vec3 position, vec3 normal, vec3 eye, vec3 view)" in res.source
    # map_u and map_v come from uv, as matc bake takes them
    assert "s.layer_map_u = vec3(uv.x);" in res.source


def test_function_form_takes_a_layer_without_source_as_an_argument_and_dodges_library_names(tmp_path):
    src = tmp_path / "m.mat"
    src.write_text('material divide {\n output color(front: geometry("bump", "bump", "bump") / 3)\n}\n')
    res = emit_glsl(_program(src), form="function", dialect="vulkan")
    fn = res.interface["function"]
    # matc_divide is the library's IEEE division: the wrapper takes the hex form
    assert fn["name"] == "matc_0" + b"divide".hex() and "vec3 matc_divide(" not in res.source
    assert fn["parameters"][-1]["name"] == "layer_bump"
    assert_vulkan_glsl_ok(harness(res.source, fn), "frag")


# --------------------------------------------------------------------------- --stage and the command line

def test_the_command_line_offers_every_shader_target():
    from matc.backends.shaders import TARGETS
    from matc.commands.compile_cmd import SHADER_TARGETS, _targets
    assert tuple(SHADER_TARGETS) == TARGETS and set(TARGETS) <= set(_targets())


def test_cli_glsl_form_function_is_the_function_stage(tmp_path):
    src = ROOT / "matc" / "data" / "stdlib_materials" / "toon.mat"
    a, b = (matc("compile", src, "-t", "glsl", *opt, text=True) for opt in (["--glsl-form", "function"],
                                                                              ["--stage", "function"]))
    assert a.returncode == b.returncode == 0 and a.stdout == b.stdout and "vec3 matc_toon(vec2 uv" in a.stdout


def test_api_refuses_an_unknown_target():
    import matc
    res = matc.compile(matc.Source("material m { output color(front: 0.5) }", "m.mat"), target="vhdl")
    assert res.output is None and res.exit_status() == 2 and "no shader target 'vhdl'" in res.diagnostics[-1].message


@pytest.mark.parametrize("target,stage,glsl_form,want", [
    ("glsl", None, "functions", "functions"), ("glsl", "function", "functions", "function"),
    ("glsl-vulkan", "compute", "functions", "compute"), ("glsl-vulkan", None, "points", "points"),
    ("spirv", None, "functions", "fragment"), ("spirv", None, "points", "points"),
    ("hlsl", None, "functions", "function"), ("msl", "fragment", "fragment", "fragment"),
])
def test_stage_picks_the_form(target, stage, glsl_form, want):
    assert resolve_form(target, stage, glsl_form) == want


@pytest.mark.parametrize("args,says", [
    (["-t", "spirv", "--stage", "function"], "needs an entry point"),
    (["-t", "hlsl", "--glsl-form", "functions"], None),     # the default form: hlsl's own default
    (["-t", "glsl-vulkan", "--stage", "fragment", "--glsl-form", "compute"], "two different shaders"),
    (["-t", "glsl-vulkan", "--glsl-version", "330", "--stage", "fragment"], "GLSL 450"),
])
def test_cli_refuses_what_cannot_be_made(tmp_path, args, says):
    need("glslangValidator", "spirv-val", "spirv-cross")
    out = tmp_path / "out"
    r = matc("compile", ROOT / "matc" / "data" / "stdlib_materials" / "plain_gray.mat", *args, "-o", out,
             text=True)
    if says is None:
        assert r.returncode == 0, r.stderr
        return
    assert r.returncode == 2 and "E901" in r.stderr and says in r.stderr, r.stderr
    assert not out.exists()


@pytest.mark.parametrize("target,tool,package", [("spirv", "glslangValidator", "glslang-tools"),
                                                 ("hlsl", "glslangValidator", "glslang-tools"),
                                                 ("msl", "glslangValidator", "glslang-tools")])
def test_cli_missing_tool_names_its_package(tmp_path, target, tool, package):
    out = tmp_path / "out"
    empty = tmp_path / "bin"
    empty.mkdir()
    r = matc("compile", ROOT / "matc" / "data" / "stdlib_materials" / "plain_gray.mat", "-t", target,
             "-o", out, env={"PATH": str(empty)}, text=True)
    assert r.returncode == 2, r.stderr
    assert tool in r.stderr and f"apt-get install {package}" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [empty]


def test_cli_missing_spirv_cross_names_its_package(tmp_path):
    """glslang and spirv-val there, SPIRV-Cross not: checked before any work."""
    need("glslangValidator", "spirv-val")
    if sys.platform == "win32":
        pytest.skip("symbolic links need a privilege on Windows")
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for t in ("glslangValidator", "spirv-val"):
        (bindir / t).symlink_to(__import__("shutil").which(t))
    r = matc("compile", ROOT / "matc" / "data" / "stdlib_materials" / "plain_gray.mat", "-t", "msl",
             env={"PATH": str(bindir)}, text=True)
    assert r.returncode == 2 and "spirv-cross" in r.stderr and "apt-get install spirv-cross" in r.stderr
    assert r.stdout == ""


def test_cli_writes_spirv_deterministically_and_refuses_a_terminal(tmp_path):
    need("glslangValidator", "spirv-val")
    src = ROOT / "matc" / "data" / "stdlib_materials" / "checker.mat"
    a, b = tmp_path / "a.spv", tmp_path / "b.spv"
    for out in (a, b):
        r = matc("compile", src, "-t", "spirv", "-o", out, text=True)
        assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes() and a.read_bytes()[:4] == SPIRV_MAGIC
    if sys.platform == "win32":
        return
    import pty
    master, slave = pty.openpty()
    try:
        r = subprocess.run([sys.executable, "-m", "matc", "compile", str(src), "-t", "spirv"], stdout=slave,
                           stderr=subprocess.PIPE, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    finally:
        os.close(slave)
        os.close(master)
    assert r.returncode == 2 and b"refusing to write binary output to a terminal" in r.stderr


def test_cli_hlsl_and_interface(tmp_path):
    need("glslangValidator", "spirv-val", "spirv-cross")
    itf = tmp_path / "i.json"
    r = matc("compile", ROOT / "matc" / "data" / "stdlib_materials" / "checker.mat", "-t", "hlsl",
             "--interface-out", itf, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("// Generated by matc")
    assert "float3 matc_checker(float2 uv, float3 position, float3 normal, float3 eye, float3 view)" in r.stdout
    got = json.loads(itf.read_text())
    assert got["form"] == "function" and got["function"]["name"] == "matc_checker" and "vulkan" in got


# --------------------------------------------------------------------------- SPIR-V on a real driver

#: stdlib materials whose SPIR-V has the evaluator's bits wherever it is
#: finite (every one has them wherever GL has: see the test after this one)
WGPU_STDLIB = ("fog", "plain_gray", "rim", "toon")


def _same_bits(got, ref):
    import numpy as np
    got, ref = np.asarray(got, np.float32), np.asarray(ref, np.float32)
    return (got.view(np.uint32) == ref.view(np.uint32)) | (np.isnan(got) & np.isnan(ref))


@pytest.mark.slow
@pytest.mark.parametrize("name", WGPU_STDLIB)
def test_spirv_on_wgpu_agrees_with_the_float32_evaluator_bit_for_bit(name):
    """The points form's SPIR-V run through wgpu (on lavapipe here) gives the
    float32 evaluator's bits wherever that is finite, at the bake plane and
    at extreme points; where it is NaN or infinite, anything, as for GL: the
    driver folds x * 0.0 to 0.0 for a compile-time 0 (matc-glsl(7)).  naga
    drops NoContraction ("Unknown decoration"): the Vulkan dialect's matc_exact
    pins the rounding instead."""
    import numpy as np
    from shader_support import run_points_spirv, wgpu_device
    from test_glsl_gl import _extreme_points
    from matc.engines.evaluate import evaluate, plane_points
    from matc.engines.gl_compute import _records
    need("glslangValidator", "spirv-val")
    device = wgpu_device()
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / f"{name}.mat")
    (m,) = program.materials
    res = emit_shader(program, "spirv", glsl_form="points")
    layers = {entry["member"]: entry["layer"] for entry in res.interface["layers"]}
    layout = [dict(item, layer=layers.get(item["member"])) for item in res.interface["points"]["points"]["layout"]]
    ctx = BakeContext()
    for what, (pts, n) in (("plane", (plane_points(37, 23), 37 * 23)), ("extremes", _extreme_points(100))):
        got = run_points_spirv(device, res.output, res.interface, _records(m, pts, ctx, layout, n))
        ref = evaluate(m, "color", "front", points=pts, context=ctx, dtype=np.float32).reshape(n, 3)
        same = _same_bits(got, ref) | ~np.isfinite(ref)
        assert same.all(), (what, np.argwhere(~same)[:5].tolist(), got[~same][:5], ref[~same][:5])


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    from test_glsl_gl import images as make
    return make.__wrapped__(tmp_path_factory)


def _agree_bits(got, m, label, side, pts, ctx, what):
    """test_wgpu_engine.agree's comparison for the SPIR-V's values ``got``: the
    documented agreement with the float32 evaluator, and its bits wherever the
    GL engine has them, where GL runs (the WGSL engine's proof)."""
    import numpy as np
    from test_glsl_gl import assert_close
    from test_wgpu_engine import _gl_or_none, bits
    from matc.engines.evaluate import evaluate
    ref = evaluate(m, label, side, points=pts, context=ctx, dtype=np.float32).reshape(got.shape)
    assert_close(got, ref, what)
    gl = _gl_or_none()
    if gl is None:
        return
    gl_exact = bits(gl.evaluate_gl(m, label, side, points=pts, context=ctx).reshape(got.shape)) == bits(ref)
    wrong = gl_exact & (bits(got) != bits(ref))
    assert not wrong.any(), f"{what}: {int(wrong.sum())} values where GL has the evaluator's bits and SPIR-V not"


@pytest.mark.slow
@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB], scope="module")
def test_spirv_on_wgpu_agrees_with_the_evaluator_for_every_stdlib_material(path, images):
    """Every stdlib material's points-form SPIR-V through wgpu, its bitmaps
    bound as sampled images, at the bake plane and the extremes, with and
    without a sky and lights, bit for bit as the wgpu engine's WGSL is: the
    evaluator's bits wherever GL has them (_agree_bits); with an image
    environment too, at the plane (the image bound, its irradiance in the
    scene block).  naga, wgpu's SPIR-V reader, drops NoContraction (GLSL's
    precise), so the Vulkan dialect pins the rounding as the WGSL does
    (matc_exact, its zero bound as 0): before it, brushed_metal was 1 ulp off
    the evaluator at 169 of 1200 values on lavapipe."""
    from shader_support import run_points_spirv, wgpu_device
    from test_glsl_gl import CONTEXTS, _context_for, _extreme_points, _sides
    from matc.engines.evaluate import plane_points
    from matc.engines.gl_compute import _records
    need("glslangValidator", "spirv-val")
    device = wgpu_device()
    from matc.ir.context import Environment
    program = _program(path)
    contexts = {**{k: CONTEXTS[k] for k in ("default", "sky+point")},
                "env-image": {"environment": Environment("image", file=images["env_rgba"])}}
    for ctxname, kw in contexts.items():
        ctx = _context_for(program, images, **kw)
        m, label, side = next(_sides(program))
        res = emit_shader(program, "spirv", glsl_form="points", material=m.name, output=label, side=side,
                          context=ctx)
        layers = {entry["member"]: entry["layer"] for entry in res.interface["layers"]}
        layout = [dict(item, layer=layers.get(item["member"]))
                  for item in res.interface["points"]["points"]["layout"]]
        sets = [("plane", (plane_points(37, 23, context=ctx, side=side), 37 * 23))]
        if ctxname != "env-image":      # there GL and the wgpu engine give NaN too (car_paint): not SPIR-V's
            sets.append(("extremes", _extreme_points(100)))
        for what, (pts, n) in sets:
            records = _records(m, pts, ctx, layout, n)
            got = run_points_spirv(device, res.output, res.interface, records, ctx, m)
            _agree_bits(got, m, label, side, pts, ctx, f"{path.stem} {ctxname} {what}")


@pytest.mark.parametrize("name", WGPU_STDLIB[2:])
def test_spirv_compute_form_on_wgpu_bakes_the_float32_evaluators_bits(name):
    """The compute form's SPIR-V (matc's image at set 1 binding 0, the bake's
    normal, eye and view pushed, matc_exact's zero bound as 0) dispatched
    through wgpu over a 37x23 image, on lavapipe here: the float32
    evaluator's bits at every pixel of the bake plane (row 0 the top), so
    the form's exactness pins hold on a driver, not only in glslang."""
    import numpy as np
    from shader_support import run_image_spirv, wgpu_device
    from matc.engines.evaluate import evaluate, plane_points
    need("glslangValidator", "spirv-val")
    device = wgpu_device()
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / f"{name}.mat")
    (m,) = program.materials
    res = emit_shader(program, "spirv", glsl_form="compute")
    got = run_image_spirv(device, res.output, res.interface, 37, 23, BakeContext(), m)
    ref = evaluate(m, "color", "front", points=plane_points(37, 23), context=BakeContext(),
                   dtype=np.float32).reshape(23, 37, 3)
    same = _same_bits(got, ref)
    assert same.all(), (np.argwhere(~same)[:5].tolist(), got[~same][:5], ref[~same][:5])


@pytest.mark.slow
@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB], scope="module")
def test_spirv_compute_form_on_wgpu_agrees_with_the_evaluator_for_every_stdlib_material(path, images):
    """Every stdlib material's compute-form SPIR-V through wgpu, its bitmaps
    bound as sampled images, with and without a sky and lights: the 37x23
    bake plane's values as the points form's are (_agree_bits: the
    evaluator's bits wherever GL has them)."""
    from shader_support import run_image_spirv, wgpu_device
    from test_glsl_gl import CONTEXTS, _context_for, _sides
    from matc.engines.evaluate import plane_points
    need("glslangValidator", "spirv-val")
    device = wgpu_device()
    program = _program(path)
    for ctxname in ("default", "sky+point"):
        ctx = _context_for(program, images, **CONTEXTS[ctxname])
        m, label, side = next(_sides(program))
        res = emit_shader(program, "spirv", glsl_form="compute", material=m.name, output=label, side=side,
                          context=ctx)
        got = run_image_spirv(device, res.output, res.interface, 37, 23, ctx, m).reshape(-1, 3)
        _agree_bits(got, m, label, side, plane_points(37, 23, context=ctx, side=side), ctx,
                    f"{path.stem} {ctxname} compute form")


@pytest.mark.slow
@pytest.mark.parametrize("name", WGPU_STDLIB[2:])
def test_hlsl_compiled_back_runs_on_wgpu_with_the_same_bits(name):
    """The HLSL points form, compiled back to SPIR-V by glslang's HLSL front
    end, run through wgpu: the same values as matc's own SPIR-V, bit for bit.
    NaN and the infinities are made at run time (matc_f32): glslang's HLSL
    front end folded SPIRV-Cross's asfloat(0x7fc00000u) into a NaN constant,
    which naga (wgpu's SPIR-V reader) refuses ('Float literal is NaN')."""
    import numpy as np
    from shader_support import hlsl_points_spirv, points_resources, run_compute, wgpu_device
    from test_glsl_gl import _extreme_points
    from matc.engines.gl_compute import _records
    device = wgpu_device()
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / f"{name}.mat")
    (m,) = program.materials
    ours = emit_shader(program, "spirv", glsl_form="points")
    hlsl = emit_shader(program, "hlsl", glsl_form="points").output.decode()
    spv, where = hlsl_points_spirv(hlsl)
    layers = {entry["member"]: entry["layer"] for entry in ours.interface["layers"]}
    layout = [dict(item, layer=layers.get(item["member"])) for item in ours.interface["points"]["points"]["layout"]]
    pts, n = _extreme_points(100)
    records = _records(m, pts, BakeContext(), layout, n)
    resources, pushed = points_resources(ours.interface, records)
    # SPIRV-Cross names the buffers by id, and registers them by binding: the
    # points t0 (set 1 binding 0), the values u1, matc_exact's zero t<its binding>;
    # the scene block keeps its name, the count its block's
    exact = ours.interface["vulkan"]["exact_zero"]
    registers = {f"{kind}{k}": name for name, kind, k in
                 re.findall(r"ByteAddressBuffer (\w+) : register\(([tu])(\d+)\)", hlsl)}
    hlsl_res = {where[registers["t0"]]: resources[(1, 0)], where[registers["u1"]]: resources[(1, 1)],
                where[registers[f"t{exact['binding']}"]]: resources[(exact["set"], exact["binding"])]}
    if "MatcScene" in where:
        hlsl_res[where["MatcScene"]] = resources[(0, 0)]
    hlsl_res[where["MatcCount"]] = ("uniform", pushed)
    want = run_compute(device, ours.output, resources, pushed, n, 64)
    got = run_compute(device, spv, hlsl_res, b"", n, 64)
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))


def test_translations_keep_the_noise_tables_names(tmp_path):
    """glslang keeps no name for a constant array and SPIRV-Cross calls it by
    its id; the tables get their GLSL names back, told by their contents."""
    need("glslangValidator", "spirv-val", "spirv-cross")
    src = tmp_path / "n.mat"
    src.write_text('material n {\n output color(front: noise(point, geometry("map_u", "map_v", "") * 4))\n}\n')
    for target, decl in (("hlsl", "static const int matc_perm[256]"),
                         ("msl", "constant spvUnsafeArray<int, 256> matc_perm")):
        r = matc("compile", src, "-t", target, text=True)
        assert r.returncode == 0, r.stderr
        assert decl in r.stdout and "matc_point_salt" in r.stdout, target
        assert not re.search(r"^(static const int|constant spvUnsafeArray<int, \d+>) _\d+", r.stdout, re.M)


def _logged_tools(bindir: Path, log: Path) -> str:
    """``bindir`` holding a shell script for each tool that logs its name to ``log`` and runs it; a PATH with it first."""
    import shutil
    bindir.mkdir()
    for t in ("glslangValidator", "spirv-val", "spirv-cross"):
        (bindir / t).write_text(f'#!/bin/sh\necho {t} >> "{log}"\nexec "{shutil.which(t)}" "$@"\n')
        (bindir / t).chmod(0o755)
    return f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}"


def test_hlsl_and_msl_of_one_material_compile_and_validate_its_spirv_once(tmp_path, monkeypatch):
    """A tool's answer is a function of its arguments and inputs
    (matc.backends.shaders.tools): emitting SPIR-V, HLSL and MSL of one
    material runs glslang and spirv-val once each, not once a target."""
    need("glslangValidator", "spirv-val", "spirv-cross")
    if sys.platform == "win32":
        pytest.skip("a shell script stands in for each tool")
    log = tmp_path / "runs.log"
    monkeypatch.setenv("PATH", _logged_tools(tmp_path / "bin", log))
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "checker.mat")
    outputs = [emit_shader(program, target, stage="fragment").output for target in ("spirv", "hlsl", "msl", "hlsl")]
    runs = log.read_text().split()
    assert (runs.count("glslangValidator"), runs.count("spirv-val"), runs.count("spirv-cross")) == (1, 1, 2), runs
    assert outputs[1] == outputs[3] and outputs[0][:4] == SPIRV_MAGIC


def test_emit_shaders_compiles_a_fragment_and_a_compute_shader_in_one_glslang_run(tmp_path, monkeypatch):
    """emit_shaders: the fragment and compute stages' GLSL through one
    glslang run, each module validated on its own, and every shader the
    bytes emit_shader makes of it alone (tools found through another
    directory: nothing remembered from the first)."""
    need("glslangValidator", "spirv-val", "spirv-cross")
    if sys.platform == "win32":
        pytest.skip("a shell script stands in for each tool")
    program = _program(ROOT / "matc" / "data" / "stdlib_materials" / "rim.mat")
    asked = [dict(target="spirv", stage="fragment"), dict(target="spirv", stage="compute"),
             dict(target="hlsl", stage="compute", hlsl_model="6.0"), dict(target="msl"), dict(target="glsl")]
    runs = {}
    for name in ("together", "alone"):
        log = tmp_path / f"{name}.log"
        monkeypatch.setenv("PATH", _logged_tools(tmp_path / name, log))
        if name == "together":
            got = [s.output for s in emit_shaders(program, asked)]
        else:
            want = [emit_shader(program, r["target"], **{k: v for k, v in r.items() if k != "target"}).output
                    for r in asked]
        runs[name] = log.read_text().split()
    assert got == want and got[0][:4] == got[1][:4] == SPIRV_MAGIC
    # rim has no noise tables: the HLSL's compute shader is the SPIR-V's (remembered), the MSL's function
    # form a fragment shader (its harness): 3 shaders, 2 runs
    assert runs["alone"].count("glslangValidator") == 3 and runs["together"].count("glslangValidator") == 2
    assert runs["together"].count("spirv-val") == runs["alone"].count("spirv-val") == 3


def test_shaders_compiled_together_that_glslang_refuses_name_the_shader():
    """A run over several stages that fails leaves each to a run of its own:
    the refused one's error is the one a run of its own gives."""
    from matc.backends.shaders.spirv import compile_spirv, compile_spirv_many
    need("glslangValidator", "spirv-val")
    good = "#version 450\nlayout(local_size_x = 1) in;\nvoid main()\n{\n}\n"
    bad = "#version 450\nlayout(location = 0) out vec4 c;\nvoid main()\n{\n    c = vec3(1.0);\n}\n"
    with pytest.raises(MatcError) as alone:
        compile_spirv(bad, "fragment", "spirv")
    with pytest.raises(MatcError) as together:
        compile_spirv_many([(good, "compute", "spirv"), (bad, "fragment", "spirv")])
    assert together.value.diagnostics[0].message == alone.value.diagnostics[0].message
    assert "glslangValidator refused the shader" in alone.value.diagnostics[0].message
    assert compile_spirv_many([(good, "compute", "spirv")])[(good, "compute")][:4] == SPIRV_MAGIC
