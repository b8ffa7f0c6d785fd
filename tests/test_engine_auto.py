"""The default bake engine: ``--engine auto`` takes GL where it can (the
compute form, band by band), numpy otherwise, with the same pixels; the
engines installed are listed; the faster numpy Perlin is bit for bit the
textbook one; a GL context is never used on another thread or after a fork."""
from __future__ import annotations

import dataclasses

import json
import os
import sys
import threading
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from matc.engines import bands as bake
import cli_support
from cli_support import matc

from matc.engines import registry as engines
from matc.imageio import files as image_files

from matc.engines import noise
from matc.engines.bands import BakeSettings, bake_array, resolve_engine
from matc.run.set_baker import bake_to_file
from matc.compiler import compile_paths
from matc.diagnostics import MatcError

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"


def gl_or_skip():
    from matc.engines.gl_compute import gl_refusal
    why = gl_refusal()
    if why is not None:
        pytest.skip(why)


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def read(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float")).reshape(spec.height, spec.width, -1)
    inp.close()
    return spec, px


# --------------------------------------------------------------------------- choosing


@pytest.mark.gl
def test_auto_takes_gl_where_there_is_a_driver():
    gl_or_skip()
    assert resolve_engine(BakeSettings(engine="auto")) == ("gl", [])
    assert resolve_engine(BakeSettings(engine="numpy"))[0] == "numpy"


def test_auto_takes_numpy_when_gl_is_turned_off(compiled_file, monkeypatch):
    monkeypatch.setenv("MATC_GL", "0")
    name, passed = resolve_engine(BakeSettings(engine="auto"))
    assert name == "numpy" and passed and passed[0].startswith("gl: turned off")
    with pytest.raises(MatcError) as e:             # asked for by name, it says why not
        bake_array(compiled_file(MARBLE), BakeSettings(width=4, height=4, engine="gl"))
    assert e.value.diagnostics[0].code == "E901" and "MATC_GL" in e.value.diagnostics[0].message


def test_auto_bakes_float64_with_numpy():
    name, passed = resolve_engine(BakeSettings(engine="auto", precision="float64"))
    assert name == "numpy"
    assert any("float32" in p for p in passed) or "gl" not in engines.installed()


@pytest.mark.gl
def test_auto_never_uses_a_context_of_another_thread():
    gl_or_skip()
    got = []
    t = threading.Thread(target=lambda: got.append(resolve_engine(BakeSettings(engine="auto"))))
    t.start()
    t.join()
    assert got[0][0] == "numpy" and "another thread" in got[0][1][0]


@pytest.mark.parametrize("samples", [1, 4])
@pytest.mark.parametrize("output", ["color", "displacement"])
@pytest.mark.gl
def test_gl_and_numpy_bake_the_same_bits_in_any_bands(compiled_file, samples, output):
    gl_or_skip()
    m = compiled_file(MARBLE)
    s = BakeSettings(width=53, height=37, samples=samples, label=output)
    want = bake_array(m, s)
    for band_points in (None, 53 * samples * 5, 1):      # the engine's own, 5 rows, 1 row
        got = bake_array(m, dataclasses.replace(s, engine="auto"), band_points=band_points)
        assert np.array_equal(bits(got), bits(want)), (samples, output, band_points)


@pytest.mark.gl
def test_gl_compute_bands_match_one_dispatch_over_the_whole_plane(compiled_file):
    gl_or_skip()
    from matc.engines.gl_compute import bake_image_gl
    m = compiled_file(MARBLE)
    whole = bake_image_gl(m, width=70, height=45)
    banded = bake_array(m, BakeSettings(width=70, height=45, engine="gl"), band_points=70 * 4)
    assert np.array_equal(bits(whole), bits(banded))


# --------------------------------------------------------------------------- the driver's limits


@pytest.mark.gl
def test_gl_bakes_past_the_texture_size_limit_as_numpy_does(compiled_file):
    """A bake wider (or taller) than GL_MAX_TEXTURE_SIZE: the driver makes no
    such image and says so only through glGetError; the engine bakes it in
    tiles, bit for bit numpy's (it was garbage and NaN, exit 0)."""
    gl_or_skip()
    from matc.engines.gl_compute import gl_limits
    m = compiled_file(MARBLE)
    big = gl_limits().texture + 16
    for w, h in ((big, 4), (4, big)):
        s = BakeSettings(width=w, height=h)
        want = bake_array(m, s)
        got = bake_array(m, dataclasses.replace(s, engine="gl"))
        assert np.array_equal(bits(got), bits(want)), (w, h)


@pytest.mark.parametrize("samples", [1, 4])
@pytest.mark.gl
def test_gl_splits_its_work_to_any_limits(compiled_file, monkeypatch, samples):
    """Images, work group counts and storage buffers far smaller than GL's
    minimums: tiles across and down, chunks of points; the same bits."""
    gl_or_skip()
    from matc.engines import gl_compute as gl_engine
    monkeypatch.setattr(gl_engine, "gl_limits", lambda: gl_engine.GlLimits(16, (1, 3, 1), 2048))
    assert len(gl_engine.image_tiles(53, 37)) == 7 * 3       # 8 (one group) x 16 (the texture) at most
    assert gl_engine._points_chunk(3) == 64 and gl_engine._points_chunk(20) == 2048 // 80
    m = compiled_file(MARBLE)
    s = BakeSettings(width=53, height=37, samples=samples)
    got = bake_array(m, dataclasses.replace(s, engine="gl"))
    assert np.array_equal(bits(got), bits(bake_array(m, s)))


@pytest.mark.gl
def test_a_gl_error_is_an_error_not_garbage(compiled_file, monkeypatch):
    """A driver that refuses what its limits promised (here: limits believed
    too large) raises E901 naming the GL error; nothing is baked from it."""
    gl_or_skip()
    from matc.engines import gl_compute as gl_engine
    real = gl_engine.gl_limits()
    monkeypatch.setattr(gl_engine, "gl_limits", lambda: gl_engine.GlLimits(real.texture * 4, real.groups,
                                                                         real.storage))
    with pytest.raises(MatcError) as e:
        bake_array(compiled_file(MARBLE), BakeSettings(width=real.texture + 16, height=2, engine="gl"))
    d = e.value.diagnostics[0]
    assert d.code == "E901" and "GL_INVALID_VALUE" in d.message and "--engine numpy" in d.message


BITMAP = """
material pictured {
    output color(front: texture(3, geometry("map_u", "map_v", ""), filtered: false))
}
"""


@pytest.mark.gl
def test_a_bitmap_past_the_texture_size_limit_bakes_with_numpy_and_says_so(tmp_path, monkeypatch):
    gl_or_skip()
    from matc.engines import gl_compute as gl_engine
    from matc.ir.context import BakeContext
    monkeypatch.setattr(gl_engine, "gl_limits", lambda: gl_engine.GlLimits(16, (65535,) * 3, 1 << 27))
    picture = tmp_path / "wide.exr"
    spec = oiio.ImageSpec(20, 3, 3, "float")
    out = oiio.ImageOutput.create(str(picture))
    assert out.open(str(picture), spec) and out.write_image(np.linspace(0, 1, 180, dtype=np.float32).reshape(3, 20, 3))
    out.close()
    src = tmp_path / "pictured.mat"
    src.write_text(BITMAP)
    (m,) = compile_paths([str(src)]).program.materials
    ctx = BakeContext(bitmaps={3: str(picture)})
    with pytest.raises(MatcError) as e:         # asked for by name: why not
        bake_array(m, BakeSettings(width=8, height=8, engine="gl"), ctx)
    assert "the bitmap of node 3 is 20x3, larger than the OpenGL driver's texture size limit of 16x16" \
        in e.value.diagnostics[0].message
    r = bake_to_file(m, BakeSettings(width=300, height=300, engine="auto", pixel_type="float"),
                     str(tmp_path / "p.exr"), ctx)
    assert r.engine == "numpy" and "texture size limit" in r.note and r.note.endswith("baked with numpy instead")
    _, px = read(tmp_path / "p.exr")
    assert np.array_equal(bits(px), bits(bake_array(m, BakeSettings(width=300, height=300), ctx)))
    r = run("bake", str(src), "-o", str(tmp_path / "q.exr"), "--size", "300x300", "--bitmap", f"3={picture}")
    assert r.returncode == 0 and "matc bake: gl: the bitmap of node 3 is 20x3" in r.output, r.output


@pytest.mark.gl
@pytest.mark.parametrize("engine, width, height", [("auto", 24, 16), ("gl", 64, 64)])
def test_stdlib_bakes_are_numpy_s_bits(engine, width, height):
    """Every stdlib material's bake, bit for bit with numpy's: through auto
    (which takes numpy for a bake this small), and on GL itself.  brick,
    tiles and animated_pulse differed on GL in the last bit until the numpy
    namespace's where kept a one-point ramp's colour in float32 (it carried
    float64 onwards)."""
    gl_or_skip()
    for path in STDLIB:
        prog = compile_paths([str(path)]).program
        if prog is None or len(prog.materials) != 1:
            continue
        (m,) = prog.materials
        s = BakeSettings(width=width, height=height)
        try:
            want = bake_array(m, s)
        except MatcError:
            continue        # reads what the default context lacks (a bitmap)
        got = bake_array(m, dataclasses.replace(s, engine=engine))
        assert np.array_equal(bits(got), bits(want)), path.name


# --------------------------------------------------------------------------- files


def test_the_file_names_the_engine_that_baked_it(compiled_file, tmp_path, monkeypatch):
    m = compiled_file(MARBLE)
    out = tmp_path / "m.exr"
    r = bake_to_file(m, BakeSettings(width=16, height=8, engine="auto", pixel_type="float"), str(out))
    spec, px = read(out)
    assert json.loads(spec.get_string_attribute("matc:settings"))["engine"] == "auto"
    assert spec.get_string_attribute("matc:engine").split(" ")[0] == r.engine
    monkeypatch.setenv("MATC_GL", "off")
    r2 = bake_to_file(m, BakeSettings(width=16, height=8, engine="auto", pixel_type="float"), str(out))
    spec2, px2 = read(out)
    assert r2.engine == "numpy" and spec2.get_string_attribute("matc:engine") == "numpy"
    assert np.array_equal(bits(px), bits(px2))


def test_a_failing_write_is_reported_and_leaves_no_file(compiled_file, tmp_path, monkeypatch):
    calls = []
    real = image_files.ImageWriter.write

    def failing(self, y0, y1, px):
        calls.append(y0)
        if len(calls) == 3:
            raise MatcError([bake.diag("E900", "disk full")])
        real(self, y0, y1, px)

    monkeypatch.setattr(image_files.ImageWriter, "write", failing)
    out = tmp_path / "m.exr"
    with pytest.raises(MatcError) as e:
        bake_to_file(compiled_file(MARBLE), BakeSettings(width=16, height=16), str(out), band_points=16)
    assert e.value.diagnostics[0].message == "disk full"
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- the command


def run(*args, env=None):
    return matc(*args, env=env, text=True)


def test_help_and_the_unknown_engine_error_list_the_installed_engines(tmp_path):
    installed = engines.installed()
    assert installed[:2] == ["auto", "numpy"]
    assert ("gl" in installed) == (__import__("importlib").util.find_spec("moderngl") is not None)
    r = run("bake", "--help")
    assert r.returncode == 0
    assert f"Installed here: {', '.join(installed)}." in " ".join(r.output.split())
    assert "[default: auto]" in r.output
    r = run("bake", str(MARBLE), "-o", str(tmp_path / "o.exr"), "--engine", "nosuch", "--size", "4")
    assert r.returncode == 2
    assert f"this matc has: {', '.join(installed)}" in r.output
    assert not (tmp_path / "o.exr").exists()


@pytest.mark.gl
def test_cli_default_is_auto_and_gl_float64_is_a_usage_error(tmp_path):
    out = tmp_path / "o.exr"
    r = run("bake", str(MARBLE), "-o", str(out), "--size", "8", "--precision", "float64")
    assert r.returncode == 0, r.output
    assert read(out)[0].get_string_attribute("matc:engine") == "numpy"
    gl_or_skip()
    # one sample: what is chosen here is the engine (--samples auto is tested in test_samples_auto.py)
    r = run("bake", str(MARBLE), "-o", str(out), "--size", "8", "--samples", "1")
    assert r.returncode == 0 and r.output == ""
    assert read(out)[0].get_string_attribute("matc:engine") == "numpy"     # too small to pay for GL
    r = run("bake", str(MARBLE), "-o", str(out), "--size", "256", "--samples", "1")
    assert r.returncode == 0 and r.output == ""
    assert read(out)[0].get_string_attribute("matc:engine").startswith("gl (compute form")
    r = run("bake", str(MARBLE), "-o", str(out), "--size", "8", "--engine", "gl", "--precision", "float64")
    assert r.returncode == 2 and "float32" in r.output


def test_looking_for_gl_prints_nothing_when_the_driver_fails(tmp_path):
    """A Mesa that cannot load its driver writes "libEGL warning" lines to fd 2;
    the bake still succeeds with numpy and prints nothing."""
    env = {"GALLIUM_DRIVER": "nosuch", "LD_LIBRARY_PATH": "/nonexistent",        # read as the process starts
           "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "none.json"), "MESA_LOADER_DRIVER_OVERRIDE": "nosuch"}
    out = tmp_path / "o.exr"
    r = cli_support.process("bake", MARBLE, "-o", out, "--size", "8", "--samples", "1", text=True, env=env)
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", r.stderr
    assert read(out)[0].get_string_attribute("matc:engine") == "numpy"


# --------------------------------------------------------------------------- the faster numpy Perlin


def _perlin_reference(x, y, z, dtype=np.float64, period=noise.UNTILED):
    """Perlin noise as matc 0.1 wrote it (the textbook form): the fast one must
    give these bits.  Untiled only."""
    assert tuple(period) == noise.UNTILED
    P, _lattice, _fade, _lerp = noise._PERM2, noise._lattice, noise._fade, noise._lerp
    dtype = np.dtype(dtype)
    with np.errstate(all="ignore"):
        x, y, z, finite = noise._prepare(x, y, z, dtype)
        (xi, xf), (yi, yf), (zi, zf) = _lattice(x), _lattice(y), _lattice(z)
        u, v, w = _fade(xf), _fade(yf), _fade(zf)
        gx, gy, gz = noise._grad_tables(dtype)
        one = dtype.type(1)
        a = P[xi] + yi
        b = P[xi + 1] + yi
        rows = {(0, 0): P[a] + zi, (0, 1): P[a + 1] + zi, (1, 0): P[b] + zi, (1, 1): P[b + 1] + zi}
        xs, ys, zs = (xf, xf - one), (yf, yf - one), (zf, zf - one)

        def corner(di, dj, dk):
            h = P[rows[(di, dj)] + dk]
            return gx[h] * xs[di] + gy[h] * ys[dj] + gz[h] * zs[dk]

        x0 = _lerp(u, corner(0, 0, 0), corner(1, 0, 0))
        x1 = _lerp(u, corner(0, 1, 0), corner(1, 1, 0))
        x2 = _lerp(u, corner(0, 0, 1), corner(1, 0, 1))
        x3 = _lerp(u, corner(0, 1, 1), corner(1, 1, 1))
        n = _lerp(w, _lerp(v, x0, x1), _lerp(v, x2, x3))
        return noise._finish(np.clip(n, -one, one), finite, dtype)


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_fast_perlin_is_bit_for_bit_the_textbook_one(dtype):
    rng = np.random.default_rng(9)
    n = 4096
    special = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, 255.99, 256, -256, 0, -0.0, 1e-45,
                        3e38, -3e38, 0.5, -0.5, 7, -7], dtype=dtype)
    for z in (dtype(0), dtype(-0.0), dtype(3.25), dtype(-7.5), dtype(1e9), dtype(np.nan), dtype(np.inf),
              (rng.random(n) * 4 - 2).astype(dtype), special[rng.integers(0, len(special), n)]):
        for x in ((rng.random(n) * 40 - 20).astype(dtype), dtype(1.5)):
            y = (rng.random(n) * 40 - 20).astype(dtype)
            y[:len(special)] = special
            if np.ndim(x):
                x[100:100 + len(special)] = special
                x[200:300] = np.round(x[200:300])
            assert same_bits(noise.perlin(x, y, z, dtype), _perlin_reference(x, y, z, dtype))
    for args in ((0.3, 0.7, 0.1), (np.nan, 1.0, 2.0), (-0.0, 0.0, 256.0)):
        assert same_bits(noise.perlin(*args, dtype=dtype), _perlin_reference(*args, dtype=dtype))


@pytest.mark.slow
def test_stdlib_bakes_are_bit_for_bit_those_of_the_textbook_perlin(monkeypatch):
    paths = [p for p in STDLIB if "noise(" in p.read_text() or p.stem in ("marble", "wood")]
    fast = {}
    for path in paths:
        prog = compile_paths([str(path)]).program
        if prog is None or len(prog.materials) != 1:
            continue
        for precision in ("float32", "float64"):
            try:
                fast[path, precision] = bake_array(prog.materials[0], BakeSettings(width=40, height=24,
                                                                                   precision=precision))
            except MatcError:
                pass
    assert fast
    monkeypatch.setattr(noise, "perlin", _perlin_reference)
    for (path, precision), got in fast.items():
        (m,) = compile_paths([str(path)]).program.materials
        want = bake_array(m, BakeSettings(width=40, height=24, precision=precision))
        assert same_bits(got, want), (path.name, precision)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork here")
@pytest.mark.gl
def test_a_forked_child_does_not_use_the_parents_context(compiled_file, tmp_path):
    """llvmpipe's threads do not survive fork: a child that dispatched on the
    inherited context would wait for ever (the fuzzer's workers are forked)."""
    gl_or_skip()
    import multiprocessing
    out = tmp_path / "o.png"
    p = multiprocessing.get_context("fork").Process(
        target=lambda: bake_to_file(compiled_file(MARBLE), BakeSettings(width=8, height=8, engine="auto"), str(out)))
    p.start()
    p.join(120)
    if p.is_alive():
        p.kill()
    assert p.exitcode == 0
    assert read(out)[0].get_string_attribute("matc:engine") == "numpy"


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork here")
@pytest.mark.gl
def test_gl_asked_for_in_a_forked_child_refuses_the_inherited_context(compiled_file, tmp_path):
    gl_or_skip()
    import multiprocessing

    def child():
        try:
            bake_array(compiled_file(MARBLE), BakeSettings(width=8, height=8, engine="gl"))
        except MatcError as e:
            sys.exit(3 if "fork" in e.diagnostics[0].message else 4)

    p = multiprocessing.get_context("fork").Process(target=child)
    p.start()
    p.join(120)
    if p.is_alive():
        p.kill()
    assert p.exitcode == 3


def test_auto_takes_numpy_for_a_material_too_large_for_a_shader_compiler():
    from matc.engines.bands import AUTO_GL_MAX_FRAGMENTS, resolve_engine
    from matc.frontend.loader import load_source
    chain = "".join(f"  x{i} = x{i - 1} * 0.5\n" for i in range(1, AUTO_GL_MAX_FRAGMENTS + 1))
    m = load_source("material m {\n  x0 = rgb(1, 1, 1)\n" + chain
                    + f"  output color(front: x{AUTO_GL_MAX_FRAGMENTS} * light(direct))\n}}\n", "big.mat").materials[0]
    name, passed = resolve_engine(BakeSettings(engine="auto", width=1024, height=1024), m)
    assert name == "numpy" and "fragments" in passed[0]
