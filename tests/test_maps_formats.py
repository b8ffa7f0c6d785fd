"""Texture-set maps in every file format: a height map is 16-bit (PNG, TIFF)
or float (EXR) unless told otherwise; colour maps carry sRGB, data maps
linear colour-space tags."""
from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from cli_support import matc

# a smooth height over the whole map: every pixel a different level
SMOOTH = """\
material hills {
    n = noise(perlin, geometry("map_u", "map_v", "") * 3)
    output color(front: n * light())
    output displacement(front: n * 0.1)
}
"""


@pytest.fixture
def HILLS(tmp_path):
    path = tmp_path / "hills.mat"
    path.write_text(SMOOTH)
    return path


def _spec_and_pixels(path):
    inp = oiio.ImageInput.open(str(path))
    spec, px = inp.spec(), inp.read_image(oiio.FLOAT)
    inp.close()
    return spec, px


@pytest.mark.parametrize("ext, fmt", [("png", "uint16"), ("tif", "uint16"), ("exr", "float")])
def test_a_height_map_keeps_its_levels(tmp_path, ext, fmt, HILLS):
    r = matc("bake", str(HILLS), "--map", "height", "--map", "albedo", "-o", str(tmp_path / f"{{map}}.{ext}"),
             "--size", "64", "--samples", "1", "-q")
    assert r.returncode == 0, r.stderr
    spec, px = _spec_and_pixels(tmp_path / f"height.{ext}")
    assert str(spec.format) == fmt
    assert len(np.unique(px)) > 1000                # a 64 x 64 height of 8 bits would have at most 256
    albedo, _ = _spec_and_pixels(tmp_path / f"albedo.{ext}")
    if ext != "tif":                                # TIFF keeps matc's attributes in its ImageDescription
        assert spec.get_string_attribute("matc:role") == "data"
        assert albedo.get_string_attribute("matc:role") == "color"
    if ext == "png":
        assert str(albedo.format) == "uint8"
        assert albedo.get_string_attribute("oiio:ColorSpace") == "srgb_rec709_scene"
        assert spec.get_string_attribute("oiio:ColorSpace") == "lin_rec709_scene"


def test_bits_asked_for_apply_to_every_map(tmp_path, HILLS):
    r = matc("bake", str(HILLS), "--map", "height", "--map", "normal", "-o", str(tmp_path / "{map}.png"),
             "--size", "16", "--samples", "1", "--bits", "8", "-q")
    assert r.returncode == 0, r.stderr
    for name in ("height", "normal"):
        assert str(_spec_and_pixels(tmp_path / f"{name}.png")[0].format) == "uint8"


def test_an_option_that_makes_no_sense_for_one_map_refuses_the_set(tmp_path, HILLS):
    r = matc("bake", str(HILLS), "--map", "height", "--map", "albedo", "-o", str(tmp_path / "{map}.png"),
             "--size", "16", "--compression", "piz")
    assert r.returncode == 2 and b"E901" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hills.mat"]
