"""--samples auto: the sample count chosen by measuring the aliasing error
against a denser reference on probe pixels (matc.run.sampling)."""
from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest

from cli_support import matc
from matc.run import sampling

# A checker of 2 x 2 texels repeated 8 times: 16 squares a side.  Baked at 8
# pixels, every pixel holds 2 x 2 squares, so its true value is the mean; one
# sample per pixel sees one square only.
CHECKER = """\
material fine {
    board = texture(4, geometry("map_u", "map_v", "") * 8, filtered: false)
    output color(front: board)
}
"""
GRADIENT = 'material gradient {\n    output color(front: geometry("map_u", "map_v", ""))\n}\n'
FLAT = "material flat {\n    output color(front: rgb(0.25, 0.5, 0.75))\n}\n"
# A hard edge at u = 1/3 + a little: it cuts pixels at no simple fraction.
EDGE = """\
material edge {
    output color(front: ramp(geometry("map_u", "", ""), channel: red, mode: square) {
        0: rgb(0, 0, 0)
        0.3337: rgb(1, 1, 1)
    })
}
"""


@pytest.fixture
def board(tmp_path):
    px = np.repeat(np.array([[0, 1], [1, 0]], dtype=np.float32)[:, :, None], 3, axis=2)
    path = tmp_path / "board.exr"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(2, 2, 3, oiio.FLOAT))
    out.write_image(px)
    out.close()
    return path


def _bake(tmp_path, text, *args, name="m.mat", out="o.png"):
    src = tmp_path / name
    src.write_text(text)
    r = matc("bake", str(src), "-o", str(tmp_path / out), *args)
    return r, tmp_path / out


def _read(path):
    inp = oiio.ImageInput.open(str(path))
    px, spec = inp.read_image(oiio.FLOAT), inp.spec()
    inp.close()
    return px, spec


def test_a_checker_finer_than_the_pixels_gets_four_samples_and_its_mean(tmp_path, board):
    r1, one = _bake(tmp_path, CHECKER, "--size", "8", "--samples", "1", "--bitmap", f"4={board}", out="one.png")
    assert r1.returncode == 0, r1.stderr
    px1, _ = _read(one)
    assert set(np.unique(px1)) <= {0.0, 1.0}            # aliased: every pixel one square's colour

    r, auto = _bake(tmp_path, CHECKER, "--size", "8", "--bitmap", f"4={board}", out="auto.png")
    assert r.returncode == 0, r.stderr
    assert b"--samples auto: 4 " in r.stderr
    px, spec = _read(auto)
    grey = np.floor((1.055 * 0.5 ** (1 / 2.4) - 0.055) * 255 + 0.5) / 255       # 0.5, sRGB-encoded
    assert np.allclose(px, grey)
    rec = json.loads(spec.get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 4 and rec["met"] and rec["tried"][0][0] == 1 and rec["tried"][0][1] > 0.5
    assert json.loads(spec.get_string_attribute("matc:settings"))["samples"] == 4


def test_a_smooth_material_keeps_one_sample(tmp_path):
    r, out = _bake(tmp_path, GRADIENT, "--size", "64")
    assert r.returncode == 0, r.stderr
    rec = json.loads(_read(out)[1].get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 1 and rec["met"] and rec["error_steps"] < 0.5
    assert rec["target"] == "8-bit" and rec["reference"] == sampling.REFERENCE_SAMPLES


def test_a_constant_output_takes_one_sample_without_a_probe(tmp_path):
    r, out = _bake(tmp_path, FLAT, "--size", "16")
    assert r.returncode == 0, r.stderr
    assert b"the output is constant" in r.stderr
    rec = json.loads(_read(out)[1].get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 1 and rec["probe_pixels"] == 0


def test_a_hard_edge_takes_the_most_and_says_the_target_was_not_met(tmp_path):
    r, out = _bake(tmp_path, EDGE, "--size", "64x4")
    assert r.returncode == 0, r.stderr
    assert b"--samples auto: 64, the most it tries" in r.stderr and b"above the target" in r.stderr
    rec = json.loads(_read(out)[1].get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 64 and not rec["met"]
    assert [n for n, _ in rec["tried"]] == list(sampling.CANDIDATES)


NOISE = 'material grain {\n    output color(front: noise(perlin, geometry("map_u", "map_v", "") * 16000))\n}\n'


def test_a_wide_bake_tries_only_the_counts_its_rows_allow(tmp_path):
    r, out = _bake(tmp_path, NOISE, "--size", "16384x1", "-q")
    assert r.returncode == 0, r.stderr
    assert r.stderr == b""                                  # -q: no note
    rec = json.loads(_read(out)[1].get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 16                             # 16384 x 16 = 2^18 samples a row, the limit


def test_the_choice_and_the_file_are_the_same_on_every_run(tmp_path, board):
    a = _bake(tmp_path, CHECKER, "--size", "12", "--bitmap", f"4={board}", out="a.exr")[1].read_bytes()
    b = _bake(tmp_path, CHECKER, "--size", "12", "--bitmap", f"4={board}", out="b.exr")[1].read_bytes()
    assert a == b


def test_an_explicit_count_is_kept_and_records_no_choice(tmp_path):
    r, out = _bake(tmp_path, GRADIENT, "--size", "8", "--samples", "9")
    assert r.returncode == 0 and b"auto" not in r.stderr
    _, spec = _read(out)
    assert spec.get_string_attribute("matc:samples_auto") == ""
    assert json.loads(spec.get_string_attribute("matc:settings"))["samples"] == 9


@pytest.mark.parametrize("value, says", [("many", "is not auto or a number"), ("0", "at least 1"),
                                         ("3", "must be a square")])
def test_a_bad_count_is_a_usage_error(tmp_path, value, says):
    r, out = _bake(tmp_path, GRADIENT, "--size", "8", "--samples", value)
    assert r.returncode == 2 and says in r.stderr.decode() and not out.exists()


def test_probe_pixels_are_spread_inside_the_image_and_not_repeated():
    cols, rows = sampling.probe_pixels(2048, 1024)
    assert len(cols) == sampling.PROBE_PIXELS
    assert cols.min() >= 0 and cols.max() < 2048 and rows.min() >= 0 and rows.max() < 1024
    assert len(set(zip(cols.tolist(), rows.tolist()))) == len(cols)
    # every eighth of the image, across and down, holds probe pixels
    assert len(np.unique(cols // 256)) == 8 and len(np.unique(rows // 128)) == 8
    small = sampling.probe_pixels(10, 7)
    assert len(small[0]) == 70                              # a small image is probed whole


def test_the_error_is_measured_in_steps_of_the_encoding():
    ref = np.array([0.5, 0.5])
    eight = sampling.encoding_for("png")
    steps, err = sampling.error_steps(ref + np.array([0.0, 0.001]), ref, eight)
    enc = lambda x: 1.055 * x ** (1 / 2.4) - 0.055       # noqa: E731
    assert err == pytest.approx(enc(0.501) - enc(0.5)) and steps == pytest.approx(err * 255)
    data = sampling.encoding_for("png", role="data")       # linear: no sRGB
    assert sampling.error_steps(ref + 0.001, ref, data)[0] == pytest.approx(0.255)
    half = sampling.encoding_for("exr")                    # one ulp of a half at 0.5 is 2^-11
    assert sampling.error_steps(ref + 2.0 ** -12, ref, half)[0] == pytest.approx(0.5)
    # A float TIFF is judged as a float image, an integer one by its bits (the
    # kinds are matc.imageio.files.KINDS' words: "tiff", never "tif").
    assert sampling.encoding_for("tiff", pixel_type="float") == half
    assert sampling.encoding_for("tiff").target == "16-bit"
    nan = np.array([np.nan, 1.0])
    assert sampling.error_steps(nan, nan, half)[0] == 0.0
    assert sampling.error_steps(nan, np.array([0.0, 1.0]), half)[0] == np.inf


def test_a_build_manifest_takes_auto(tmp_path):
    (tmp_path / "g.mat").write_text(GRADIENT)
    (tmp_path / "matc.toml").write_text("[build]\nout = 'out/{material}.{ext}'\n[[build.target]]\n"
                                        "sources = ['g.mat']\nsizes = ['8']\nformats = ['png']\nsamples = 'auto'\n")
    r = matc("build", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rec = json.loads(_read(tmp_path / "out" / "gradient.png")[1].get_string_attribute("matc:samples_auto"))
    assert rec["samples"] == 1


def test_bench_recommends_what_auto_chooses_at_the_target_size(tmp_path, board):
    src = tmp_path / "fine.mat"
    src.write_text(CHECKER)
    r = matc("bench", str(src), "--quick", "--target", "8", "--bitmap", f"4={board}", "--memory", "off")
    assert r.returncode == 0, r.stderr
    last = r.stdout.decode().splitlines()[-1]
    assert last.startswith("recommended for 8x8 8-bit: --samples 4 --precision float32 --engine numpy")
    r = matc("bench", str(src), "--quick", "--target", "8", "--target-format", "png16", "--bitmap", f"4={board}",
             "--format", "json")
    rec = json.loads(r.stdout)["recommendation"]
    assert rec["target"] == "16-bit" and rec["samples"]["samples"] == 4 and rec["engine"] == "numpy"
    assert "too small" in rec["engine_why"]


def test_a_texture_set_takes_the_most_any_of_its_maps_needs(tmp_path, board):
    src = tmp_path / "fine.mat"
    src.write_text(CHECKER.replace("output color(front: board)",
                                   'output color(front: board)\n    output displacement(front: geometry("map_u", "", ""))'))
    r = matc("bake", str(src), "--map", "albedo", "--map", "height", "-o", str(tmp_path / "{map}.png"),
             "--size", "8", "--bitmap", f"4={board}")
    assert r.returncode == 0, r.stderr
    assert b"matc bake: fine: --samples auto: 4 " in r.stderr
    for name in ("albedo", "height"):           # one count for the whole set, recorded in each file
        rec = json.loads(_read(tmp_path / f"{name}.png")[1].get_string_attribute("matc:samples_auto"))
        assert rec["samples"] == 4


@pytest.mark.parametrize("size, dtype", [((4, 4), "float32"), ((300, 200), "float64")])
def test_probes_of_several_counts_are_each_count_s_probe_from_one_walk_a_band(monkeypatch, size, dtype):
    """The reference and the first count are probed together (most materials
    need no more): the same bits as probing each alone, in fewer walks of the
    graph (the walk's cost for each fragment is most of a small bake's probe)."""
    from matc.engines import evaluate as ev
    from matc.engines.bands import BAND_POINTS, BakeSettings
    from matc.frontend.loader import load_source
    loaded = load_source(NOISE.replace("16000", "7"), "m.mat")
    assert not loaded.diagnostics
    material = loaded.materials[0]
    settings = BakeSettings(width=size[0], height=size[1], precision=dtype)
    pixels = sampling.probe_pixels(*size)
    context = ev.BakeContext()
    walks = []
    real = ev.evaluate_roots
    monkeypatch.setattr(ev, "evaluate_roots", lambda *a, **k: walks.append(len(k["points"]["u"])) or real(*a, **k))
    alone = [sampling.probe(material, settings, context, n, pixels) for n in (256, 1, 9)]
    walked = len(walks)
    together = sampling.probes(material, settings, context, (256, 1, 9), pixels)
    assert [a.tobytes() for a in alone] == [t.tobytes() for t in together]
    bands = -(-len(pixels[0]) // (BAND_POINTS // 266))
    assert len(walks) - walked == bands < walked and max(walks) <= BAND_POINTS
