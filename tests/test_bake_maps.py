"""Texture sets: matc bake --map / matc.bake_set (matc-bake(1), TEXTURE SETS)."""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import cli_support

import matc
from matc.diagnostics import MatcError
from matc.engines.bands import BakeSettings
from matc.run.maps import MapOptions

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def small(n=8, **kw):
    return BakeSettings(width=n, height=n, **kw)


def baked(text, maps, *, n=8, options=None, context=None, name="m.mat", **kw):
    res = matc.bake_set(matc.Source(text, name), None, maps=maps, settings=small(n, **kw), map_options=options,
                        context=context)
    assert res.ok, res.diagnostics
    return res


NOISY = """material m {
    uv  = geometry("map_u", "map_v", "")
    n   = noise(perlin, uv * 4)
    alb = ramp(n, channel: red, mode: smooth) {
        0.0: rgb(0.1, 0.2, 0.3)
        1.0: rgb(0.9, 0.6, 0.3)
    }
    output color(front: alb * light(direct_and_ambient, falloff: 0.2))
    output displacement(front: n * 0.05)
}
"""

LIGHTS = matc.ContextOptions(lights=["directional:1,0,1:0.3,0.5,0.7"], environment="uniform:0.1,0.2,0.05")


def test_albedo_times_light_bakes_to_albedo():
    res = baked(NOISY, ["albedo", "color"], context=LIGHTS)
    px = res.pixels["m"]
    ref = matc.bake_set(matc.Source(NOISY.replace(" * light(direct_and_ambient, falloff: 0.2)", ""), "a.mat"),
                        None, maps=["color"], settings=small(), context=LIGHTS).pixels["m"]["color"]
    assert np.array_equal(px["albedo"], ref)
    assert not np.allclose(px["color"], px["albedo"])      # the lights of the context do show in color
    assert res.diagnostics == []


def test_albedo_drops_reflection_and_transparency_and_reflection_map_is_its_weight():
    text = """material m {
        a = rgb(0.2, 0.4, 0.6)
        output color(front: a * light() + rgb(0.5, 0.25, 0.1) * reflection() + transparency() * 0.3)
    }
    """
    px = baked(text, ["albedo", "reflection"], context=LIGHTS).pixels["m"]
    assert np.allclose(px["albedo"], [0.2, 0.4, 0.6])
    assert np.allclose(px["reflection"], [0.5, 0.25, 0.1])


def test_reflection_of_a_colour_without_lighting_is_zero():
    px = baked("material m { output color(front: rgb(0.3, 0.6, 0.9)) }\n", ["reflection", "albedo"]).pixels["m"]
    assert np.array_equal(px["reflection"], np.zeros_like(px["reflection"]))
    assert np.allclose(px["albedo"], [0.3, 0.6, 0.9])


def test_albedo_follows_the_alternative_the_context_takes():
    text = """material m {
        output color(front: alternative(rgb(1, 0, 0) * light(), rgb(0, 0, 1) * light()))
    }
    """
    px = baked(text, ["albedo"], context=matc.ContextOptions(alternative="b")).pixels["m"]["albedo"]
    assert np.allclose(px, [0, 0, 1])


def test_labels_are_maps():
    text = """material m {
        output color(front: rgb(1, 1, 1))
        output displacement(front: rgb(0.3, 0.3, 0.3))
        output gloss(front: rgb(0.25, 0.5, 0.75))
    }
    """
    px = baked(text, ["gloss", "displacement"]).pixels["m"]
    assert np.allclose(px["gloss"], [0.25, 0.5, 0.75])
    assert px["displacement"].shape == (8, 8, 1) and np.allclose(px["displacement"], 0.3)   # absolute


def test_color_map_is_the_label_bake():
    px = baked(NOISY, ["color"], context=LIGHTS).pixels["m"]["color"]
    single = matc.bake_texture(matc.Source(NOISY, "m.mat"), settings=small(engine="numpy"), context=LIGHTS).pixels
    assert np.array_equal(px, single)


def test_not_separable_albedo_is_a_warning_naming_the_fragment():
    text = """material m {
        toon = ramp(light(), channel: red, mode: square) {
            0.0: rgb(0, 0, 0)
            0.5: rgb(1, 1, 1)
        }
        output color(front: toon)
    }
    """
    res = baked(text, ["albedo"])
    assert [d.code for d in res.diagnostics] == ["W710"]
    assert "ramp 'toon'" in res.diagnostics[0].message
    assert res.exit_status() == 0


def test_a_fragment_that_lowers_to_two_warns_once():
    """saturate() is a min and a max with one span: one W710 for it, one for the ramp."""
    text = """material m {
        toon = ramp(saturate(light()), channel: red, mode: square) {
            0.0: rgb(0, 0, 0)
            0.5: rgb(1, 1, 1)
        }
        output color(front: toon)
    }
    """
    res = baked(text, ["albedo"])
    assert [d.code for d in res.diagnostics] == ["W710", "W710"]
    assert ["clamp at 2:21" in d.message for d in res.diagnostics] == [True, False]


def ramp_material(expr, scale):
    return f"""material m {{
        g = geometry("map_u", "map_v", "")
        output color(front: rgb(1, 1, 1))
        output displacement(front: rgb(1, 1, 1) * {expr} * {scale})
    }}
    """


@pytest.mark.parametrize("convention, sign", [("opengl", 1.0), ("directx", -1.0)])
def test_normal_of_a_linear_ramp_is_a_constant_tilt(convention, sign):
    a = 0.5
    # h = a * (u + 2v) / 3 from (u, v, 0) through rgb(1,1,1) * g: channels u, v, 0 -> (u + v + 0) / 3
    text = ramp_material("g", a * 3)
    opts = MapOptions(normal_strength=2.0, normal_convention=convention)
    px = baked(text, ["normal"], options=opts, samples=4).pixels["m"]["normal"]
    gu = gv = 2.0 * a                       # strength x dh/du (and dh/dv)
    n = np.array([-gu, -gv * sign, 1.0]) / math.sqrt(gu * gu + gv * gv + 1.0)
    assert np.allclose(px, n * 0.5 + 0.5, atol=1e-5)


def test_normal_of_a_u_ramp_tilts_only_x():
    px = baked(ramp_material("geometry(\"map_u\", \"map_u\", \"map_u\")", 0.25), ["normal"], n=16).pixels["m"]["normal"]
    n = np.array([-0.25, 0.0, 1.0]) / math.sqrt(1 + 0.25 ** 2)
    assert np.allclose(px, n * 0.5 + 0.5, atol=1e-5)


def test_flat_material_gives_the_flat_normal():
    px = baked(ramp_material("1", 0.3), ["normal"]).pixels["m"]["normal"]
    assert np.array_equal(px, np.broadcast_to(np.float32([0.5, 0.5, 1.0]), px.shape))


def test_normal_differentiates_the_evaluated_height_not_the_pixels():
    # a ripple much finer than the image: quantised height would be noise, the slope is still exact
    text = ramp_material('geometry("map_u", "map_u", "map_u")', 0.001)
    px = baked(text, ["normal"], n=4).pixels["m"]["normal"]
    assert np.allclose(px[..., 0], (-0.001 / math.sqrt(1 + 1e-6)) * 0.5 + 0.5, atol=1e-6)


def read(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float")).reshape(spec.height, spec.width, -1)
    attrs = {a.name: a.value for a in spec.extra_attribs if a.name.startswith("matc:")}
    inp.close()
    return px, attrs


@pytest.mark.parametrize("ext", ["png", "exr"])
def test_height_is_normalised_with_its_range_recorded(tmp_path, ext):
    text = ramp_material('geometry("map_u", "map_u", "map_u")', 0.2)
    res = matc.bake_set(matc.Source(text, "m.mat"), str(tmp_path / f"{{map}}.{ext}"), maps=["height"],
                        settings=small(8, pixel_type="float" if ext == "exr" else None))
    assert res.ok, res.diagnostics
    px, attrs = read(tmp_path / f"height.{ext}")
    assert px.shape == (8, 8, 1)
    assert px.min() == 0.0 and px.max() == 1.0
    lo, hi = float(attrs["matc:height_min"]), float(attrs["matc:height_max"])
    assert lo == pytest.approx(0.2 * 0.5 / 8, rel=1e-5) and hi == pytest.approx(0.2 * 7.5 / 8, rel=1e-5)
    assert attrs["matc:height_range"] == "normalized" and attrs["matc:map"] == "height"
    assert res.sets[0].get("height").metadata["matc:height_min"] == attrs["matc:height_min"]


def test_absolute_height_keeps_the_values():
    text = ramp_material('geometry("map_u", "map_u", "map_u")', 0.2)
    px = baked(text, ["height"], options=MapOptions(height_range="absolute")).pixels["m"]["height"]
    assert px[0, 0, 0] == pytest.approx(0.2 * 0.5 / 8, rel=1e-5)


def test_maps_share_their_subgraphs(monkeypatch):
    from matc.ir.fragments import Noise
    from matc.engines import evaluate as ev
    calls = {}
    real = ev._Evaluator.fragment

    def counting(self, fid, frag, vals):
        if isinstance(frag, Noise):
            calls[len(self.points["u"])] = calls.get(len(self.points["u"]), 0) + 1
        return real(self, fid, frag, vals)
    monkeypatch.setattr(ev._Evaluator, "fragment", counting)
    monkeypatch.setenv("MATC_BAKE_THREADS", "1")
    baked(NOISY, ["albedo", "color", "height"])
    assert calls == {64: 1}                 # one band, one noise for three maps
    calls.clear()
    baked(NOISY, ["albedo", "color", "height", "normal"])
    # the band's one walk of every root at its 64 samples, the displacement's fragments at the 4 x 8 samples
    # around them too, which the normal differentiates across (matc.run.map_bands.ring_apart): no point twice
    assert calls == {64 + 32: 1}
    calls.clear()
    baked(NOISY, ["normal"])                # a normal alone: the same points, no walk at the 9 x 9 corners
    assert calls == {64 + 32: 1}


def test_a_normals_ring_of_samples_joins_the_band_for_the_displacements_fragments_alone(monkeypatch):
    """Where other roots are baked, a band's pixels fill a tile (BAND_POINTS) and the normal's ring of
    samples is evaluated for the displacement's fragments alone: the ring's points would otherwise take every
    root's fragments (the albedo's ramp) and the band's rows would shrink to make room for them.  Those
    fragments take the ring's points beside the band's in the same walk (matc.engines.evaluate's
    evaluate_joined): a walk of the ring apart paid each of them its fixed cost again a band."""
    from matc.engines.bands import BAND_POINTS
    from matc.ir.fragments import Light, Noise, Ramp
    from matc.engines import evaluate as ev
    walked = []
    real = ev._Evaluator.fragment

    def counting(self, fid, frag, vals):
        walked.append((len(self.points["u"]), type(frag)))
        return real(self, fid, frag, vals)
    monkeypatch.setattr(ev._Evaluator, "fragment", counting)
    monkeypatch.setenv("MATC_BAKE_THREADS", "1")
    width = 128
    px = baked(NOISY, ["albedo", "normal"], n=width, samples=1).pixels["m"]
    rows = BAND_POINTS // width                     # every band but the last: its rows fill a tile
    ring = 2 * width + 2 * rows
    at_band = {t for n, t in walked if n == BAND_POINTS}
    at_both = {t for n, t in walked if n == BAND_POINTS + ring}
    assert Noise in at_both and Noise not in at_band and not at_both & {Light, Ramp}, (at_both, at_band)
    assert Ramp in at_band and not [n for n, _ in walked if n == ring]       # no walk of the ring alone
    # the same bits as the ring walked apart, as the normal alone and another engine's normal are made
    from matc.run import map_bands
    monkeypatch.setattr(map_bands, "BAND_POINTS", 0)    # bands of a row, each "past a tile": the ring apart
    walked.clear()
    apart = baked(NOISY, ["albedo", "normal"], n=width, samples=1).pixels["m"]
    assert {n for n, t in walked if t is Noise} == {width, 2 * width + 2}
    for name in ("albedo", "normal"):
        assert px[name].tobytes() == apart[name].tobytes(), name


def test_pattern_writes_every_material(tmp_path):
    text = NOISY + "material second { output color(front: rgb(1, 0, 0)) }\n"
    res = matc.bake_set(matc.Source(text, "two.mat"), str(tmp_path / "{material}_{map}.png"), maps=["albedo"],
                        settings=small())
    assert res.ok, res.diagnostics
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m_albedo.png", "second_albedo.png"]
    assert [ts.material for ts in res.sets] == ["m", "second"]


@pytest.mark.parametrize("pattern, maps, words", [
    ("x.png", ["albedo", "color"], "put {map} in -o"),
    ("{map}.png", ["albedo"], "put {material} in -o"),
    ("{size}_{map}.png", ["albedo"], "{size}"),
    ("{map!r}.png", ["albedo"], "{map}"),
])
def test_bad_patterns(tmp_path, pattern, maps, words):
    text = NOISY + "material second { output color(front: rgb(1, 0, 0)) }\n"
    res = matc.bake_set(matc.Source(text, "two.mat"), str(tmp_path / pattern), maps=maps, settings=small())
    assert res.exit_status() == 2 and words in res.diagnostics[0].message
    assert list(tmp_path.iterdir()) == []


def test_names_that_collide_after_cleaning(tmp_path):
    text = """material a { output color(front: rgb(1, 0, 0)) }\n"""
    res = matc.bake_set(matc.Source(text, "a.mat"), str(tmp_path / "{map}"), maps=["color", "albedo"],
                        settings=small())
    assert res.exit_status() == 2       # no extension: E901 before any work
    from matc.run.set_run import output_paths
    with pytest.raises(MatcError) as e:
        output_paths("out/{material}.png", ["a b", "a_b"], ["color"])
    assert "to one file" in e.value.diagnostics[0].message


def test_a_failing_map_leaves_no_file_of_the_set(tmp_path):
    (tmp_path / "m_normal.png").mkdir()     # a directory where one map goes
    res = matc.bake_set(matc.Source(NOISY, "m.mat"), str(tmp_path / "{material}_{map}.png"),
                        maps=["albedo", "normal", "height"], settings=small())
    assert res.exit_status() == 2 and res.diagnostics[0].code == "E900"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m_normal.png"]


def gl_or_skip():
    from matc.engines.gl_compute import gl_refusal
    why = gl_refusal()
    if why is not None:
        pytest.skip(why)


def bits(a):
    return np.ascontiguousarray(a).view(np.uint32)


@pytest.mark.gl
@pytest.mark.parametrize("samples", [1, 4])
def test_a_set_bakes_on_gl_to_numpys_bits(samples):
    """A set on gl (once refused: a shader per root, the colour, the albedo variant and
    the lobe weights each an output of their own) is numpy's set to the bit, the normal's
    slope numpy's on any engine; the compute form at 1 sample, the points form at 4."""
    gl_or_skip()
    maps = ["color", "albedo", "roughness", "orm", "normal", "height"]
    want = baked(NOISY, maps, n=12, samples=samples, engine="numpy", context=LIGHTS)
    got = baked(NOISY, maps, n=12, samples=samples, engine="gl", context=LIGHTS)
    assert want.engine.startswith("numpy") and got.engine.startswith("gl (")
    for name in maps:
        assert np.array_equal(bits(got.pixels["m"][name]), bits(want.pixels["m"][name])), name


def test_a_single_bake_of_any_map_is_the_sets_map():
    """--label takes every map of a set (once E701 for all but output labels): a single
    bake is a set of one map, the same pixels as that map of a larger set."""
    want = baked(NOISY, ["albedo", "roughness", "height"], context=LIGHTS).pixels["m"]
    for name in ("albedo", "roughness", "height"):
        single = matc.bake_texture(matc.Source(NOISY, "m.mat"), settings=small(label=name), context=LIGHTS)
        assert single.ok and np.array_equal(single.pixels, want[name]), (name, single.diagnostics)
    # beside a normal, the height is the walk's framed heights (one sample a pixel): the same bits
    for samples in (1, 4):
        alone = baked(NOISY, ["height"], context=LIGHTS, samples=samples).pixels["m"]["height"]
        framed = baked(NOISY, ["albedo", "normal", "height"], context=LIGHTS, samples=samples).pixels["m"]["height"]
        assert alone.tobytes() == framed.tobytes(), samples
    lacks = matc.bake_texture(matc.Source(NOISY, "m.mat"), settings=small(label="nosuch"))
    assert [d.code for d in lacks.diagnostics] == ["E701"]      # neither a label nor a map: as it always was
    from matc.run.runs import prepare_bake
    got, job = prepare_bake(matc.Source(NOISY, "m.mat"), settings=small(label="displacement"))
    assert job is not None and job.settings.label == "displacement"      # a label's job: its bands on a cluster
    got, job = prepare_bake(matc.Source(NOISY, "m.mat"), settings=small(label="albedo"))
    assert job is None and [d.code for d in got.diagnostics] == ["E901"]    # a cluster's bands are a label's


def cli(*args, cwd):
    return cli_support.matc("bake", *args, cwd=cwd, text=True)


@pytest.mark.slow
def test_cli_writes_the_set_and_reports_json(tmp_path):
    (tmp_path / "m.mat").write_text(NOISY)
    r = cli("m.mat", "--map", "albedo", "--map", "normal", "--map", "height", "--map", "color",
            "-o", "out_{material}_{map}.png", "--size", "8", "-f", "json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["format"] == "matc-bake-set" and "numpy" in got["engine"]
    [one] = got["sets"]
    assert [(m["map"], m["role"], m["path"]) for m in one["maps"]] == [
        ("albedo", "color", "out_m_albedo.png"), ("normal", "data", "out_m_normal.png"),
        ("height", "data", "out_m_height.png"), ("color", "color", "out_m_color.png")]
    assert all((tmp_path / m["path"]).is_file() for m in one["maps"])


@pytest.mark.parametrize("args, status, words", [
    (["--map", "shiny", "-o", "{map}.png"], 2, "known maps: color, albedo, normal, height, reflection"),
    (["--map", "normal", "-o", "{map}.png"], 1, "has no 'displacement' output"),
    (["--map", "height", "--map", "albedo", "-o", "one.png"], 2, "put {map} in -o"),
    (["--map", "albedo", "-o", "nowhere/{map}.png"], 2, "does not exist"),
    (["--map", "albedo", "--label", "color", "-o", "{map}.png"], 2, "--label"),
])
@pytest.mark.slow
def test_cli_bad_input(tmp_path, args, status, words):
    (tmp_path / "flat.mat").write_text("material flat { output color(front: rgb(1, 0, 0)) }\n")
    r = cli("flat.mat", "--size", "4", *args, cwd=tmp_path)
    assert r.returncode == status, r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.mat"]


@pytest.mark.slow
def test_old_format_spelling_is_still_the_pixel_type(tmp_path):
    (tmp_path / "flat.mat").write_text("material flat { output color(front: rgb(1, 0, 0)) }\n")
    r = cli("flat.mat", "--size", "4", "--format", "float", "-o", "x.exr", cwd=tmp_path)
    assert r.returncode == 0 and "use --pixel-type" in r.stderr


TRIVIAL_HEIGHT = """material ramp {
    uv = geometry("map_u", "map_v", "")
    output color(front: uv)
    output displacement(front: uv * 0.5)
}
"""


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and /proc/self/status are Linux's")
@pytest.mark.slow
def test_a_normalised_height_map_bakes_in_the_memory_of_a_small_one(tmp_path):
    # the height map's range is known at the end: it was held whole (23 bytes
    # a pixel in float64, 370 MiB more at 4096²); its bands are spooled to disk
    from robust_support import BOUNDED_ENV, run_subprocess, vm_peak
    src = tmp_path / "ramp.mat"
    src.write_text(TRIVIAL_HEIGHT)

    def argv(n):
        return ["bake", str(src), "--map", "height", "-o", str(tmp_path / f"{n}_{{map}}.exr"), "--size", str(n),
                "--samples", "1", "--precision", "float64"]
    small = vm_peak(argv(64))
    r = run_subprocess(argv(4096), memory_bytes=small + (192 << 20), env=BOUNDED_ENV, timeout=300)
    assert r.status == 0, r.err[-2000:]
    px, attrs = read(tmp_path / "4096_height.exr")
    assert px.shape == (4096, 4096, 1) and px.min() == 0.0 and px.max() == 1.0
    assert sorted(os.listdir(tmp_path)) == ["4096_height.exr", "64_height.exr", "ramp.mat"]     # no spool left


@pytest.mark.parametrize("height_range", ["normalized", "absolute"])
def test_a_spooled_height_file_is_the_height_baked_to_memory(tmp_path, height_range):
    # 256 rows are four bands: spooled, ranged and read back band by band
    from matc.run.set_baker import normalized
    options = MapOptions(height_range=height_range)
    want = baked(NOISY, ["height"], n=256, options=options, samples=1).pixels["m"]["height"]
    res = matc.bake_set(matc.Source(NOISY, "m.mat"), str(tmp_path / "{map}.exr"), maps=["height"],
                        settings=small(256, samples=1), map_options=options)
    assert res.ok, res.diagnostics
    px, attrs = read(tmp_path / "height.exr")
    assert np.array_equal(px, want) and os.listdir(tmp_path) == ["height.exr"]
    lo, hi = float(attrs["matc:height_min"]), float(attrs["matc:height_max"])
    if height_range == "absolute":
        assert np.array_equal(normalized(px, lo, hi), baked(NOISY, ["height"], n=256, samples=1).pixels["m"]["height"])


@pytest.mark.parametrize("values", [[0.5, -2.0, 3.0], [float("nan"), 1.0, 2.0], [float("inf"), -1.0, 0.25],
                                    [-float("inf"), 4.0], [-0.0, 0.0, 1.0], [0.0, -0.0], [-3.0, -0.0],
                                    [float("nan")], [float("inf"), float("nan")], []])
def test_a_heights_finite_range_is_the_least_and_largest_of_its_finite_values(values):
    """finite_range's two reductions where every value is finite give the masked values' least and
    largest, the same zero among them (-0 and +0 compared by their bits), NaN and inf left out."""
    from matc.run.set_baker import finite_range
    h = np.array(values, dtype=np.float32).reshape(-1, 1)
    finite = h[np.isfinite(h)]
    want = (float(finite.min()), float(finite.max())) if finite.size else None
    got = finite_range(np.ascontiguousarray(np.repeat(h, 3, axis=1))[:, 1:2])       # a strided view, as a band's
    assert repr(got) == repr(want)
