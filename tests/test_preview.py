"""matc preview: the sphere, its cut-away, the checker and transparency, files and the CLI."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_support import matc

from matc.run import preview as pv
from matc.compiler import compile_paths
from matc.ir.context import BakeContext, Environment, LightSource
from matc.diagnostics import MatcError

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"

FLAT = BakeContext(lights=(), environment=Environment("uniform", color=(1.0, 1.0, 1.0)))


def read_png(path):
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    return spec, np.asarray(buf.get_pixels(oiio.UINT8)).reshape(spec.height, spec.width, spec.nchannels)


def world_to_pixel(x, y, size):
    """The pixel holding world point (x, y)."""
    col = int((x / pv.VIEW_HALF + 1.0) / 2.0 * size)
    row = int((1.0 - y / pv.VIEW_HALF) / 2.0 * size)
    return row, col


def run_cli(*args, cwd=None):
    return matc(*args, cwd=cwd, text=True)


# --------------------------------------------------------------------------- geometry


def test_classify_front_back_and_backdrop():
    x = np.array([0.0, 0.5, -0.5, 0.5, 0.99, 1.2])
    y = np.array([0.0, 0.5, -0.5, -0.5, 0.0, 0.0])
    # centre, cut quarter, lower left, lower right, near the rim, outside
    assert pv.classify(x, y, True, True, True).tolist() == [1, 2, 1, 1, 1, 0]
    assert pv.classify(x, y, True, True, False).tolist() == [1, 1, 1, 1, 1, 0]
    assert pv.classify(x, y, True, False, True).tolist() == [1, 0, 1, 1, 1, 0]
    assert pv.classify(x, y, False, True, False).tolist() == [2, 2, 2, 2, 2, 0]


def test_surface_points_are_on_the_unit_sphere_with_outward_front_normals():
    rng = np.random.default_rng(1)
    r = np.sqrt(rng.random(500)) * 0.999
    a = rng.random(500) * 2 * np.pi
    x, y = r * np.cos(a), r * np.sin(a)
    f = pv.surface_points(x, y, "front", np.float64)
    b = pv.surface_points(x, y, "back", np.float64)
    assert np.allclose(np.linalg.norm(f["position"], axis=1), 1.0)
    assert np.all(f["position"][:, 2] > 0) and np.all(b["position"][:, 2] < 0)
    assert np.allclose(f["normal"], f["position"])
    assert np.allclose(b["normal"], -b["position"])          # back side: flipped, facing the viewer
    assert np.all(b["normal"][:, 2] > 0)
    assert np.all((0 <= f["u"]) & (f["u"] <= 1) & (0 <= f["v"]) & (f["v"] <= 1))
    # u grows rightwards and v upwards across the visible hemisphere
    c = pv.surface_points(np.array([-0.5, 0.0, 0.5, 0.0]), np.array([0.0, 0.0, 0.0, 0.5]), "front", np.float64)
    assert c["u"][0] < c["u"][1] < c["u"][2] and c["u"][1] == pytest.approx(0.5)
    assert c["v"][3] > c["v"][1] and c["v"][1] == pytest.approx(0.5)


def test_clear_transparency_sees_the_checker_straight_through():
    from matc.ir.fragments import Transparency
    frag = Transparency(normal_falloff=0.0, refraction_index=1.0)
    x = np.array([0.1, -0.3, 0.6, -0.05])
    y = np.array([0.2, 0.4, -0.1, -0.7])
    for side in ("front", "back"):
        pts = pv.surface_points(x, y, side, np.float64)
        assert np.array_equal(pv.behind(frag, pts, side), pv.checker(x, y))


def test_refraction_bends_and_falloff_blurs_towards_the_mean():
    from matc.ir.fragments import Transparency
    x, y = np.linspace(-0.9, 0.9, 41), np.full(41, 0.05)
    pts = pv.surface_points(x, y, "front", np.float64)
    clear = pv.behind(Transparency(refraction_index=1.0), pts)
    glass = pv.behind(Transparency(refraction_index=1.5), pts)
    assert not np.array_equal(clear, glass)
    blurred = pv.behind(Transparency(normal_falloff=1.0, refraction_index=1.5), pts)
    assert np.allclose(blurred, pv.CHECKER_MEAN)


# --------------------------------------------------------------------------- rendering


def test_two_sided_material_shows_front_and_back(compiled, tmp_path):
    m = compiled("material two { output color(front: #ff0000, back: #0000ff) }", tmp_path)
    size = 64
    img = pv.render(m, pv.PreviewSettings(size=size, samples=1), FLAT)
    assert img.shape == (size, size, 3)
    front = img[world_to_pixel(-0.4, -0.4, size)]
    back = img[world_to_pixel(0.4, 0.4, size)]
    assert front.tolist() == [1.0, 0.0, 0.0]
    assert back.tolist() == [0.0, 0.0, 1.0]
    # cut-away off: the front everywhere on the disc
    whole = pv.render(m, pv.PreviewSettings(size=size, samples=1, cutaway="never"), FLAT)
    assert whole[world_to_pixel(0.4, 0.4, size)].tolist() == [1.0, 0.0, 0.0]


def test_single_sided_material_is_drawn_whole_and_cut_shows_the_backdrop(compiled, tmp_path):
    m = compiled("material one { output color(front: #00ff00) }", tmp_path)
    size = 64
    r, c = world_to_pixel(0.4, 0.4, size)
    img = pv.render(m, pv.PreviewSettings(size=size, samples=1), FLAT)
    assert img[r, c].tolist() == [0.0, 1.0, 0.0]
    cut = pv.render(m, pv.PreviewSettings(size=size, samples=1, cutaway="always"), FLAT)
    assert cut[r, c].tolist() in ([*pv.CHECKER_LIGHT], [*pv.CHECKER_DARK])


def test_backdrop_is_a_checker_of_two_colours(compiled, tmp_path):
    m = compiled("material one { output color(front: #00ff00) }", tmp_path)
    img = pv.render(m, pv.PreviewSettings(size=64, samples=1), FLAT)
    corner = img[:4].reshape(-1, 3)          # above the sphere
    colours = {tuple(c) for c in corner.tolist()}
    assert colours == {pv.CHECKER_LIGHT, pv.CHECKER_DARK}


def test_checker_shows_through_a_transparent_material(compiled, tmp_path):
    m = compiled("material clear { output color(front: transparency(ior: 1.0)) }", tmp_path)
    size = 96
    img = pv.render(m, pv.PreviewSettings(size=size, samples=1, precision="float64"), BakeContext())
    # inside the disc, the colours are exactly those of the checker behind each pixel
    x, y = pv.sample_grid(size, 1, (0, size))
    disc = (x * x + y * y < 0.8).reshape(size, size)
    expect = pv.checker(x, y).reshape(size, size, 3)
    assert np.array_equal(img[disc], expect[disc])
    assert {tuple(c) for c in img[disc].tolist()} == {pv.CHECKER_LIGHT, pv.CHECKER_DARK}


def test_transparency_mixed_with_colour_tints_the_checker(compiled, tmp_path):
    m = compiled("material tinted { output color(front: transparency(ior: 1.0) * linear(#ff8080)) }", tmp_path)
    size = 64
    img = pv.render(m, pv.PreviewSettings(size=size, samples=1, precision="float64"), BakeContext())
    x, y = pv.sample_grid(size, 1, (0, size))
    disc = (x * x + y * y < 0.8).reshape(size, size)
    expect = pv.checker(x, y).reshape(size, size, 3)[disc]
    assert np.allclose(img[disc][:, 0], expect[:, 0])
    assert np.allclose(img[disc][:, 1], expect[:, 1] * (128 / 255), atol=1e-6)


def test_lighting_varies_over_the_sphere(compiled, tmp_path):
    m = compiled("material lit { output color(front: #ffffff * light(direct)) }", tmp_path)
    size = 64
    img = pv.render(m, pv.PreviewSettings(size=size, samples=1))
    upper_left = img[world_to_pixel(-0.5, 0.5, size)][0]
    lower_right = img[world_to_pixel(0.5, -0.5, size)][0]
    assert upper_left > lower_right + 0.2      # the key light is at the upper left


def test_nan_pixels_are_magenta(compiled, tmp_path):
    m = compiled("material bad { output color(front: #000000 / 0) }", tmp_path)
    img = pv.render(m, pv.PreviewSettings(size=32, samples=1), FLAT)
    assert img[16, 16].tolist() == list(pv.NAN_COLOR)


def test_supersampling_antialiases_the_rim(compiled, tmp_path):
    m = compiled("material w { output color(front: #ffffff) }", tmp_path)
    one = pv.render(m, pv.PreviewSettings(size=48, samples=1), FLAT)
    many = pv.render(m, pv.PreviewSettings(size=48, samples=16), FLAT)
    levels = lambda im: len({tuple(c) for c in im.reshape(-1, 3).round(6).tolist()})
    assert levels(many) > levels(one) + 10


def test_png_of_the_asked_size_and_deterministic(tmp_path):
    m = compile_paths([str(STDLIB / "marble.mat")]).program.materials[0]
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    pv.preview_to_file(m, str(a), pv.PreviewSettings(size=40, samples=4))
    pv.preview_to_file(m, str(b), pv.PreviewSettings(size=40, samples=4))
    assert a.read_bytes() == b.read_bytes()
    spec, px = read_png(a)
    assert (spec.width, spec.height, spec.nchannels) == (40, 40, 3)
    assert len({tuple(p) for p in px.reshape(-1, 3).tolist()}) > 50
    assert not list(tmp_path.glob(".*"))      # no temporary left behind


def test_exr_is_linear(compiled, tmp_path):
    import OpenImageIO as oiio
    m = compiled("material g { output color(front: rgb(0.25, 0.5, 0.75)) }", tmp_path)
    out = tmp_path / "g.exr"
    pv.preview_to_file(m, str(out), pv.PreviewSettings(size=16, samples=1), FLAT)
    buf = oiio.ImageBuf(str(out))
    assert np.allclose(np.asarray(buf.getpixel(8, 8)), (0.25, 0.5, 0.75))


def test_errors_are_diagnostics(compiled, tmp_path):
    m = compiled("material t { output color(front: texture(3, geometry(\"map_u\", \"map_v\", \"\"))) }", tmp_path)
    with pytest.raises(MatcError) as e:
        pv.render(m, pv.PreviewSettings(size=8))
    assert [d.code for d in e.value.diagnostics] == ["E700"]
    with pytest.raises(MatcError) as e:
        pv.render(m, pv.PreviewSettings(size=8, label="audio"))
    assert e.value.diagnostics[0].code == "E701"
    with pytest.raises(MatcError) as e:
        pv.PreviewSettings(size=0, samples=2).check()
    assert {d.code for d in e.value.diagnostics} == {"E901"}
    with pytest.raises(MatcError):
        pv.image_kind("x.jpg")


def test_preview_lights_replace_only_the_default():
    assert pv.preview_context().lights == pv.PREVIEW_LIGHTS
    mine = (LightSource("point", (0.0, 0.0, 3.0), (1.0, 1.0, 1.0)),)
    assert pv.preview_context(BakeContext(lights=mine)).lights == mine
    assert pv.preview_context(BakeContext(lights=())).lights == ()


@pytest.mark.slow
def test_gallery_renders_every_stdlib_material(tmp_path):
    written = pv.render_gallery(str(tmp_path), size=16, samples=1)
    names = sorted(Path(w).stem for w in written)
    assert "glass" in names and "checker" in names and "lod" in names
    for w in written:
        spec, _ = read_png(w)
        assert (spec.width, spec.height) == (16, 16)


# --------------------------------------------------------------------------- the command


def test_cli_writes_a_png(tmp_path):
    out = tmp_path / "p.png"
    r = run_cli("preview", str(STDLIB / "glass.mat"), "-o", str(out), "--size", "24", "--samples", "1")
    assert r.returncode == 0, r.stderr
    spec, _ = read_png(out)
    assert (spec.width, spec.height) == (24, 24)


@pytest.mark.parametrize("args, rc, code", [
    (["common.mat"], 2, "E901"),                               # no material
    (["checker.mat", "--bitmap", "4=missing.png"], 2, "E703"),
    (["marble.mat", "--label", "audio"], 1, "E701"),
    (["marble.mat", "--samples", "3"], 2, "E901"),
    (["marble.mat", "--light", "sideways"], 2, "E901"),
    (["marble.mat", "--scene", "nope.json"], 2, "E702"),
    (["nope.mat"], 2, "E112"),
])
def test_cli_errors_are_diagnostics_not_tracebacks(tmp_path, args, rc, code):
    out = tmp_path / "p.png"
    r = run_cli("preview", *args, "-o", str(out), "--size", "8", cwd=STDLIB)
    assert r.returncode == rc, r.stderr
    assert f"[{code}]" in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_bad_output_extension_and_directory(tmp_path):
    r = run_cli("preview", str(STDLIB / "marble.mat"), "-o", str(tmp_path / "p.jpg"), "--size", "8")
    assert r.returncode == 2 and "[E901]" in r.stderr
    r = run_cli("preview", str(STDLIB / "marble.mat"), "-o", str(tmp_path / "no" / "p.png"), "--size", "8")
    assert r.returncode == 2 and "[E900]" in r.stderr and "Traceback" not in r.stderr


def test_cli_scene_that_renders_only_the_front_gives_a_whole_sphere(tmp_path):
    src = tmp_path / "s.mat"
    src.write_text("material s { output color(front: #ff0000, back: #0000ff) }", encoding="utf-8")
    scene = tmp_path / "scene.json"
    scene.write_text('{"version": 1, "outputs": {"color": ["front"]}}', encoding="utf-8")
    size = 32
    r, c = world_to_pixel(0.4, 0.4, size)
    both, front = tmp_path / "both.png", tmp_path / "front.png"
    plain = ("--view", "Un-tone-mapped")        # the sRGB curve alone: full red stays 255
    assert run_cli("preview", str(src), "-o", str(both), "--size", str(size), "--light", "none", *plain).returncode == 0
    res = run_cli("preview", str(src), "--scene", str(scene), "-o", str(front), "--size", str(size), *plain)
    assert res.returncode == 0, res.stderr
    assert "[N704]" in res.stderr
    assert read_png(both)[1][r, c].tolist() == [0, 0, 255]
    assert read_png(front)[1][r, c].tolist() == [255, 0, 0]


MOVING = 'material mv {\n    output color(front: rgb(1, 0.5, 0.2) * light() + reflection() * 0.3 + ' \
         'rgb(0.1, 0.2, 0.3) * animation("t"))\n}\n'


@pytest.mark.parametrize("name, frames, exposure", [("p.png", 0, 0.0), ("p.png", 0, 1.5), ("p.exr", 0, 0.0),
                                                     ("p.gif", 0, 0.0), ("a.gif", 3, 0.0), ("a.gif", 2, -1.0)])
def test_a_preview_encoded_band_by_band_is_byte_for_byte_the_one_kept_whole(compiled, tmp_path, monkeypatch, name,
                                                                           frames, exposure):
    """The command line's preview is encoded a band at a time as it is
    rendered and keeps no linear pixels; the API's keeps them: the files are
    the same bytes (here in bands of 20 rows: two whole and a short last;
    each band is a display transform of its own, ~35 ms whatever its size)."""
    from matc.imageio.tonemap import DisplayTransform
    monkeypatch.setattr(pv, "BAND_SAMPLES", 48 * 4 * 20)
    mat = compiled(MOVING, tmp_path)
    settings = pv.PreviewSettings(size=48, samples=4, animate=pv.TimeRange(0.0, 1.0, frames) if frames else None,
                                  display=DisplayTransform(exposure=exposure))
    kept = pv.preview_to_file(mat, str(tmp_path / f"kept_{name}"), settings)
    assert kept.shape == (48, 48, 3)
    assert pv.preview_to_file(mat, str(tmp_path / f"streamed_{name}"), settings, keep_pixels=False) is None
    assert (tmp_path / f"kept_{name}").read_bytes() == (tmp_path / f"streamed_{name}").read_bytes()


def test_a_streamed_still_holds_a_band_not_the_picture(compiled, tmp_path, monkeypatch):
    """Written band by band, a still's allocations do not grow with its size
    past a band (256² and 512² in bands of 2^14 samples, four and sixteen
    bands, as 1024² and 2048² are in the bands of 2^18 a command takes: the
    same property at a sixteenth of the pixels, the margin a sixteenth of
    4 MiB); keeping the pixels adds a linear frame (512² x 24 bytes, 6 MiB)."""
    import tracemalloc
    from matc.imageio.tonemap import DisplayTransform
    monkeypatch.setattr(pv, "BAND_SAMPLES", 1 << 14)
    raw = DisplayTransform(view="Raw")      # the same bands through OpenColorIO, at a seventh of ACES 2.0's CPU
    mat = compiled('material m { output color(front: rgb(1, 0.5, 0.2) * light()) }\n', tmp_path)
    pv.preview_to_file(mat, str(tmp_path / "warm.png"), pv.PreviewSettings(size=16, samples=1))  # the studio image
    peaks = {}
    for size, keep in ((256, False), (512, False), (512, True)):
        tracemalloc.start()
        pv.preview_to_file(mat, str(tmp_path / f"{size}{keep}.png"),
                           pv.PreviewSettings(size=size, samples=1, display=raw), keep_pixels=keep)
        peaks[size, keep] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peaks[512, False] < peaks[256, False] + (4 << 20) // 16, peaks
    assert peaks[512, True] > peaks[512, False] + 512 * 512 * 20, peaks     # most of a float64 frame
