"""Baking: bands, samples, EXR/PNG files and metadata, atomic writes, the CLI."""
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from matc.engines import bands as bake
from matc.engines.bands import BakeSettings, bake_array
from matc.run.set_baker import bake_to_file
from matc.imageio.files import file_kind
from matc.ir.context import BakeContext
from cli_support import matc
from matc.diagnostics import MatcError
from matc.frontend.loader import load_source

MARBLE = '''material marble {
    uv    = geometry("map_u", "map_v", "")
    n     = noise(perlin, uv * 8)
    veins = ramp(n, channel: red, mode: smooth) { 0.0: rgb(0.1, 0.1, 0.12)  0.5: #d9d9cc  1.0: rgb(1, 1, 1) }
    lit   = veins * light(direct_and_ambient, falloff: 0.1)
    output color(front: lit, back: lit)
    output displacement(front: n * 0.02)
}
'''


def mat(src=MARBLE):
    r = load_source(src, "t.mat")
    assert not r.diagnostics
    return r.materials[0]


def read(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = inp.read_image(0, 0, 0, spec.nchannels, "float")
    inp.close()
    return spec, np.asarray(px).reshape(spec.height, spec.width, spec.nchannels)


def test_bands_do_not_change_the_result():
    m = mat()
    s = BakeSettings(width=37, height=23, samples=4)
    whole = bake_array(m, s)
    banded = bake_array(m, s, band_points=37 * 4 * 3)      # 3 rows a band
    tiny = bake_array(m, s, band_points=1)                  # 1 row a band
    assert np.array_equal(whole, banded) and np.array_equal(whole, tiny)
    assert bake.band_rows(BakeSettings(width=16384, samples=1)) * 16384 <= bake.BAND_POINTS


def test_samples_are_a_stratified_box_filter():
    m = mat('material m { output color(geometry("map_u", "map_v", "")) }')
    for n in (1, 4, 16):
        px = bake_array(m, BakeSettings(width=4, height=2, samples=n, precision="float64"))
        assert np.allclose(px[0, :, 0], (np.arange(4) + 0.5) / 4)       # linear: the mean is the centre
        assert np.allclose(px[:, 0, 1], [0.75, 0.25])                   # v up: row 0 is the top
    with pytest.raises(MatcError):
        bake_array(m, BakeSettings(width=4, height=2, samples=2))


def test_exr_file_channels_compression_and_metadata(tmp_path):
    out = tmp_path / "m.exr"
    r = bake_to_file(mat(), BakeSettings(width=32, height=16), str(out), source_sha256="ab" * 32)
    assert r.constant is None and (r.width, r.height) == (32, 16)
    spec, px = read(out)
    assert (spec.width, spec.height, spec.nchannels) == (32, 16, 3)
    assert tuple(spec.channelnames) == ("R", "G", "B") and str(spec.format) == "half"
    assert spec.get_string_attribute("compression") == "zip"
    assert spec.get_string_attribute("matc:source_sha256") == "ab" * 32
    assert spec.get_string_attribute("matc:material") == "marble"
    assert spec.get_string_attribute("matc:version")
    settings = json.loads(spec.get_string_attribute("matc:settings"))
    assert settings["width"] == 32 and settings["precision"] == "float32" and "context" in settings
    want = bake_array(mat(), BakeSettings(width=32, height=16))
    assert np.array_equal(px, want.astype(np.float16).astype(np.float32))


def test_float_exr_is_exact_and_output_is_deterministic(tmp_path):
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    s = BakeSettings(width=16, height=16, pixel_type="float")
    bake_to_file(mat(), s, str(a))
    bake_to_file(mat(), s, str(b))
    assert a.read_bytes() == b.read_bytes()
    _, px = read(a)
    assert np.array_equal(px, bake_array(mat(), s))


def test_displacement_is_one_height_channel(tmp_path):
    out = tmp_path / "d.exr"
    bake_to_file(mat(), BakeSettings(label="displacement", width=8, height=8, pixel_type="float"), str(out))
    spec, px = read(out)
    assert tuple(spec.channelnames) == ("Y",)
    rgb = bake_array(mat(), BakeSettings(label="color", width=8, height=8))
    m = mat()
    col = bake_array(m, BakeSettings(label="displacement", width=8, height=8))
    assert col.shape == (8, 8, 1) and np.array_equal(px, col)
    assert rgb.shape == (8, 8, 3)


@pytest.mark.parametrize("precision, big", [("float32", "3.0e38"), ("float64", "1.7e308")])
def test_a_height_near_the_largest_value_is_its_mean_not_inf(precision, big):
    """((R + G) + B) / 3 overflowed to inf where each channel was near the
    format's maximum: the height is what an unbounded sum gives, bit for bit."""
    m = mat(f"material h {{\n    output color(front: rgb(1, 1, 1))\n"
            f"    output displacement(front: rgb({big}, {big}, {big}) * (geometry(\"map_u\") * 0 + 1))\n}}\n")
    got = bake_array(m, BakeSettings(label="displacement", width=2, height=2, precision=precision))
    dt = np.dtype(precision).type
    x = dt(float(big)) * dt(2.0 ** -64)       # the same sum, far from the maximum: scaling by 2^k keeps each rounding
    assert got.dtype == dt and np.all(got == ((x + x) + x) / dt(3.0) * dt(2.0 ** 64)), got
    small = bake_array(mat(), BakeSettings(label="displacement", width=4, height=4, precision=precision))
    rgb = bake_array(mat(MARBLE.replace("output color(front: lit, back: lit)", "output color(front: n * 0.02)")),
                     BakeSettings(label="color", width=4, height=4, precision=precision))
    assert np.array_equal(small[..., 0], ((rgb[..., 0] + rgb[..., 1]) + rgb[..., 2]) / dt(3.0))   # the usual bits


def test_png_is_8_bit_srgb(tmp_path):
    m = mat("material m { output color(rgb(0.5, 0, 2)) }")
    out = tmp_path / "c.png"
    bake_to_file(m, BakeSettings(width=2, height=2), str(out))
    inp = oiio.ImageInput.open(str(out))
    assert str(inp.spec().format) == "uint8"
    px = inp.read_image(0, 0, 0, 3, "uint8")
    inp.close()
    assert px[0, 0].tolist() == [188, 0, 255]


def test_constant_bake_is_detected_and_shrunk(tmp_path):
    m = mat("material m { output color(rgb(0.25, 0.5, 1)) }")
    out = tmp_path / "k.exr"
    r = bake_to_file(m, BakeSettings(width=64, height=64), str(out))
    assert r.constant == (0.25, 0.5, 1.0) and (r.width, r.height) == (64, 64)
    r = bake_to_file(m, BakeSettings(width=64, height=64, shrink_constant=True), str(out))
    spec, px = read(out)
    assert (spec.width, spec.height) == (1, 1) and px[0, 0].tolist() == [0.25, 0.5, 1.0]
    r = bake_to_file(mat(), BakeSettings(width=8, height=8, shrink_constant=True), str(out))
    assert r.constant is None and read(out)[0].width == 8


def test_failed_bake_leaves_no_file_and_keeps_the_old_one(tmp_path):
    out = tmp_path / "keep.exr"
    bake_to_file(mat(), BakeSettings(width=8, height=8), str(out))
    before = out.read_bytes()
    calls = []

    def failing(material, settings, context, rows):
        calls.append(rows)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return bake.numpy_engine(material, settings, context, rows)

    bake.ENGINES["failing"] = failing
    try:
        with pytest.raises(KeyboardInterrupt):
            bake_to_file(mat(), BakeSettings(width=8, height=8, engine="failing"), str(out), band_points=8)
    finally:
        del bake.ENGINES["failing"]
    assert out.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["keep.exr"]


def test_unknown_engine_and_bad_settings_are_usage_errors():
    with pytest.raises(MatcError) as e:
        bake.get_engine("nosuch")
    assert e.value.diagnostics[0].code == "E901" and "numpy" in e.value.diagnostics[0].message
    for s in (BakeSettings(width=0), BakeSettings(pixel_type="int"), BakeSettings(samples=3)):
        with pytest.raises(MatcError):
            bake.check_settings(s)
    with pytest.raises(MatcError):
        file_kind("x.jpg")


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def files(tmp_path):
    (tmp_path / "m.mat").write_text(MARBLE)
    (tmp_path / "t.mat").write_text('material t { output color(texture(4, geometry("map_u", "map_v"))) }')
    (tmp_path / "two.mat").write_text("material a { output color(rgb(1,1,1)) } material b { output color(rgb(0,0,0)) }")
    return tmp_path


def run(*args):
    return matc(*args, text=True)


def test_cli_bakes_with_metadata_and_is_silent_off_a_terminal(files):
    out = files / "o.exr"
    r = run("bake", str(files / "m.mat"), "-o", str(out), "--size", "16x8", "--samples", "4")
    assert r.returncode == 0, r.output
    assert r.output == ""             # no progress bar when stderr is not a TTY
    spec, _ = read(out)
    assert (spec.width, spec.height) == (16, 8)
    assert spec.get_string_attribute("matc:source_sha256") == \
        hashlib.sha256((files / "m.mat").read_bytes()).hexdigest()


def test_cli_missing_bitmap_names_the_fix(files):
    r = run("bake", str(files / "t.mat"), "-o", str(files / "o.png"))
    assert r.returncode == 1
    assert "--bitmap 4=FILE" in r.output
    assert not (files / "o.png").exists()
    img = files / "img.exr"
    spec = oiio.ImageSpec(2, 2, 3, oiio.FLOAT)
    o = oiio.ImageOutput.create(str(img))
    o.open(str(img), spec)
    o.write_image(np.ones((2, 2, 3), np.float32))
    o.close()
    r = run("bake", str(files / "t.mat"), "-o", str(files / "o.png"), "--bitmap", f"4={img}", "--size", "4")
    assert r.returncode == 0, r.output
    assert "constant" in r.output


def test_cli_exit_codes(files):
    m = str(files / "m.mat")
    assert run("bake", m, "-o", str(files / "o.jpg")).returncode == 2
    assert run("bake", m, "-o", str(files / "o.exr"), "--samples", "2").returncode == 2
    assert run("bake", m, "-o", str(files / "o.exr"), "--size", "x").returncode == 2
    assert run("bake", m, "-o", str(files / "o.exr"), "--layer", "oops").returncode == 2
    assert run("bake", m, "-o", str(files / "o.exr"), "--layer", "map_u=none").returncode == 1
    assert run("bake", m, "-o", str(files / "o.exr"), "--label", "audio").returncode == 1
    assert run("bake", m, "-o", str(files / "o.exr"), "--side", "back", "--label", "displacement").returncode == 1
    r = run("bake", str(files / "two.mat"), "-o", str(files / "o.exr"))
    assert r.returncode == 2 and "--material" in r.output
    assert run("bake", str(files / "two.mat"), "-m", "b", "-o", str(files / "o.exr"), "--size", "2").returncode == 0
    assert run("bake", str(files / "nosuch.mat"), "-o", str(files / "o.exr")).returncode == 2
    assert not (files / "o.jpg").exists()


def test_cli_context_options(files):
    src = files / "l.mat"
    src.write_text('material l { output color(light(direct) + geometry("color_r", "", "")) }')
    out = files / "l.exr"
    r = run("bake", str(src), "-o", str(out), "--size", "2", "--pixel-type", "float", "--light", "directional:0,0,1:1,1,1",
            "--light", "directional:0,0,1:0.5,0.5,0.5", "--layer", "color_r=0.25", "--shrink-constant", "--quiet")
    assert r.returncode == 0, r.output
    assert r.output == ""
    _, px = read(out)
    assert px.shape == (1, 1, 3) and px[0, 0].tolist() == [1.75, 1.5, 1.5]


STDLIB = sorted(p for p in (Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials").glob("*.mat")
                if p.name != "common.mat")


@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
def test_every_stdlib_material_bakes_or_names_what_it_needs(path, tmp_path):
    from matc.compiler import compile_paths
    from matc.engines.evaluate import check_context
    res = compile_paths([str(path)])
    assert res.program is not None
    for m in res.program.materials:
        for label in sorted({o.label for _, o in m.outputs()}):
            missing = check_context(m, label, "front", BakeContext())
            if missing:
                assert all(d.code == "E700" and "--bitmap" in d.message for d in missing)
                continue
            px = bake_array(m, BakeSettings(label=label, width=8, height=8, samples=4))
            assert px.shape[:2] == (8, 8) and not np.isnan(px).any()


def test_a_nan_sample_makes_its_pixel_nan_and_constancy_sees_nan():
    m = mat('material m { output color(geometry("map_u") / geometry("map_u") * 0 + rgb(0, 0, 0) / 0) }')
    px = bake_array(m, BakeSettings(width=4, height=4, samples=4, precision="float64"))
    assert np.isnan(px).all()
    r = bake_to_file(m, BakeSettings(width=4, height=4), str(Path(os.environ.get("TMPDIR", "/tmp")) /
                                                             f"nan-{os.getpid()}.exr"), )
    assert r.constant is not None and all(math.isnan(c) for c in r.constant)
    os.unlink(r.path)
