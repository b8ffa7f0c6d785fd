"""--tileable with texture sets: every map's noise wraps, the maps record
whether the set tiles, and packages repeat only what tiles."""
from __future__ import annotations

import json

import OpenImageIO as oiio

from cli_support import ROOT, matc
from matc.run.seam import seam

TERRAIN = ROOT / "matc" / "data" / "stdlib_materials" / "terrain.mat"
WOOD = ROOT / "matc" / "data" / "stdlib_materials" / "wood.mat"


def _read(path):
    inp = oiio.ImageInput.open(str(path))
    px, spec = inp.read_image(oiio.FLOAT), inp.spec()
    inp.close()
    return px, spec


def test_a_tileable_set_wraps_every_map_and_says_so(tmp_path):
    r = matc("bake", str(TERRAIN), "--map", "albedo", "--map", "height", "--map", "normal", "-o",
             str(tmp_path / "{map}.png"), "--size", "64", "--samples", "1", "--tileable", "--gltf",
             str(tmp_path / "m.gltf"))
    assert r.returncode == 0, r.stderr
    for name in ("albedo", "height"):
        px, spec = _read(tmp_path / f"{name}.png")
        assert spec.get_string_attribute("matc:tileable") == "true"
        assert seam(px).ratio <= 1.0
    plain = matc("bake", str(TERRAIN), "--map", "height", "-o", str(tmp_path / "plain_{map}.exr"), "--size", "64",
                 "--samples", "1")
    assert plain.returncode == 0
    px, spec = _read(tmp_path / "plain_height.exr")
    assert spec.get_string_attribute("matc:tileable") == "" and seam(px).ratio > 1.0
    sampler = json.loads((tmp_path / "m.gltf").read_text())["samplers"][0]
    assert sampler["wrapS"] == sampler["wrapT"] == 10497        # REPEAT


def test_a_set_that_cannot_tile_warns_once_and_packages_clamp(tmp_path):
    r = matc("bake", str(WOOD), "--map", "albedo", "--map", "color", "-o", str(tmp_path / "{map}.png"),
             "--size", "32", "--samples", "1", "--tileable", "--gltf", str(tmp_path / "w.gltf"))
    assert r.returncode == 0, r.stderr
    err = r.stderr.decode()
    assert err.count("[W720]") >= 1 and len(set(l for l in err.splitlines() if "[W720]" in l)) == err.count("[W720]")
    assert _read(tmp_path / "albedo.png")[1].get_string_attribute("matc:tileable") == "false"
    sampler = json.loads((tmp_path / "w.gltf").read_text())["samplers"][0]
    assert sampler["wrapS"] == 33071                            # CLAMP_TO_EDGE
