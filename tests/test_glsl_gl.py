"""The GLSL back-end against real GLSL tools: every stdlib material and every
golden program through glslangValidator for each version and stage, then the
compute forms executed on the OpenGL driver (Mesa llvmpipe through EGL here)
and compared with the float32 evaluator on the same points, on ordinary and
on extreme inputs.  Tests that need GL skip cleanly without a context.

Agreement (assert_close): |gl - evaluator| <= 1e-5 * max(1, |evaluator|)
wherever the evaluator is finite, so GL never turns a finite value into NaN
or inf.  Where the evaluator is NaN or inf, GL may differ: GLSL does not
promise IEEE NaN and infinity arithmetic, and drivers fold x * 0.0 to 0.0
(see matc-glsl(7)).  test_non_finite_classes_where_glsl_keeps_them checks the
cases that do carry through on llvmpipe."""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import cli_support
from glsl_support import (GLSLANG, STAGE, accepted_in_one_run, assert_glslang_stages_ok, function_harness, functions_harness,
                          require_gl)
from matc.backends.glsl import FORMS, VERSIONS, emit_glsl
from matc.compiler import compile_paths
from matc.ir.context import BakeContext, Environment, LightSource
from matc.engines.evaluate import evaluate, plane_points
from matc.ir.fragments import FragmentType, Geometry, Material, Program, Texture

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat") if p.name != "common.mat")
TOL = 1e-5


def _stdlib(path) -> Program:
    res = compile_paths([str(path)])
    assert res.program is not None, res.diagnostics
    return res.program


@functools.lru_cache(maxsize=None)
def _golden_programs() -> dict[str, Program]:
    """Every golden program: the wire goldens, and the golden .mat and JSON files."""
    from test_wire import golden_programs
    out = {name: prog for name, (prog, _) in golden_programs().items()}
    golden = ROOT / "tests" / "golden"
    for kind, pattern in (("glsl", "glsl/*.mat"), ("import", "import/*.mat"), ("json", "json/*.json")):
        for p in sorted(golden.glob(pattern)):
            out[f"{kind}-{p.stem}"] = _stdlib(p)
    return out


def _forms(version):
    return [f for f in FORMS if not (f in ("compute", "points") and int(version) < 430)]


def _layer_context(program: Program) -> BakeContext:
    """The default context, plus every geometry layer the program reads (as the
    position) so the compute form can be written."""
    from matc.ir.context import DEFAULT_LAYERS
    names = {l for m in program.materials for f in m.fragments.values() if isinstance(f, Geometry)
             for l in (f.layer_r, f.layer_g, f.layer_b) if l}
    return BakeContext(layers={**{n: "position" for n in names}, **DEFAULT_LAYERS})


def _shaders(program: Program, version: str) -> dict:
    """{stage: sources}: every function in the harness, and each output side's complete shaders."""
    ctx = _layer_context(program)
    res = emit_glsl(program, version=version, form="functions")
    names = [f["name"] for f in res.interface["functions"]]
    by_stage = {"frag": [functions_harness(res.source, version, names)], "comp": []}
    for f in res.interface["functions"]:
        for form in _forms(version):
            if form == "functions" or (form == "fragment" and f["side"] == "back"):
                continue        # the fragment form draws both sides of the output
            res = emit_glsl(program, version=version, form=form, material=f["material"],
                            output=f["output"], side=f["side"], context=ctx)
            if form == "function":
                by_stage["frag"].append(function_harness(res.source, version, res.interface["function"]))
            else:
                by_stage[STAGE[form]].append(res.source)
    return by_stage


#: the programs whose shaders go through glslang together (a run's start, the
#: built-in tables of each #version, costs about 0.1 CPU s, more than most
#: programs' shaders); a test makes its group's, so that an xdist worker that
#: runs a few of these tests makes a group's shaders, not every program's
GROUP = 8


def _programs(family: str) -> dict:
    """{name: a function making the program} of the stdlib or the golden programs, in the tests' order."""
    if family == "stdlib":
        return {p.stem: functools.partial(_stdlib, p) for p in STDLIB}
    return {name: functools.partial(_golden_programs().__getitem__, name) for name in sorted(_golden_programs())}


@functools.lru_cache(maxsize=None)
def _group(family: str, k: int) -> tuple[dict, frozenset]:
    """({(name, version): its shaders}, those glslang accepted) of the k-th
    GROUP programs of ``family`` at every version, all in one
    glslangValidator run.  A case whose shaders cannot be made is left to its test."""
    cases: dict = {}
    if GLSLANG is None:
        return cases, frozenset()
    for name, program in list(_programs(family).items())[k * GROUP:(k + 1) * GROUP]:
        for version in VERSIONS:
            try:
                cases[(name, version)] = _shaders(program(), version)
            except Exception:       # noqa: BLE001 - the test makes them again and fails with the reason
                continue
    return cases, accepted_in_one_run((stage, src) for by_stage in cases.values()
                                      for stage, sources in by_stage.items() for src in sources)


def _pass_glslang(family: str, name: str, version: str):
    """The program's shaders through glslang: passed where its group's run
    was clean, else (or where they could not be made there) in a run of
    their own, which names the culprit."""
    cases, accepted = _group(family, list(_programs(family)).index(name) // GROUP)
    by_stage = cases.get((name, version)) or _shaders(_programs(family)[name](), version)
    assert_glslang_stages_ok(by_stage, accepted)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
@pytest.mark.slow
def test_stdlib_passes_glslang(path, version):
    _pass_glslang("stdlib", path.stem, version)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", sorted(_golden_programs()))
@pytest.mark.slow
def test_golden_programs_pass_glslang(name, version):
    _pass_glslang("golden", name, version)


# --------------------------------------------------------------------------- images for bitmaps


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """A small RGBA float image with distinct texels (and NaN-free), and a grey one."""
    import OpenImageIO as oiio
    d = tmp_path_factory.mktemp("img")
    rng = np.random.default_rng(7)
    out = {}
    # odd sizes for bitmaps; environments are latitude-longitude, twice as wide as high (E703 otherwise)
    for name, shape, chans in (("rgba", (5, 7, 4), ("R", "G", "B", "A")), ("grey", (3, 4, 1), ("Y",)),
                               ("env_rgba", (5, 10, 4), ("R", "G", "B", "A")), ("env_grey", (3, 6, 1), ("Y",))):
        px = rng.uniform(-2, 3, shape).astype(np.float32)
        path = str(d / f"{name}.exr")
        spec = oiio.ImageSpec(shape[1], shape[0], shape[2], "float")
        spec.channelnames = chans
        o = oiio.ImageOutput.create(path)
        assert o.open(path, spec) and o.write_image(px)
        o.close()
        out[name] = path
    return out


def _context_for(program: Program, images, **kw) -> BakeContext:
    nodes = {f.bitmap for m in program.materials for f in m.fragments.values() if isinstance(f, Texture)}
    return BakeContext(bitmaps={n: images["rgba" if i % 2 == 0 else "grey"] for i, n in enumerate(sorted(nodes))},
                       **kw)


def _sides(program: Program):
    for m in program.materials:
        last = {}
        for _, o in m.outputs():
            last[o.label] = o
        for label, o in last.items():
            for side in ("front", "back"):
                if getattr(o, side) is not None:
                    yield m, label, side


def assert_close(got, ref, what=""):
    """The documented agreement: finite within TOL (relative above 1), the
    same non-finite class elsewhere (llvmpipe)."""
    got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
    fin = np.isfinite(ref)
    with np.errstate(all="ignore"):
        err = np.abs(got - ref) / np.maximum(1.0, np.abs(ref))
    bad = fin & ~(err <= TOL)
    # GL never makes NaN or inf where the evaluator is finite.  Where the
    # evaluator is not finite, GL need not be, nor of the same class: drivers
    # (Mesa too, even in precise code) fold x * 0.0 to 0.0 for a compile-time
    # 0, where IEEE gives NaN for x = inf or NaN; see matc-glsl(7).
    bad |= ~np.isfinite(got) & fin
    if bad.any():
        idx = np.argwhere(bad)[:5]
        rows = [f"  at {tuple(i)}: gl {got[tuple(i)]!r} evaluator {ref[tuple(i)]!r}" for i in idx]
        pytest.fail(f"{what}: {int(bad.sum())} values disagree\n" + "\n".join(rows))
    return float(np.max(np.where(fin, err, 0.0), initial=0.0))


# --------------------------------------------------------------------------- execution


CONTEXTS = {
    "default": {},
    "sky+point": dict(environment=Environment("sky"), time=0.25,
                      lights=(LightSource("point", (0.3, 0.8, 1.5), (1.0, 0.7, 0.4)),
                              LightSource("directional", (0.6, 0.0, 0.8), (0.2, 0.3, 0.5)))),
    "tilted-b": dict(normal=(0.3, -0.2, 0.9), view=(-0.4, 0.1, 0.9), alternative="b",
                     animations={"pulse": (0.3, 0.6, 0.9)}),
}


@pytest.mark.parametrize("ctxname", sorted(CONTEXTS))
@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
@pytest.mark.gl
@pytest.mark.slow
def test_stdlib_on_gl_matches_evaluator(path, ctxname, images):
    require_gl()
    from matc.engines.gl_compute import bake_image_gl, evaluate_gl
    program = _stdlib(path)
    ctx = _context_for(program, images, **CONTEXTS[ctxname])
    for m, label, side in _sides(program):
        w, h = 37, 23        # not a multiple of the work group: edge invocations must not write
        pts = plane_points(w, h, context=ctx, side=side)
        ref = evaluate(m, label, side, points=pts, context=ctx, dtype=np.float32)
        got = evaluate_gl(m, label, side, points=pts, context=ctx)
        assert_close(got, ref, f"{m.name} {label} {side} (points form)")
        img = bake_image_gl(m, label, side, width=w, height=h, context=ctx)
        assert_close(img, ref.reshape(h, w, 3), f"{m.name} {label} {side} (compute form)")


def _extreme_points(n_extra: int = 0, seed: int = 3):
    """Surface points at the extremes: NaN, +-inf, +-0, subnormals, the float32
    limits, huge coordinates for noise, plus ordinary ones."""
    vals = np.array([0.0, -0.0, 1.0, -1.0, 0.5, np.nan, np.inf, -np.inf, 1e-45, -1e-45, 1.1754944e-38,
                     3.4028235e38, -3.4028235e38, 1e7, -1e7, 16777217.0, 1e30, 255.99998, 256.0, 0.1],
                    dtype=np.float32)
    rng = np.random.default_rng(seed)
    k = len(vals)
    n = k * k + n_extra
    a = np.concatenate([np.repeat(vals, k), rng.choice(vals, n_extra)])
    b = np.concatenate([np.tile(vals, k), rng.uniform(-3, 3, n_extra).astype(np.float32)])
    c = np.concatenate([np.tile(vals[::-1], k), rng.choice(vals, n_extra)])
    u = b
    return {"u": u, "v": a, "position": (a, b, c), "normal": (b, c, a), "eye": (c, a, b),
            "view": (a, c, b)}, n


@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
@pytest.mark.gl
@pytest.mark.slow
def test_stdlib_on_gl_matches_evaluator_at_extremes(path, images):
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    program = _stdlib(path)
    pts, n = _extreme_points(200)
    for ctxname in ("default", "sky+point"):
        ctx = _context_for(program, images, **CONTEXTS[ctxname])
        for m, label, side in _sides(program):
            ref = evaluate(m, label, side, points=pts, context=ctx, dtype=np.float32)
            got = evaluate_gl(m, label, side, points=pts, context=ctx)
            assert_close(got, ref, f"{m.name} {label} {side} {ctxname}")


@pytest.mark.parametrize("name", sorted(_golden_programs()))
@pytest.mark.gl
def test_golden_programs_on_gl(name, images):
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    program = _golden_programs()[name]
    pts, n = _extreme_points(100)
    ctx = _context_for(program, images, environment=Environment("sky"))
    layers = {f"layer:{l}": (pts["position"][0], pts["position"][1], pts["position"][2])
              for m in program.materials for f in m.fragments.values() if isinstance(f, Geometry)
              for l in (f.layer_r, f.layer_g, f.layer_b) if l}
    pts = {**pts, **layers}
    for m, label, side in _sides(program):
        ref = evaluate(m, label, side, points=pts, context=ctx, dtype=np.float32)
        got = evaluate_gl(m, label, side, points=pts, context=ctx)
        assert_close(got, ref, f"{name}: {m.name} {label} {side}")


@pytest.mark.gl
def test_environment_image_and_irradiance(images, tmp_path):
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    src = tmp_path / "e.mat"
    src.write_text("material env {\n output color(front: reflection(falloff: 0.3) + "
                   "transparency(ior: 1.4) + light(ambient))\n}\n")
    program = _stdlib(src)
    (m,) = program.materials
    for img in ("env_rgba", "env_grey"):
        ctx = BakeContext(environment=Environment("image", file=images[img]))
        pts, n = _extreme_points(400)
        pts = {**pts, "normal": (np.float32(0.0), np.float32(0.6), np.float32(0.8)),
               "eye": (np.full_like(pts["eye"][0], np.float32(0.48)), np.float32(0.6), np.float32(0.64))}
        ref = evaluate(m, "color", "front", points=pts, context=ctx)
        got = evaluate_gl(m, "color", "front", points=pts, context=ctx)
        assert_close(got, ref, f"environment image {img}")


# --------------------------------------------------------------------------- random graphs

def _layer_names(m: Material):
    return {l for f in m.fragments.values() if isinstance(f, Geometry)
            for l in (f.layer_r, f.layer_g, f.layer_b) if l}


_RANDOM_IMAGES: dict = {}


def _random_images():
    """Images for random graphs (hypothesis cannot take function fixtures)."""
    if not _RANDOM_IMAGES:
        import tempfile
        import OpenImageIO as oiio
        d = tempfile.mkdtemp(prefix="matc-glsl-")
        px = np.random.default_rng(11).uniform(-1, 2, (4, 6, 4)).astype(np.float32)
        path = str(Path(d) / "rand.exr")
        spec = oiio.ImageSpec(6, 4, 4, "float")
        o = oiio.ImageOutput.create(path)
        assert o.open(path, spec) and o.write_image(px)
        o.close()
        _RANDOM_IMAGES["rgba"] = path
    return _RANDOM_IMAGES["rgba"]


_TEXTURE_LAYERS = ("color_r", "color_g", "color_b", "color_a", "")


@st.composite
def _graphs(draw):
    """Random acyclic graphs with extreme constants; texture layers are ones
    an RGBA bitmap has (evaluator and GLSL both refuse others)."""
    import dataclasses
    from strategies import materials, extreme_floats
    floats = st.one_of(extreme_floats(), st.floats(-4, 4))
    m = draw(materials(10, floats=floats))
    frags = {}
    for i, f in m.fragments.items():
        if isinstance(f, Texture):
            f = dataclasses.replace(f, **{k: draw(st.sampled_from(_TEXTURE_LAYERS))
                                          for k in ("layer_r", "layer_g", "layer_b")})
        frags[i] = f
    return m.with_fragments(frags)


def _constant_ramp_reached(m: Material, label: str, side: str, ctx) -> bool:
    """Whether the side reads a ramp whose mapping has no surface input.  The
    GLSL writes the folder's (float64) value there; the float32 evaluator
    compares part of the way in float32 and can pick another segment when
    positions collapse in float32 (a difference between evaluator and
    folder, reported; -O1 folds such ramps away)."""
    from matc.engines.evaluate import needed, output_root, reads
    from matc.ir.fragments import Ramp
    from matc.diagnostics import MatcError
    try:
        order = needed(m, output_root(m, label, side), ctx)
    except MatcError:
        return False
    constant = set()
    for fid in order:
        f = m.fragments[fid]
        ins = reads(f, fid, ctx)
        if f.TYPE in (FragmentType.BLENDER, FragmentType.CLAMP, FragmentType.MATRIX, FragmentType.RAMP) \
                and all(r in constant for r in ins):
            if isinstance(f, Ramp):
                return True
            constant.add(fid)
    return False


def check_random_graph(m: Material, seed: int):
    """evaluate_gl agrees with evaluate on ``m`` at extreme and random points,
    or refuses it with the same diagnostic codes (bench/fuzz_glsl.py runs this
    many more times)."""
    from matc.diagnostics import MatcError
    from matc.engines.gl_compute import evaluate_gl
    pts, n = _extreme_points(60, seed)
    rng = np.random.default_rng(seed)
    for l in _layer_names(m):
        pts[f"layer:{l}"] = tuple(rng.choice(pts["v"], n) for _ in range(3))
    nodes = {f.bitmap for f in m.fragments.values() if isinstance(f, Texture)}
    ctx = BakeContext(bitmaps={n: _random_images() for n in nodes}, environment=Environment("sky"),
                      lights=(LightSource("point", (0.5, 0.5, 2.0), (1.0, 0.9, 0.8)),))
    for mm, label, side in _sides(Program((m,))):
        if _constant_ramp_reached(mm, label, side, ctx):
            continue
        try:
            ref = evaluate(mm, label, side, points=pts, context=ctx, dtype=np.float32)
        except MatcError as e:
            # a graph the evaluator refuses (a link to an output): so does GLSL
            with pytest.raises(MatcError) as g:
                evaluate_gl(mm, label, side, points=pts, context=ctx)
            assert [d.code for d in g.value.diagnostics] == [d.code for d in e.diagnostics]
            continue
        got = evaluate_gl(mm, label, side, points=pts, context=ctx)
        assert_close(got, ref, f"{label} {side}")


@given(_graphs(), st.integers(0, 2 ** 16))
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@pytest.mark.gl
@pytest.mark.slow
def test_random_graphs_on_gl_match_evaluator(m, seed):
    require_gl()
    check_random_graph(m, seed)


# --------------------------------------------------------------------------- the bake engine


@pytest.mark.parametrize("path", [p for p in STDLIB if p.stem in ("marble", "wood", "glass")],
                         ids=lambda p: p.stem)
@pytest.mark.gl
def test_bake_engine_gl_matches_numpy(path):
    require_gl()
    from matc.engines.bands import BakeSettings, bake_array
    (m,) = _stdlib(path).materials
    for samples in (1, 4):
        s = BakeSettings(width=40, height=30, samples=samples)
        a = bake_array(m, s)
        b = bake_array(m, dataclasses.replace(s, engine="gl"), band_points=40 * 7 * samples)
        assert_close(b, a, f"{m.name} samples={samples}")


def test_bake_engine_gl_refuses_float64():
    from matc.engines.bands import BakeSettings, bake_array
    from matc.diagnostics import MatcError
    (m,) = _stdlib(STDLIB[0]).materials
    with pytest.raises(MatcError) as e:
        bake_array(m, BakeSettings(width=4, height=4, engine="gl", precision="float64"))
    assert "float32" in e.value.diagnostics[0].message


# --------------------------------------------------------------------------- what does carry through

CARRY = """
material carry {
    g = geometry("a", "b", "c")
    output color(front: ramp(g, channel: red, mode: smooth) { 0: #000000  1: #ffffff },
                 back: min(g, 0.5) + max(g, -0.5))
    output displacement(front: noise(perlin, g), back: noise(point_signed, g))
    output audio(front: 1 / g, back: g - g)
    output particles(front: texture(3, g, filtered: true), back: clamp(g, 0, 1))
}
"""


@pytest.mark.gl
def test_non_finite_classes_where_glsl_keeps_them(tmp_path, images):
    """What matc's own NaN handling guarantees on llvmpipe: NaN and +-inf in
    the inputs come out of ramps, clamps, noise, textures, division and
    subtraction with the evaluator's class (NaN, +inf, -inf) exactly."""
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    src = tmp_path / "carry.mat"
    src.write_text(CARRY)
    (m,) = _stdlib(src).materials
    vals = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 0.5, 1e-45, 3.4e38], dtype=np.float32)
    a, b = np.repeat(vals, len(vals)), np.tile(vals, len(vals))
    pts = {"u": a, "v": b, "position": (a, b, a), "normal": (0.0, 0.0, 1.0), "eye": (0.0, 0.0, 1.0),
           "view": (0.0, 0.0, 1.0), "layer:a": a, "layer:b": b, "layer:c": (b, a, b)}
    ctx = BakeContext(bitmaps={3: images["rgba"]})
    for label in ("color", "displacement", "audio", "particles"):
        for side in ("front", "back"):
            ref = evaluate(m, label, side, points=pts, context=ctx)
            got = evaluate_gl(m, label, side, points=pts, context=ctx)
            assert_close(got, ref, f"{label} {side}")
            assert np.array_equal(np.isnan(got), np.isnan(ref)), (label, side)
            inf = np.isinf(ref)
            assert np.array_equal(got[inf], ref[inf]), (label, side)
            assert (~np.isfinite(ref)).any() or label == "particles"


@pytest.mark.gl
@pytest.mark.slow
def test_cli_bake_engine_gl(tmp_path):
    require_gl()
    import OpenImageIO as oiio
    out = {}
    for engine in ("numpy", "gl"):
        path = tmp_path / f"{engine}.exr"
        r = cli_support.matc("bake", ROOT / "matc" / "data" / "stdlib_materials" / "wood.mat", "--size", "48x32", "--engine", engine,
                             "--pixel-type", "float", "-o", path, "--quiet", text=True)
        assert r.returncode == 0, r.stderr
        buf = oiio.ImageBuf(str(path))
        out[engine] = buf.get_pixels(oiio.FLOAT)
    assert out["gl"].shape == (32, 48, 3)
    assert_close(out["gl"], out["numpy"], "matc bake --engine gl")


# --------------------------------------------------------------------------- the fragment form, drawn

def _vertex_shader(version: str, inputs) -> str:
    """One GL point per surface point: each fragment gets its vertex's values
    unchanged (a point has nothing to interpolate)."""
    lines = [f"#version {version} core", "in vec2 harness_clip;"]
    body = ["    gl_Position = vec4(harness_clip, 0.0, 1.0);", "    gl_PointSize = 1.0;"]
    for k, item in enumerate(inputs):
        lines.append(f"in {item['type']} harness_{item['member']};")
        loc = f"layout(location = {item['location']}) " if item["location"] is not None else ""
        lines.append(f"{loc}out {item['type']} {item['name']};")
        body.append(f"    {item['name']} = harness_{item['member']};")
    return "\n".join(lines + ["void main()", "{", *body, "}", ""])


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["marble", "glass", "toon"])
@pytest.mark.gl
def test_fragment_form_draws_the_evaluator_values(name, version):
    require_gl()
    from matc.engines.gl_compute import _records, gl_context
    program = _stdlib(ROOT / "matc" / "data" / "stdlib_materials" / f"{name}.mat")
    (m,) = program.materials
    ctx = BakeContext()
    res = emit_glsl(program, version=version, form="fragment", context=ctx)
    inputs = res.interface["fragment"]["inputs"]
    gl = gl_context()
    prog = gl.program(vertex_shader=_vertex_shader(version, inputs), fragment_shader=res.source)
    for u in res.interface["uniforms"]:          # what the initialisers say, set as an engine would
        if u["value"] is not None and u["name"] in prog:
            v = u["value"]
            prog[u["name"]].value = [tuple(x) for x in v] if u["array"] else (tuple(v) if isinstance(v, list) else v)
    w, h = 29, 17
    pts = plane_points(w, h, context=ctx)
    ref = evaluate(m, "color", "front", points=pts, context=ctx)
    layers = {l["member"]: l["layer"] for l in res.interface["layers"]}
    layout = [{"member": i["member"], "floats": 3, "layer": layers.get(i["member"])} for i in inputs]
    rec = _records(m, pts, ctx, layout, w * h)
    i = np.arange(w * h)
    clip = np.stack([((i % w) + 0.5) / w * 2 - 1, ((i // w) + 0.5) / h * 2 - 1], axis=1).astype(np.float32)
    vbo = gl.buffer(np.concatenate([clip, rec], axis=1).astype(np.float32).tobytes())
    # attributes the material does not read are compiled out: skip their bytes
    used = [f"harness_{item['member']}" in prog for item in inputs]
    names = ["harness_clip"] + [f"harness_{item['member']}" for item, u in zip(inputs, used) if u]
    fmt = "2f " + " ".join("3f" if u else "12x" for u in used)
    attrs = [(vbo, fmt, *names)]
    vao = gl.vertex_array(prog, attrs)
    tex = gl.texture((w, h), 4, dtype="f4")
    fbo = gl.framebuffer(color_attachments=[tex])
    try:
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        import moderngl
        vao.render(moderngl.POINTS)
        got = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype=np.float32).reshape(h * w, 4)
    finally:
        for o in (vao, vbo, fbo, tex, prog):
            o.release()
    assert np.all(got[:, 3] == 1.0), "every point drew"
    assert_close(got[:, :3], ref, f"{name} fragment form {version}")


# --------------------------------------------------------------------------- noise, directly

@pytest.mark.parametrize("kind", [0, 1, 2, 3])
@pytest.mark.gl
def test_noise_matches_noise_module_everywhere(kind):
    """The four noise types against matc.engines.noise in float32, at coordinates of
    every sign and magnitude (the lattice wraps, the cell index of negative
    coordinates, 1e7 and beyond where float32 has no fraction left)."""
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    from matc.ir.fragments import Noise, NoiseType, Output, View
    from matc.engines.noise import noise_value
    rng = np.random.default_rng(kind)
    n = 20000
    pts3 = np.concatenate([rng.uniform(-300, 300, (n, 3)), rng.uniform(-1e8, 1e8, (n // 4, 3)),
                           rng.standard_normal((n // 4, 3)) * 10.0 ** rng.integers(-40, 38, (n // 4, 3)),
                           [[np.nan, 0, 0], [np.inf, 1, 2], [3.4e38, -3.4e38, 1e-45], [-1e-45, -0.0, 255.99998]]]
                          ).astype(np.float32)
    m = Material("n", {1: View(), 2: Noise(NoiseType(kind), 1), 3: Output("color", 2)})
    pts = {"u": pts3[:, 0], "v": pts3[:, 1], "position": (0.0, 0.0, 0.0), "normal": (0.0, 0.0, 1.0),
           "eye": (0.0, 0.0, 1.0), "view": pts3}
    got = evaluate_gl(m, points=pts)
    ref = noise_value(kind, pts3[:, 0], pts3[:, 1], pts3[:, 2], np.float32)
    assert_close(got[:, 0], ref, f"noise type {kind}")
    assert np.array_equal(np.isnan(got[:, 0]), np.isnan(ref))
    fin = np.isfinite(ref)
    assert (got[fin, 0] == ref[fin]).mean() > 0.999, "bit for bit, nearly everywhere"
