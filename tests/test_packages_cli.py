"""matc bake --gltf / --mtlx on the command line: the set they need baked in
the same run and packaged (checked by the Khronos validator and MaterialX,
through test_packages' helpers), and what is refused before any pixel is
baked, with its exit status, leaving nothing behind."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from cli_support import matc
from test_packages import _clean, _validated, _validator_report

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
MARBLE = str(STDLIB / "marble.mat")
TWO = f'''import "{STDLIB.as_posix()}/common.mat"
material flat {{ output color(front: lit(rgb(0.2, 0.4, 0.6))) }}
material bumpy {{
    n = turbulence(uv_scaled(4))
    output color(front: lit(n))
    output displacement(front: n * 0.01)
}}
'''


def _bake(tmp_path, *args, source=MARBLE):
    return matc("bake", source, "--size", "16", *args, text=True, cwd=tmp_path)


def _refused(tmp_path, *args, code: str, status: int = 2, source=MARBLE) -> str:
    before = sorted(os.listdir(tmp_path))
    r = _bake(tmp_path, *args, source=source)
    assert r.returncode == status, r.stderr
    assert f"[{code}]" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert sorted(os.listdir(tmp_path)) == before            # no map, no package, no temporary file
    return r.stderr


@pytest.mark.slow
def test_gltf_and_mtlx_bake_the_maps_they_need_and_pass_their_validators(tmp_path):
    (tmp_path / "maps").mkdir()
    r = _bake(tmp_path, "-o", "maps/{material}_{map}.png", "--gltf", "marble.gltf", "--mtlx", "marble.mtlx",
              "-f", "json")
    assert r.returncode == 0, r.stderr
    written = [m["map"] for m in json.loads(r.stdout)["sets"][0]["maps"]]
    # asked for by the packages, none by --map: marble's polish reflects, so its base colour is base_color,
    # with glTF's orm and MaterialX's metallic and roughness maps (matc-bake(1), PACKAGES)
    assert written == ["base_color", "orm", "specular", "normal", "metallic", "roughness", "height"]
    assert sorted(os.listdir(tmp_path / "maps")) == sorted(f"marble_{m}.png" for m in written)
    report = _validator_report(tmp_path / "marble.gltf")
    _clean(report)
    assert report["issues"]["numInfos"] == 0
    doc = json.loads((tmp_path / "marble.gltf").read_text())
    # the specular tint is white (marble's reflection is grey): a default, no KHR_materials_specular; and the
    # polish is a dielectric's of one fall-off, so metallic and roughness are factors, not the orm map
    assert [i["uri"] for i in doc["images"]] == ["maps/marble_base_color.png", "maps/marble_normal.png"]
    pbr = doc["materials"][0]["pbrMetallicRoughness"]
    assert pbr["metallicFactor"] == 0.0 and pbr["roughnessFactor"] == pytest.approx(0.05)
    assert "extensionsUsed" not in doc
    assert _validated(tmp_path / "marble.mtlx")[1] == (True, "")


@pytest.mark.slow
def test_maps_asked_for_come_first_and_a_glb_embeds_them(tmp_path):
    r = _bake(tmp_path, "--map", "color", "--map", "albedo", "-o", "{map}.png", "--gltf", "m.glb", "-f", "json")
    assert r.returncode == 0, r.stderr
    assert [m["map"] for m in json.loads(r.stdout)["sets"][0]["maps"]] == ["color", "albedo", "base_color", "orm",
                                                                           "specular", "normal"]
    _clean(_validator_report(tmp_path / "m.glb"))


@pytest.mark.slow
def test_several_materials_one_package_each_and_no_normal_where_nothing_displaces(tmp_path):
    src = tmp_path / "two.mat"
    src.write_text(TWO)
    r = _bake(tmp_path, "-o", "{material}_{map}.png", "--gltf", "{material}.gltf", "--mtlx", "{material}.mtlx",
              source=str(src))
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "flat_normal.png").exists() and (tmp_path / "bumpy_normal.png").exists()
    flat = json.loads((tmp_path / "flat.gltf").read_text())
    assert "normalTexture" not in flat["materials"][0] and flat["materials"][0]["name"] == "flat"
    for name in ("flat", "bumpy"):
        _clean(_validator_report(tmp_path / f"{name}.gltf"))
        assert _validated(tmp_path / f"{name}.mtlx")[1][0]


def test_several_materials_need_material_in_the_package_name(tmp_path):
    src = tmp_path / "two.mat"
    src.write_text(TWO)
    assert "put {material} in it" in _refused(tmp_path, "-o", "{material}_{map}.png", "--gltf", "all.gltf",
                                              code="E901", source=str(src))
    assert "not {map}" in _refused(tmp_path, "-o", "{material}_{map}.png", "--mtlx", "{map}.mtlx",
                                   code="E901", source=str(src))


@pytest.mark.parametrize("option,name,wanted", [("--gltf", "m.json", ".gltf or .glb"), ("--mtlx", "m.xml", ".mtlx")])
def test_a_package_without_its_suffix(tmp_path, option, name, wanted):
    assert wanted in _refused(tmp_path, "-o", "m_{map}.png", option, name, code="E901")


def test_what_a_package_cannot_take(tmp_path):
    assert "PNG or JPEG" in _refused(tmp_path, "-o", "m_{map}.exr", "--gltf", "m.gltf", code="E901")
    assert "OpenGL (+Y)" in _refused(tmp_path, "-o", "m_{map}.png", "--normal-convention", "directx",
                                     "--mtlx", "m.mtlx", code="E901")
    assert "put {map} in -o" in _refused(tmp_path, "-o", "m.png", "--mtlx", "m.mtlx", code="E901")
    r = _bake(tmp_path, "-o", "m.png", "--label", "color", "--gltf", "m.gltf")
    assert r.returncode == 2 and "--gltf packages a texture set; --label is for a single output" in r.stderr
    assert not os.listdir(tmp_path)


def test_a_material_without_a_colour_output(tmp_path):
    src = tmp_path / "bump.mat"
    src.write_text("material bump { output displacement(front: rgb(0.1, 0.1, 0.1)) }\n")
    _refused(tmp_path, "-o", "b_{map}.png", "--gltf", "b.gltf", code="E701", status=1, source=str(src))


def test_a_package_over_an_input(tmp_path):
    """A hard link to the source (found by identity) and the source by another name."""
    source = tmp_path / "m.mat"
    source.write_text(Path(MARBLE).read_text().replace('import "common.mat"',
                                                       f'import "{STDLIB.as_posix()}/common.mat"'))
    os.link(source, tmp_path / "same.gltf")
    os.symlink("m.mat", tmp_path / "named.mtlx")
    for option, package in (("--gltf", "same.gltf"), ("--mtlx", "named.mtlx")):
        assert "an input of this run" in _refused(tmp_path, "-o", "m_{map}.png", option, package, code="E900",
                                                  source=str(source))


def test_a_package_over_a_map_or_the_other_package(tmp_path):
    os.symlink("m_base_color.png", tmp_path / "m.gltf")           # dangling: compared by where it leads
    assert "m.gltf: it is the same file as m_base_color.png once symbolic links are followed, another output" in \
        _refused(tmp_path, "-o", "m_{map}.png", "--gltf", "m.gltf", code="E900")
    os.symlink("p.gltf", tmp_path / "p.mtlx")
    assert "p.mtlx: it is the same file as p.gltf once" in \
        _refused(tmp_path, "-o", "m_{map}.png", "--gltf", "p.gltf", "--mtlx", "p.mtlx", code="E900")


@pytest.mark.parametrize("link, target", [("a.gltf", "b_albedo.png"), ("a_albedo.png", "b.mtlx"),
                                          ("b.mtlx", "a.gltf"), ("b_albedo.png", "../two.mat")])
def test_every_output_of_a_run_against_every_other_across_materials(tmp_path, link, target):
    """One material's package or map planted as a link to another material's
    output (or to an input) is refused before any work, naming both."""
    src = tmp_path / "two.mat"
    src.write_text("material b { output color(front: rgb(1, 0, 0)) }\n"
                   "material a { output color(front: rgb(0, 1, 0)) }\n")
    (tmp_path / "so").mkdir()
    os.symlink(target, tmp_path / "so" / link)
    r = _bake(tmp_path, "-o", "so/{material}_{map}.png", "--gltf", "so/{material}.gltf", "--mtlx",
              "so/{material}.mtlx", source=str(src))
    assert r.returncode == 2, r.stderr
    line = next(l for l in r.stderr.splitlines() if "[E900]" in l)
    assert f"so/{link}" in line and ("an input" in line if target == "../two.mat" else f"so/{target}" in line), line
    assert os.listdir(tmp_path / "so") == [link]            # nothing baked, the link as it was
    assert os.readlink(tmp_path / "so" / link) == target


def test_a_package_needs_a_directory(tmp_path):
    assert "does not exist" in _refused(tmp_path, "-o", "m_{map}.png", "--gltf", "no/m.gltf", code="E900")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes to any directory")
def test_an_unwritable_directory(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert "not writable" in _refused(tmp_path, "-o", "m_{map}.png", "--gltf", "locked/m.gltf", code="E900")
    finally:
        locked.chmod(0o700)


def test_packages_are_deterministic(tmp_path):
    got = []
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        r = _bake(tmp_path / run, "-o", "{map}.png", "--gltf", "m.gltf", "--mtlx", "m.mtlx")
        assert r.returncode == 0, r.stderr
        got.append([(tmp_path / run / name).read_bytes() for name in ("m.gltf", "m.mtlx")])
    assert got[0] == got[1]


def _wraps(tmp_path, source: str) -> tuple:
    """(glTF's wrapS and wrapT, MaterialX's address modes, stderr) of a --tileable bake's packages."""
    import re
    r = _bake(tmp_path, "--tileable", "-o", "{material}_{map}.png", "--gltf", "p.gltf", "--mtlx", "p.mtlx",
              source=source)
    assert r.returncode == 0, r.stderr
    sampler = json.loads((tmp_path / "p.gltf").read_text())["samplers"][0]
    modes = set(re.findall(r'name="[uv]addressmode" type="string" value="(\w+)"', (tmp_path / "p.mtlx").read_text()))
    return (sampler["wrapS"], sampler["wrapT"]), modes, r.stderr


@pytest.mark.parametrize("name", ["brick", "tiles", "marble"])
def test_the_stdlib_tile_patterns_package_with_repeating_samplers(tmp_path, name):
    """brick, tiles and marble tile (their floor and mod patterns, their
    veins): the packages repeat, and no W720 says otherwise."""
    gltf, mtlx, stderr = _wraps(tmp_path, str(STDLIB / f"{name}.mat"))
    assert gltf == (10497, 10497) and mtlx == {"periodic"}, stderr
    assert "W720" not in stderr


def test_a_material_that_does_not_tile_keeps_clamping_samplers(tmp_path):
    src = tmp_path / "ramp.mat"
    src.write_text('material ramped {\n    r = ramp(geometry("map_u", "map_v", ""), channel: red) {\n'
                   '        0: rgb(0, 0, 0)\n        1: rgb(1, 1, 1)\n    }\n    output color(front: r)\n}\n')
    gltf, mtlx, stderr = _wraps(tmp_path, str(src))
    assert gltf == (33071, 33071) and mtlx == {"clamp"}
    assert "[W720]" in stderr and "the packages clamp them to the edge [N722]" in stderr    # measured, and said


def test_where_the_analysis_is_unsure_the_measured_seam_decides_and_a_note_says_so(tmp_path):
    """max(u - 2, 0) is 0 on the plane, but a clamp of u is past the analysis
    (W720): the seam of the tiled noise is measured, no larger than its steps
    inside, so the packages repeat."""
    src = tmp_path / "unsure.mat"
    src.write_text('material unsure {\n    uv = geometry("map_u", "map_v", "")\n'
                   '    output color(front: noise(perlin, uv * 4) + max(uv - 2, 0))\n}\n')
    gltf, mtlx, stderr = _wraps(tmp_path, str(src))
    assert "[W720]" in stderr and "the packages repeat them [N722]" in stderr and "mean per line" in stderr
    assert gltf == (10497, 10497) and mtlx == {"periodic"}


#: material -> (glTF extensions, pbrMetallicRoughness entries that are textures, MaterialX inputs from images)
PBR_PACKAGES = [
    ("gold", ["KHR_materials_specular"], {"baseColorTexture"}, {"base_color", "specular_color"}),
    ("glass", ["KHR_materials_transmission"], {"baseColorTexture"}, {"base_color", "transmission_color"}),
    ("water", ["KHR_materials_ior", "KHR_materials_specular", "KHR_materials_transmission"],
     {"baseColorTexture", "metallicRoughnessTexture"},
     {"base_color", "specular_roughness", "specular_color", "transmission", "transmission_color", "normal"}),
]


@pytest.mark.parametrize("name, extensions, textures, images", PBR_PACKAGES, ids=[p[0] for p in PBR_PACKAGES])
@pytest.mark.slow
def test_reflecting_and_transmitting_materials_package_their_lobes(tmp_path, name, extensions, textures, images):
    """gold, glass and water through --gltf and --mtlx: metalness, roughness,
    transmission, ior and specular colour as textures or, where a map is one
    value, factors; the glTF passes the Khronos validator, the MaterialX
    document validate()."""
    r = _bake(tmp_path, "-o", "{material}_{map}.png", "--gltf", "p.gltf", "--mtlx", "p.mtlx", "--samples", "1",
              source=str(STDLIB / f"{name}.mat"))
    assert r.returncode == 0, r.stderr
    report = _validator_report(tmp_path / "p.gltf")
    _clean(report)
    doc = json.loads((tmp_path / "p.gltf").read_text())
    assert doc["extensionsUsed"] == extensions
    mat = doc["materials"][0]
    pbr = mat["pbrMetallicRoughness"]
    assert {k for k in pbr if k.endswith("Texture")} == textures
    assert doc["images"][0]["uri"] == f"{name}_base_color.png"
    if "metallicRoughnessTexture" in textures:
        assert doc["images"][pbr["metallicRoughnessTexture"]["index"]]["uri"] == f"{name}_orm.png"
    else:           # one metalness and one roughness over the plane, as factors: gold a metal, glass not
        metal, rough = (1.0, 0.2) if name == "gold" else (0.0, 0.0488)
        assert pbr["metallicFactor"] == metal and pbr["roughnessFactor"] == pytest.approx(rough, abs=1e-3)
    if "KHR_materials_ior" in extensions:
        assert mat["extensions"]["KHR_materials_ior"] == {"ior": 1.33}
    mx, (ok, why) = _validated(tmp_path / "p.mtlx")
    assert (ok, why) == (True, "")
    surface = mx.getNode(f"{name}_surface")
    assert {i.getName() for i in surface.getInputs() if i.getConnectedNode() is not None} == images
    if name in ("glass", "water"):
        ior = surface.getInput("specular_IOR").getValue()
        assert ior == pytest.approx(1.5 if name == "glass" else 1.33)


def test_a_clear_transparency_is_a_transmission_factor(tmp_path):
    src = tmp_path / "clear.mat"
    src.write_text("material clear { output color(front: transparency(falloff: 0.25, ior: 1.5)) }\n")
    r = _bake(tmp_path, "-o", "{map}.png", "--gltf", "c.gltf", source=str(src))
    assert r.returncode == 0, r.stderr
    mat = json.loads((tmp_path / "c.gltf").read_text())["materials"][0]
    assert mat["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    assert mat["pbrMetallicRoughness"]["roughnessFactor"] == 0.25
    assert mat["extensions"] == {"KHR_materials_transmission": {"transmissionFactor": 1.0}}   # ior 1.5: glTF's own
