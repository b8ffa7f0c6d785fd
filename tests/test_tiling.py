"""Tileable bakes (matc bake --tileable): the tiling analysis
(matc.passes.tiling), periodic noise (matc.semantics.noise.Tiling realised
by matc.engines.noise) and the seam of the baked textures."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_support import matc
from matc import api
from matc.compiler import compile_paths
from matc.passes.tiling import Affine, analyse_tiling, shape_kind
from matc.engines import noise
from matc.engines.bands import BakeSettings
from matc.ir.context import BakeContext, LightSource
from matc.engines.evaluate import output_root
from matc.run.seam import seam
from matc.semantics.noise import UNTILED, Tiling, in_range
from matc.system.inputs import Source

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
SIZE = 128


def _material(text: str):
    res = compile_paths([Source(text, "t.mat")])
    assert res.program is not None, [d.message for d in res.diagnostics]
    return res.program.materials[0]


def _analyse(text: str, context=None):
    m = _material(text)
    return m, analyse_tiling(m, output_root(m, "color", "front"), "front", context or BakeContext())


def _mat(body: str) -> str:
    return f'material t {{\n    uv = geometry("map_u", "map_v", "")\n{body}\n}}\n'


# --------------------------------------------------------------------------- the analysis


def test_noise_over_uv_times_a_whole_number_gets_that_period():
    m, a = _analyse(_mat("    n = noise(perlin, uv * 8)\n    output color(front: n)"))
    assert a.diagnostics == () and a.tiles
    assert list(a.noise.values()) == [Tiling((8, 8, 256), (1.0, 1.0, 1.0))]


def test_each_axis_gets_its_own_period_and_an_offset_does_not_matter():
    _, a = _analyse(_mat("    n = noise(point, uv * rgb(4, 6, 1) + 0.25)\n    output color(front: n)"))
    assert a.tiles and list(a.noise.values()) == [Tiling((4, 6, 256), (1.0, 1.0, 1.0))]


def test_affine_values_carry_their_coefficients():
    m, a = _analyse(_mat("    w = uv * 2 - 1\n    output color(front: noise(perlin, w))"))
    w = next(fid for fid, f in m.fragments.items() if f.name == "w")
    x, y, z = a.shapes[w]
    assert isinstance(x, Affine) and (x.c, x.cu, x.cv) == (-1.0, 2.0, 0.0)
    assert isinstance(y, Affine) and (y.c, y.cu, y.cv) == (-1.0, 0.0, 2.0)
    assert z == -1.0 and shape_kind(a.shapes[w]) == "affine"


def test_a_fractional_span_is_scaled_to_the_nearest_whole_number_with_a_warning():
    m, a = _analyse(_mat("    n = noise(perlin, uv * 5.6)\n    output color(front: n)"))
    (t,) = a.noise.values()
    assert t.period == (6, 6, 256)
    assert t.scale[0] == pytest.approx(6 / 5.6) and t.scale[2] == 1.0
    (d,) = a.diagnostics
    assert d.code == "W721" and "noise 'n'" in d.message and d.span is not None
    assert "its x (5.6u) spans 5.6" in d.message and "its y (5.6v)" in d.message and "span 6" in d.message
    assert a.tiles


def test_half_a_cell_rounds_up():
    _, a = _analyse(_mat("    n = noise(perlin, uv * 2.5)\n    output color(front: n)"))
    assert [t.period for t in a.noise.values()] == [(3, 3, 256)]


def test_a_span_that_is_a_multiple_of_the_lattice_needs_no_wrap_and_a_tiny_one_is_constant():
    for scale in ("512", "0.0000001"):
        _, a = _analyse(_mat(f"    n = noise(perlin, uv * {scale})\n    output color(front: n)"))
        assert a.noise == {} and a.diagnostics == ()


def test_a_coordinate_outside_the_lattice_period_keeps_a_power_of_two():
    _, a = _analyse(_mat("    n = noise(perlin, uv * 6 + 1000)\n    output color(front: n)"))
    (t,) = a.noise.values()
    assert t.period == (2, 2, 256)
    assert any(d.code == "W721" and "repeats every 2 cells" in d.message for d in a.diagnostics)


def test_a_ramp_over_u_cannot_tile_and_is_named_with_its_span():
    m, a = _analyse(_mat("    r = ramp(uv, channel: red) {\n        0: rgb(0, 0, 0)\n        1: rgb(1, 1, 1)\n    }\n"
                         "    output color(front: r)"))
    (d,) = a.diagnostics
    assert d.code == "W720" and "ramp 'r'" in d.message and "u" in d.message
    assert d.span is not None and d.span.line == 3
    assert not a.tiles and shape_kind(a.shapes[output_root(m, "color", "front")]) == "non-periodic"


def test_an_output_that_is_u_itself_cannot_tile():
    _, a = _analyse(_mat("    output color(front: uv)"))
    assert [d.code for d in a.diagnostics] == ["W720"] and "does not repeat" in a.diagnostics[0].message


def test_a_point_light_cannot_tile_a_directional_one_can():
    text = 'material t {\n    l = light(direct)\n    output color(front: l)\n}\n'
    assert _analyse(text)[1].diagnostics == ()
    ctx = BakeContext(lights=(LightSource("point", (0.5, 0.5, 1.0)),))
    (d,) = _analyse(text, ctx)[1].diagnostics
    assert d.code == "W720" and "point light" in d.message and "light 'l'" in d.message


def test_a_bitmap_tiles_when_mapped_a_whole_number_of_times():
    assert _analyse(_mat("    output color(front: texture(4, uv * 3))"))[1].diagnostics == ()
    (d,) = _analyse(_mat("    output color(front: texture(4, uv * 1.5))"))[1].diagnostics
    assert d.code == "W720" and "bitmap" in d.message


def test_noise_of_noise_and_lighting_tile():
    _, a = _analyse(_mat("    n = noise(perlin, uv * 4 + noise(perlin, uv * 2))\n"
                         "    output color(front: n * light(direct_and_ambient) + reflection())"))
    assert a.diagnostics == () and a.tiles


# --------------------------------------------------------------------------- periodic noise


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_tiled_walk_with_the_lattice_period_is_the_untiled_noise_bit_for_bit(dtype):
    rng = np.random.default_rng(1)
    pts = np.concatenate([rng.uniform(-600, 600, (4000, 3)), rng.uniform(-3, 3, (4000, 3)),
                          [[-256.0, 255.999, 0.0], [1e9, -1e9, 7.5]]]).astype(dtype)
    fast = noise.perlin(*pts.T, dtype)
    tiled = noise._perlin_tiled(*pts.T, UNTILED, np.dtype(dtype))
    assert np.array_equal(fast, tiled)


def test_the_numpy_cells_are_wrap_cell_for_every_period():
    from matc.semantics.noise import wrap_cell
    c = np.arange(-300, 300)
    for p in range(1, 257):
        assert np.array_equal(noise._wrapped_cells(c, p, (-1, 0, 1))[1], wrap_cell(c + 1, p)), p
        assert all(0 <= wrap_cell(int(i), p) < p for i in (-511, -257, 0, 511))


@pytest.mark.parametrize("kind", [0, 1, 2, 3])
@pytest.mark.parametrize("period", [(1, 1, 1), (5, 8, 3), (6, 256, 7), (256, 2, 256)])
def test_tiled_noise_repeats_after_its_period_exactly(kind, period):
    rng = np.random.default_rng(kind)
    # a grid of 1/64: x and x + P are exact, so are their fractions
    pts = np.round(rng.uniform(-120, 120, (3000, 3)) * 64) / 64
    math = noise.NoiseMath(np.float32)
    at = in_range(math, kind, *pts.T.astype(np.float32), period)
    for axis in range(3):
        moved = pts.copy()
        moved[:, axis] += period[axis]
        assert np.array_equal(at, in_range(math, kind, *moved.T.astype(np.float32), period)), axis
    untiled = in_range(math, kind, *pts.T.astype(np.float32))
    assert not np.array_equal(at, untiled)


# --------------------------------------------------------------------------- the seam


def _checker(tmp_path) -> str:
    import OpenImageIO as oiio
    px = (np.indices((8, 8)).sum(axis=0) % 2).astype(np.float32)
    img = np.repeat(px[:, :, None], 3, axis=2)
    path = str(tmp_path / "checker.exr")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(8, 8, 3, oiio.FLOAT))
    out.write_image(img)
    out.close()
    return path


def _bake(path: Path, tileable: bool, bitmaps=()):
    res = api.bake_texture(str(path), None, settings=BakeSettings(width=SIZE, height=SIZE, engine="numpy",
                                                                  tileable=tileable),
                           context=api.ContextOptions(bitmaps=bitmaps))
    assert res.pixels is not None, [d.message for d in res.diagnostics]
    return res


def _stdlib_materials():
    return sorted(p for p in STDLIB.glob("*.mat") if p.name != "common.mat")


@pytest.mark.parametrize("path", _stdlib_materials(), ids=lambda p: p.stem)
def test_every_stdlib_material_that_the_analysis_says_tiles_has_no_seam(path, tmp_path):
    bitmaps = [f"{n}={_checker(tmp_path)}" for n in (4, 7)] if path.stem in ("checker", "lod") else []
    tiled = _bake(path, True, bitmaps)
    if any(d.code == "W720" for d in tiled.diagnostics):
        pytest.skip(f"{path.stem} cannot tile: {tiled.diagnostics[0].message}")
    s = seam(tiled.pixels)
    assert s.tiles, f"{path.stem}: wrap {s.wrap} > largest neighbour step {s.inside}"


#: continuous noise (point noise steps anyway: see the test after)
NOISES = {
    "terrain": None,            # a stdlib material: fbm noise through ramps
    "perlin_scaled": "noise(perlin, uv * 4.6 + 0.3)",
    "perlin": "noise(perlin, uv * 5)",
    "perlin_signed": "noise(perlin_signed, uv * rgb(3, 7, 1)) * 0.5 + 0.5",
    "warped": "noise(perlin, uv * 4 + noise(perlin_signed, uv * 2) * 0.5)",
}


@pytest.mark.parametrize("name", sorted(NOISES))
def test_without_tileable_noise_shows_a_seam_and_with_it_none(name, tmp_path):
    if NOISES[name] is None:
        path = STDLIB / f"{name}.mat"
    else:
        path = tmp_path / "n.mat"
        path.write_text(_mat(f"    output color(front: {NOISES[name]})"))
    plain = seam(_bake(path, False).pixels)
    tiled_bake = _bake(path, True)
    assert not any(d.code == "W720" for d in tiled_bake.diagnostics)
    tiled = seam(tiled_bake.pixels)
    assert not plain.tiles and plain.wrap > tiled.wrap
    assert tiled.tiles, f"wrap {tiled.wrap} > largest neighbour step {tiled.inside}"


@pytest.mark.parametrize("kind", ["perlin", "perlin_signed", "point", "point_signed"])
def test_a_tiled_bake_shifted_by_one_texture_is_the_same_bit_for_bit(kind, tmp_path):
    """Point noise changes abruptly between cells, so a seam is no larger than
    other steps even untiled: its wrap is checked by shifting the plane by one
    texture in u and v, which must change nothing ((u + 1) * 6 is exact)."""
    here, shifted = tmp_path / "a.mat", tmp_path / "b.mat"
    here.write_text(_mat(f"    output color(front: noise({kind}, uv * 6))"))
    shifted.write_text(_mat(f"    output color(front: noise({kind}, (uv + rgb(1, 1, 0)) * 6))"))
    assert np.array_equal(_bake(here, True).pixels, _bake(shifted, True).pixels)
    assert not np.array_equal(_bake(here, False).pixels, _bake(shifted, False).pixels)


def test_seam_measure_of_a_ramp_over_u():
    img = np.tile(np.linspace(0.0, 1.0, 16)[None, :, None], (4, 1, 3))
    s = seam(img)
    assert s.wrap == 1.0 and s.inside == pytest.approx(1 / 15) and not s.tiles
    assert not s.meets and s.lines[0] == pytest.approx((1.0, 1 / 15))


def test_a_seam_along_a_whole_edge_shows_per_line_between_hard_edges():
    """Scattered hard dots, over a gentle ramp in u that does not come back
    (0 to 0.3) or a triangle that does: no pixel steps across the wrap more
    than at a dot, so the pixel measure says both tile; per line the ramp's
    wrap steps 0.3 all the way down, more than any line inside: it does not
    meet, the triangle does."""
    r, c = np.mgrid[0:32, 0:32]
    dots = ((r % 8 == 0) & (c % 8 == 4)).astype(float)      # repeats every 32 pixels too
    ramp = dots + 0.3 * c / 31
    triangle = dots + 0.3 * (1 - np.abs(c - 16) / 16)
    s, t = seam(ramp), seam(triangle)
    assert s.tiles and not s.meets and s.line_ratio > 1.0
    assert t.tiles and t.meets


def test_the_seam_of_bands_is_the_seam_of_the_whole():
    from matc.run.seam import SeamMeter
    img = np.random.default_rng(3).uniform(size=(23, 17, 3))
    meter = SeamMeter()
    for y in range(0, 23, 5):
        meter.add(img[y:y + 5])
    assert meter.seam() == seam(img)


# --------------------------------------------------------------------------- the command


def test_bake_tileable_writes_the_setting_and_warns_where_it_cannot(tmp_path):
    src = tmp_path / "r.mat"
    src.write_text(_mat("    r = ramp(uv, channel: red) {\n        0: rgb(0, 0, 0)\n        1: rgb(1, 1, 1)\n    }\n"
                        "    output color(front: r * noise(perlin, uv * 4))"))
    out = tmp_path / "r.exr"
    r = matc("bake", src, "--tileable", "--size", "16", "-q", "--engine", "numpy", "-o", out, text=True)
    assert r.returncode == 0, r.stderr
    assert "[W720]" in r.stderr and "ramp 'r'" in r.stderr and "Traceback" not in r.stderr
    import OpenImageIO as oiio
    spec = oiio.ImageInput.open(str(out)).spec()
    assert json.loads(spec.getattribute("matc:settings"))["tileable"] is True
    assert "--tileable" in matc("bake", "--help", text=True).stdout
