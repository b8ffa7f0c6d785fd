"""``--engine wgpu``: the WGSL compute and points forms on a WebGPU device
(Mesa's lavapipe here) against the float32 evaluator, as tests/test_glsl_gl.py
runs GLSL on llvmpipe: the documented agreement with the evaluator
(assert_close), and bit for bit the evaluator wherever the GL engine is,
where GL runs (the same recording, both languages pinned to the same IEEE
operations; WGSL also where GL's driver folds x * 0.0); every
stdlib material, the extreme-value set and random graphs.  Then the bake
engine: the same bits as numpy in any bands, split to any limits, and what a
missing wgpu or adapter says."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from cli_support import matc
from matc.compiler import compile_paths
from matc.diagnostics import MatcError
from matc.engines.bands import BakeSettings, bake_array, resolve_engine
from matc.engines.evaluate import evaluate, plane_points
from matc.ir.context import BakeContext
from matc.ir.fragments import Program, Texture
from test_glsl_gl import (CARRY, CONTEXTS, _constant_ramp_reached, _context_for, _extreme_points, _graphs,
                          _layer_names, _random_images, _sides, _stdlib, assert_close)
from wgsl_support import require_wgpu

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat") if p.name != "common.mat")
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
#: CI's share of the stdlib in the quick tier (the slow tier runs them all)
QUICK = ("marble", "glass", "wood", "toon")

pytestmark = pytest.mark.wgpu


def bits(a):
    a = np.ascontiguousarray(a, dtype=np.float32)
    return np.where(np.isnan(a), np.float32("nan"), a).view(np.uint32)     # one NaN: payloads are free


def _gl_or_none():
    from matc.engines.gl_compute import gl_refusal
    return None if gl_refusal() is not None else __import__("matc.engines.gl_compute", fromlist=["x"])


def agree(m, label, side, pts, ctx, what):
    """wgpu within the documented agreement of the evaluator, and GL's bits where GL runs."""
    from matc.engines.wgpu_compute import evaluate_wgpu
    ref = evaluate(m, label, side, points=pts, context=ctx, dtype=np.float32)
    got = evaluate_wgpu(m, label, side, points=pts, context=ctx)
    assert_close(got, ref, f"{what} (wgpu)")
    gl = _gl_or_none()
    if gl is not None:
        # bit for bit the evaluator wherever GL is (and beyond: GL's drivers fold
        # x * 0.0 to 0.0 even in precise code; the WGSL pins that too)
        gl_exact = bits(gl.evaluate_gl(m, label, side, points=pts, context=ctx)) == bits(ref)
        wrong = gl_exact & (bits(got) != bits(ref))
        assert not wrong.any(), f"{what}: {int(wrong.sum())} values where GL has the evaluator's bits and wgpu not"
    return got, ref


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    from test_glsl_gl import images as make
    return make.__wrapped__(tmp_path_factory)


def _stdlib_params():
    return [pytest.param(p, marks=() if p.stem in QUICK else pytest.mark.slow, id=p.stem) for p in STDLIB]


@pytest.mark.parametrize("path", _stdlib_params(), scope="module")
def test_stdlib_on_wgpu_matches_evaluator_and_gl(path, images):
    require_wgpu()
    from matc.engines.wgpu_compute import bake_image_wgpu
    program = _stdlib(path)
    for ctxname in sorted(CONTEXTS):
        ctx = _context_for(program, images, **CONTEXTS[ctxname])
        for m, label, side in _sides(program):
            w, h = 37, 23        # not a multiple of the work group: edge invocations must not write
            pts = plane_points(w, h, context=ctx, side=side)
            got, ref = agree(m, label, side, pts, ctx, f"{m.name} {label} {side} {ctxname}")
            img = bake_image_wgpu(m, label, side, width=w, height=h, context=ctx)
            assert np.array_equal(bits(img), bits(got.reshape(h, w, 3))), "compute and points forms differ"


@pytest.mark.parametrize("count", [0, 1, 3, 8])
def test_the_light_loop_runs_as_many_times_as_there_are_lights(count):
    """The WGSL light loop tests after its body, inside a test before the
    first pass (dialect.Wgsl.count_loop): no light, the most there may be
    (8), and counts between give the evaluator's bits, in both forms (a loop
    that left early would not; one pass too many reads a light slot the
    engine fills with zeros, or with 8 lights none: the bound stops it)."""
    from matc.ir.context import LightSource
    require_wgpu()
    from matc.engines.wgpu_compute import bake_image_wgpu
    lights = tuple(LightSource("point" if k % 2 else "directional", (0.1 * k, 0.3, 0.9 + 0.1 * k),
                               (0.2 + 0.1 * k, 0.5, 0.3)) for k in range(count))
    ctx = BakeContext(lights=lights)
    (m,) = _stdlib(MARBLE).materials
    w, h = 19, 11
    pts = plane_points(w, h, context=ctx)
    got, ref = agree(m, "color", "front", pts, ctx, f"{count} lights")
    assert np.array_equal(bits(got), bits(ref)), f"{count} lights: not the evaluator's bits"
    img = bake_image_wgpu(m, "color", "front", width=w, height=h, context=ctx)
    assert np.array_equal(bits(img), bits(ref.reshape(h, w, 3))), f"{count} lights: the compute form differs"


@pytest.mark.parametrize("ctxname", ["default", "sky+point", "image", "no light"])
def test_fixed_scene_values_give_the_bits_the_scene_read_gives(ctxname, images):
    """The engine fixes the environment kind and the light count through the
    WGSL overrides (wgpu_compute.fixed_constants): the same bits as the
    shader reading them from the scene (overrides unset, as another engine
    leaves them) and as the evaluator, for every kind of environment."""
    from matc.engines.wgpu_compute import evaluate_wgpu, fixed_constants
    from matc.backends.wgsl import emit_wgsl
    from matc.ir.context import Environment
    require_wgpu()
    kw = {"image": dict(environment=Environment("image", file=images["env_rgba"])),
          "no light": dict(lights=())}.get(ctxname, CONTEXTS.get(ctxname))
    program = _stdlib(MARBLE)
    ctx = _context_for(program, images, **kw)
    (m,) = program.materials
    res = emit_wgsl(program, form="points", material=m.name, context=ctx)
    fixed = fixed_constants(res.interface)
    assert fixed == {"matc_fixed_env_kind": {"uniform": 0, "sky": 1, "image": 2}[ctx.environment.kind],
                     "matc_fixed_light_count": len(ctx.lights)}
    pts = plane_points(19, 11, context=ctx)
    ref = bits(evaluate(m, "color", "front", points=pts, context=ctx, dtype=np.float32))
    for fix in (True, False):
        got = evaluate_wgpu(m, "color", "front", points=pts, context=ctx, fix_scene=fix)
        assert np.array_equal(bits(got), ref), f"{ctxname}, fixed {fix}: not the evaluator's bits"


@pytest.mark.parametrize("path", _stdlib_params(), scope="module")
def test_stdlib_on_wgpu_at_extremes(path, images):
    require_wgpu()
    program = _stdlib(path)
    pts, _ = _extreme_points(200)
    for ctxname in ("default", "sky+point"):
        ctx = _context_for(program, images, **CONTEXTS[ctxname])
        for m, label, side in _sides(program):
            agree(m, label, side, pts, ctx, f"{m.name} {label} {side} {ctxname} extremes")


def test_non_finite_classes_carry_through_as_on_gl(tmp_path, images):
    """NaN and +-inf in the inputs come out of ramps, clamps, noise, textures,
    division and subtraction with the evaluator's class, as GLSL's do."""
    require_wgpu()
    from matc.engines.wgpu_compute import evaluate_wgpu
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
            got = evaluate_wgpu(m, label, side, points=pts, context=ctx)
            assert_close(got, ref, f"{label} {side}")
            assert np.array_equal(np.isnan(got), np.isnan(ref)), (label, side)
            inf = np.isinf(ref)
            assert np.array_equal(got[inf], ref[inf]), (label, side)


def check_random_graph(m, seed: int):
    """agree() on ``m`` at extreme and random points, or the same refusal
    (bench/fuzz_wgsl.py runs this 500 times)."""
    from matc.engines.wgpu_compute import evaluate_wgpu
    pts, n = _extreme_points(60, seed)
    rng = np.random.default_rng(seed)
    for l in _layer_names(m):
        pts[f"layer:{l}"] = tuple(rng.choice(pts["v"], n) for _ in range(3))
    nodes = {f.bitmap for f in m.fragments.values() if isinstance(f, Texture)}
    from matc.ir.context import Environment, LightSource
    ctx = BakeContext(bitmaps={k: _random_images() for k in nodes}, environment=Environment("sky"),
                      lights=(LightSource("point", (0.5, 0.5, 2.0), (1.0, 0.9, 0.8)),))
    for mm, label, side in _sides(Program((m,))):
        if _constant_ramp_reached(mm, label, side, ctx):
            continue
        try:
            evaluate(mm, label, side, points=pts, context=ctx, dtype=np.float32)
        except MatcError as e:
            with pytest.raises(MatcError) as g:
                evaluate_wgpu(mm, label, side, points=pts, context=ctx)
            assert [d.code for d in g.value.diagnostics] == [d.code for d in e.diagnostics]
            continue
        agree(mm, label, side, pts, ctx, f"{label} {side}")


@given(_graphs(), __import__("hypothesis").strategies.integers(0, 2 ** 16))
@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
def test_random_graphs_on_wgpu(m, seed):
    require_wgpu()
    check_random_graph(m, seed)


# --------------------------------------------------------------------------- the bake engine


def test_the_pipelines_kept_are_the_most_recently_used(compiled, tmp_path, monkeypatch):
    """At its bound the engine lets the least recently used pipeline go, not
    all of them (a run over many materials made a material's pipelines again
    where a clearing fell among them); one used again is the newest."""
    require_wgpu()
    from matc.engines import wgpu_compute
    from matc.engines.wgpu_compute import evaluate_wgpu
    monkeypatch.setattr(wgpu_compute, "_PIPELINES", {})
    monkeypatch.setattr(wgpu_compute, "_KEPT_PIPELINES", 1)      # two kept
    pts, made = plane_points(3, 2), {}
    for name, grey in (("a", 0.25), ("b", 0.5), ("a", 0.25), ("c", 0.75)):
        m = compiled(f"material {name} {{ output color(front: {grey}) }}\n", tmp_path, f"{name}.mat")
        before = list(wgpu_compute._PIPELINES)
        got = evaluate_wgpu(m, "color", "front", points=pts, context=BakeContext())
        assert np.all(got == np.float32(grey)), name
        made.setdefault(name, [k for k in wgpu_compute._PIPELINES if k not in before])
    assert [len(keys) for keys in made.values()] == [1, 1, 1]
    assert list(wgpu_compute._PIPELINES) == made["a"] + made["c"]       # b, the least recently used, went


@pytest.mark.parametrize("samples", [1, 4])
def test_wgpu_and_numpy_bake_the_same_bits_in_any_bands(compiled_file, samples):
    require_wgpu()
    m = compiled_file(MARBLE)
    s = BakeSettings(width=53, height=37, samples=samples)
    want = bake_array(m, s)
    for band_points in (None, 53 * samples * 5, 1):      # the engine's own, 5 rows, 1 row
        got = bake_array(m, dataclasses.replace(s, engine="wgpu"), band_points=band_points)
        assert np.array_equal(bits(got), bits(want)), (samples, band_points)


@pytest.mark.parametrize("samples", [1, 4])
def test_wgpu_splits_its_work_to_any_limits(compiled_file, monkeypatch, samples):
    """Images, work group counts, storage bindings and buffers far below
    WebGPU's minimums: tiles across and down, chunks of points; the same bits."""
    require_wgpu()
    from matc.engines import wgpu_device
    small = wgpu_device.WgpuLimits(texture=16, groups=3, storage=2048, buffer=4096)
    monkeypatch.setattr(wgpu_device, "wgpu_limits", lambda: small)
    assert len(wgpu_device.image_tiles(53, 37)) == 4 * 3       # 16 wide (the texture), 16 rows (4096 / 256)
    assert wgpu_device.points_chunk(12) == 2048 // 48
    m = compiled_file(MARBLE)
    s = BakeSettings(width=53, height=37, samples=samples)
    got = bake_array(m, dataclasses.replace(s, engine="wgpu"))
    assert np.array_equal(bits(got), bits(bake_array(m, s)))


@pytest.mark.parametrize("tiny", [False, True])
def test_wgpu_bands_asked_in_any_order_keep_their_bits(compiled_file, monkeypatch, tiny):
    """The compute bands queue the next tile before reading one back (after a
    band's last, the next band's first, into the other of two targets): bands
    asked out of that order, twice, overlapping, or in tiles of several sizes
    (tiny limits) still give numpy's bits."""
    require_wgpu()
    import random
    from matc.engines import wgpu_device
    from matc.engines.wgpu_compute import ComputeBands
    if tiny:
        monkeypatch.setattr(wgpu_device, "wgpu_limits",
                            lambda: wgpu_device.WgpuLimits(texture=16, groups=3, storage=2048, buffer=4096))
    m = compiled_file(MARBLE)
    s = BakeSettings(width=53, height=37)
    want = bits(bake_array(m, s))
    bands = ComputeBands(m, dataclasses.replace(s, engine="wgpu"), BakeContext())
    rng = random.Random(23)
    try:
        for _ in range(40):
            y0 = rng.randrange(37)
            y1 = rng.randrange(y0 + 1, 38)
            for a, b in ((y0, y1), (y1, min(37, 2 * y1 - y0)), (y0, y1)):    # the band, the one it queued, again
                if a < b:
                    assert np.array_equal(bits(bands((a, b))), want[a:b]), (tiny, a, b)
    finally:
        bands.close()


def test_a_bitmap_past_the_texture_limit_is_an_error_not_garbage(monkeypatch, tmp_path):
    require_wgpu()
    import OpenImageIO as oiio
    from matc.engines import wgpu_device
    monkeypatch.setattr(wgpu_device, "wgpu_limits", lambda: wgpu_device.WgpuLimits(16, 65535, 1 << 27, 1 << 28))
    picture = tmp_path / "wide.exr"
    out = oiio.ImageOutput.create(str(picture))
    assert out.open(str(picture), oiio.ImageSpec(20, 3, 3, "float"))
    out.write_image(np.linspace(0, 1, 180, dtype=np.float32).reshape(3, 20, 3))
    out.close()
    src = tmp_path / "pictured.mat"
    src.write_text('material pictured {\n output color(front: texture(3, geometry("map_u", "map_v", ""), '
                   'filtered: false))\n}\n')
    (m,) = compile_paths([str(src)]).program.materials
    with pytest.raises(MatcError) as e:
        bake_array(m, BakeSettings(width=8, height=8, engine="wgpu"), BakeContext(bitmaps={3: str(picture)}))
    assert "the bitmap of node 3 is 20x3, larger than the WebGPU device's texture size limit of 16x16" \
        in e.value.diagnostics[0].message


def test_wgpu_refuses_float64_and_auto_passes_a_cpu_adapter_over(compiled_file):
    require_wgpu()
    from matc.engines.wgpu_device import adapter_type
    with pytest.raises(MatcError) as e:
        bake_array(compiled_file(MARBLE), BakeSettings(width=4, height=4, engine="wgpu", precision="float64"))
    assert "float32" in e.value.diagnostics[0].message
    name, passed = resolve_engine(BakeSettings(engine="auto"))
    if adapter_type() == "CPU" and name != "gl":
        assert name == "numpy" and any(p.startswith("wgpu: a CPU adapter") for p in passed)


def test_turned_off_wgpu_is_a_usage_error_and_auto_goes_on(tmp_path):
    out = tmp_path / "o.exr"
    r = matc("bake", MARBLE, "-o", out, "--size", "8", "--engine", "wgpu", env={"MATC_WGPU": "0"}, text=True)
    assert r.returncode == 2 and "--engine wgpu: turned off by $MATC_WGPU; use --engine numpy" in r.stderr
    assert "Traceback" not in r.stderr and not out.exists()
    r = matc("bake", MARBLE, "-o", out, "--size", "8", env={"MATC_WGPU": "0", "MATC_GL": "0"}, text=True)
    assert r.returncode == 0, r.stderr


def test_no_adapter_is_a_clear_message_and_exit_2(tmp_path, monkeypatch):
    from matc.engines import wgpu_device

    def none():
        raise wgpu_device.WgpuUnavailable(f"no WebGPU device ({wgpu_device.DRIVER_HINT}): no adapter")
    monkeypatch.setattr(wgpu_device, "_DEVICE", None)
    monkeypatch.setattr(wgpu_device, "_ERROR", None)
    monkeypatch.setattr(wgpu_device, "_open", none)
    out = tmp_path / "o.exr"
    r = matc("bake", MARBLE, "-o", out, "--size", "8", "--engine", "wgpu", text=True)
    assert r.returncode == 2 and "no WebGPU device" in r.stderr and "mesa-vulkan-drivers" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def test_a_missing_wgpu_says_what_to_install(tmp_path, monkeypatch):
    import builtins
    from matc.engines import wgpu_device
    real = builtins.__import__

    def no_wgpu(name, *a, **kw):
        if name == "wgpu" or name.startswith("wgpu."):
            raise ImportError("No module named 'wgpu'")
        return real(name, *a, **kw)
    monkeypatch.setattr(builtins, "__import__", no_wgpu)
    with pytest.raises(wgpu_device.WgpuUnavailable) as e:
        wgpu_device._open()
    assert "pip install 'matc[wgpu]'" in str(e.value)


@pytest.mark.gl
def test_gl_still_bakes_after_wgpu_in_the_same_process(compiled_file):
    """wgpu's GL backend made its own EGL context current, and the GL engine's
    next texture failed ("cannot create texture"): only Vulkan, Metal and DX12."""
    require_wgpu()
    from matc.engines.gl_compute import gl_refusal
    if gl_refusal() is not None:
        pytest.skip(gl_refusal())
    m = compiled_file(MARBLE)
    s = BakeSettings(width=16, height=16)
    want = bake_array(m, s)
    for engine in ("gl", "wgpu", "gl"):
        assert np.array_equal(bits(bake_array(m, dataclasses.replace(s, engine=engine))), bits(want)), engine


def test_the_pins_hold_where_two_of_them_meet():
    """bench/fuzz_wgsl.py's find: two XORs with the zero around 1.0 * v
    cancelled, Mesa turned 1 - (1 - x) into x, and a transparency at this
    point gave the sky's ground colour instead of 2.35e21."""
    require_wgpu()
    from matc.engines.wgpu_compute import evaluate_wgpu
    from matc.ir.context import Environment
    from matc.ir.fragments import Material, Output, Transparency
    m = Material("m", {1: Transparency(normal_falloff=0.0, refraction_index=0.0), 0: Output("color", None, 1)})
    f = np.float32
    pts = {"u": np.array([f(1e-45)]), "v": np.array([f(1e30)]), "position": (f(1e30), f(1e-45), f(0.0)),
           "normal": (f(-1e-45), f(1.1754944e-38), f(1e30)), "eye": (f(1.1754944e-38), f(1e30), f(-1e-45)),
           "view": (f(0.0), f(0.0), f(1.0))}
    ctx = BakeContext(environment=Environment("sky"))
    ref = evaluate(m, "color", "back", points=pts, context=ctx, dtype=np.float32)
    got = evaluate_wgpu(m, "color", "back", points=pts, context=ctx)
    assert ref[0, 0] > 1e21 and np.array_equal(bits(got), bits(ref))
