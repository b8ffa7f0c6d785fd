"""The physically based maps of a texture set (matc-bake(1), MAPS; matc.run.pbr):
hand-worked values on small graphs, the documented formulas on every stdlib
material, the packed maps' channels read back from their files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import matc
from cli_support import matc as matc_cli
from matc.engines.bands import BakeSettings
from matc.srgb import srgb_encode

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat") if p.name != "common.mat")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SCALARS = ("metallic", "roughness", "transmission", "ior", "opacity")
#: A dielectric's most head-on reflectance (matc-bake(1), metallic): an index of 2's, ((2 - 1) / (2 + 1))^2.
F0 = 1 / 9
#: metallic and roughness of mix(0.8 light, 0.8 reflection of fall-off 0.4, 0.25): the reflection's 0.2
#: less a dielectric's F0 of it is metal, over the light's 0.6
M, R = (0.2 - F0) / (0.8 - F0), 0.4


def _baked(source, maps, n=4, **kw):
    res = matc.bake_set(source, None, maps=maps, settings=BakeSettings(width=n, height=n, samples=1, **kw))
    assert res.ok, res.diagnostics
    return res


def _material(colour: str):
    return matc.Source(f"material m {{ output color(front: {colour}) }}\n", "m.mat")


#: colour -> the derived maps' values, worked by hand from matc-bake(1)'s formulas.
HAND_WORKED = [
    # a pure reflection: metal, its fall-off the roughness, its colour the base colour and the tint
    ("rgb(1, 0.66, 0.15) * reflection(falloff: 0.3)",
     dict(metallic=1, roughness=0.3, transmission=0, opacity=1, ior=1.5, base_color=(1, 0.66, 0.15),
          specular=(1, 0.66, 0.15))),
    # a pure light term: a rough dielectric, no reflection (a white tint)
    ("rgb(0.2, 0.4, 0.6) * light(direct_and_ambient)",
     dict(metallic=0, roughness=1, transmission=0, opacity=1, base_color=(0.2, 0.4, 0.6), specular=(1, 1, 1))),
    # a 50/50 mix of a grey light term and a grey reflection: a dielectric's F0 of the reflection's 0.4 is
    # dielectric specular, the rest is metal
    ("mix(rgb(0.8, 0.8, 0.8) * light(), reflection(falloff: 0.4) * rgb(0.8, 0.8, 0.8), 0.5)",
     dict(metallic=(0.4 - F0) / (0.8 - F0), roughness=0.4, transmission=0,
          base_color=(0.8 - F0 + F0 * (0.4 - F0) / (0.8 - F0),) * 3)),
    # a clear coat: an untinted reflection, 0.06 head-on, over red paint: a dielectric, the paint its base colour
    ("mix(rgb(0.45, 0.01, 0.02) * light(), reflection(falloff: 0.0), 0.06)",
     dict(metallic=0, roughness=0, base_color=(0.423, 0.0094, 0.0188), specular=(1, 1, 1))),
    # steel: an untinted reflection brighter head-on than any dielectric's is a metal's
    ("reflection(falloff: 0.3) * 0.6", dict(metallic=1, roughness=0.3, base_color=(0.6, 0.6, 0.6))),
    # glass: a Fresnel-weighted reflection, 0.04 head-on, over a transparency: all transmitted, no metal
    ("mix(transparency(falloff: 0.05, ior: 1.5), reflection(falloff: 0.02), 0.04)",
     dict(metallic=0, transmission=1, opacity=0, ior=1.5, base_color=(0.96, 0.96, 0.96))),
    # a transparency of index 1.5: all transmitted
    ("transparency(falloff: 0.1, ior: 1.5)",
     dict(metallic=0, roughness=0.1, transmission=1, opacity=0, ior=1.5, base_color=(1, 1, 1))),
    # a quarter of it through a transparency of index 1.33, the rest lit paint
    ("rgb(0.6, 0.6, 0.6) * light() * 0.75 + transparency(ior: 1.33) * rgb(0.45, 0.45, 0.45) * 0.5",
     dict(metallic=0, transmission=0.225 / (0.45 + 0.225), ior=1.33)),
    # two reflections of different fall-off: roughness by weight
    ("reflection(falloff: 0.2) * 0.75 + reflection(falloff: 0.6) * 0.25",
     dict(metallic=1, roughness=0.3)),
    # no lighting at all: nothing to weigh
    ("rgb(0.3, 0.3, 0.3)", dict(metallic=0, roughness=1, transmission=0, base_color=(0.3, 0.3, 0.3))),
]


@pytest.mark.parametrize("colour, expected", HAND_WORKED, ids=[c for c, _ in HAND_WORKED])
def test_derived_maps_match_hand_worked_values(colour, expected):
    px = _baked(_material(colour), list(expected)).pixels["m"]
    for name, want in expected.items():
        got = px[name]
        assert got.shape == (4, 4, len(np.atleast_1d(want))), name
        assert np.allclose(got, want, atol=1e-6), (name, got[0, 0], want)


#: colours whose lobe weights are finite but add up past float32's largest value (3.4e38) -> the maps worked
#: as if they did not: the same shares as at a small scale (a dielectric's 1/9 nothing beside 1e38s)
HUGE = [
    ("rgb(3e38, 3e38, 3e38) * reflection(falloff: 0.3)", dict(metallic=1, roughness=0.3, base_color=(3e38,) * 3)),
    ("rgb(3e38, 3e38, 3e38) * light() * 0.5 + rgb(3e38, 3e38, 3e38) * reflection(falloff: 0.3) * 0.5",
     dict(metallic=0.5, roughness=0.3, transmission=0)),
    ("rgb(3e38, 3e38, 3e38) * light() * 0.5 + rgb(3e38, 2e38, 3e38) * reflection(falloff: 0.3) * 0.5",
     dict(metallic=(8 / 3) / (3 + 8 / 3))),
    # two transparencies: |T| and the weighted sum of their indices overflow, the ior is their mean
    ("transparency(ior: 1.4) * rgb(1.5e38, 1.5e38, 1.5e38) + transparency(ior: 2.5) * rgb(1.5e38, 1.5e38, 1.5e38)",
     dict(transmission=1, opacity=0, metallic=0, ior=1.95)),
]


@pytest.mark.parametrize("colour, expected", HUGE, ids=[c for c, _ in HUGE])
def test_weights_whose_sum_overflows_give_the_maps_of_their_shares(colour, expected):
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no overflow of numpy's on the way
        px = _baked(_material(colour), [*expected, *SCALARS]).pixels["m"]
    for name in SCALARS:
        assert np.isfinite(px[name]).all(), name
    for name, want in expected.items():
        assert np.allclose(px[name], want, rtol=1e-5, atol=1e-6), (name, px[name][0, 0], want)


def test_packed_maps_hold_their_channels():
    px = _baked(_material("mix(rgb(0.8, 0.8, 0.8) * light(), reflection(falloff: 0.4) * 0.8, 0.25)"),
                ["orm", "hdrp_mask", "urp_metallic", "metallic", "roughness"]).pixels["m"]
    m, r = px["metallic"][..., 0], px["roughness"][..., 0]
    assert np.allclose(m, M) and np.allclose(r, 0.4)
    assert np.allclose(px["orm"], np.stack([np.ones_like(m), r, m], -1))
    assert np.allclose(px["hdrp_mask"], np.stack([m, np.ones_like(m), np.ones_like(m), 1 - r], -1))
    assert np.allclose(px["urp_metallic"], np.stack([m, m, m, 1 - r], -1))


def test_a_sets_lighting_variants_compute_what_they_share_once(tmp_path, compiled):
    """Every variant but the albedo's turns the light black, so ``stone * light`` is one fragment for
    all of them; a lobe without fragments (no transparency) is the colour with the lighting off, its
    weight a constant 0, not a walk of that variant again minus itself."""
    from matc.ir.context import BakeContext
    from matc.ir.fragments import Color, fragment_key
    from matc.run.maps import plan_set
    material = compiled("material m {\n    uv = geometry(\"map_u\", \"map_v\", \"\")\n"
                        "    mask = noise(perlin, uv * 3)\n    stone = noise(perlin, uv * 8) * rgb(0.5, 0.4, 0.3)\n"
                        "    shine = mix(reflection(falloff: 0.1) * rgb(1, 0.7, 0.2), reflection(falloff: 0.5), mask)\n"
                        "    output color(front: mix(stone * light(), shine, mask))\n}\n", tmp_path)
    plan = plan_set(material, ["albedo", "roughness", "metallic", "orm"], "front", BakeContext())
    added = [f for fid, f in plan.material.fragments.items() if fid not in material.fragments]
    keys = [(fragment_key(f), f.span, f.name) for f in added]
    assert len(keys) == len(set(keys))
    inputs = next(m.inputs for m in plan.maps if m.name == "metallic")
    assert plan.material.fragments[inputs[2]] == Color(red=0.0, green=0.0, blue=0.0)
    # a variant's copy of stone * light: the albedo's (light white) and one for the rest (light black)
    muls = [f for f in added if getattr(f, "data_a", None) is not None and
            material.fragments.get(f.data_a) is not None and type(material.fragments[f.data_a]).__name__ == "Blender"]
    assert len(muls) == 2, muls


def test_blended_roughness_names_the_fragments():
    res = _baked(_material("reflection(falloff: 0.2) * 0.5 + transparency(falloff: 0.6, ior: 1.4) * 0.5"),
                 ["orm", "ior"])
    w711 = [d for d in res.diagnostics if d.code == "W711"]
    assert len(w711) == 1 and "reflection at 1:34 (0.2)" in w711[0].message
    assert "transparency at 1:67 (0.6)" in w711[0].message and w711[0].span.col == 34
    assert not [d for d in _baked(_material("reflection(falloff: 0.2) * 0.5"), ["orm"]).diagnostics
                if d.code == "W711"]


@pytest.mark.parametrize("path", STDLIB, ids=[p.stem for p in STDLIB])
def test_stdlib_maps_follow_the_documented_formulas(path):
    """Each derived map against its formula (matc-bake(1)) of the albedo and
    reflection maps, baked as maps of their own; T = base_color - A - R."""
    res = matc.bake_set(str(path), None, maps=["albedo", "reflection", "base_color", *SCALARS, "orm"],
                        settings=BakeSettings(width=4, height=4, samples=1))
    assert res.ok, res.diagnostics
    for px in res.pixels.values():
        a, r, metallic = px["albedo"], px["reflection"], px["metallic"]
        d = np.clip(r.min(-1, keepdims=True), 0, F0)        # the dielectric specular, the rest metal
        t = px["base_color"] - a - (r - d) - metallic * d
        mag = [np.abs(x).mean(-1) for x in (a, r - d, t)]
        s = sum(mag)
        want = np.where(s > 0, mag[1] / np.where(s > 0, s, 1), 0)
        transmission = np.where(s > 0, mag[2] / np.where(s > 0, s, 1), 0)
        assert np.allclose(metallic[..., 0], np.clip(want, 0, 1), atol=1e-5)
        assert np.allclose(px["transmission"][..., 0], np.clip(transmission, 0, 1), atol=1e-5)
        assert np.allclose(px["opacity"][..., 0], 1 - px["transmission"][..., 0])
        assert np.all((px["roughness"] >= 0) & (px["roughness"] <= 1))
        assert np.all(px["ior"] >= 1)
        assert np.allclose(px["orm"][..., 1:], np.concatenate([px["roughness"], px["metallic"]], -1))


#: The stdlib's metallic as matc-bake(1) states it: gold a metal; brushed steel's reflection 0.7 of its
#: colour beside a lit 0.3 (what its source says, metal for the reflection's share); car paint's clear
#: coat an untinted reflection 0.06 head-on over paint, a dielectric as glass and water are (the metallic
#: |R| / (|A| + |R|) gave it 0.30: a clear coat is not a metal, and the issue asks near 0 for it).
STDLIB_METALLIC = {"gold": (1, 1), "brushed_metal": (0.70, 0.76), "car_paint": (0, 0), "glass": (0, 0),
                   "water": (0, 0), "marble": (0, 0), "tiles": (0, 0)}


@pytest.mark.parametrize("name, bounds", STDLIB_METALLIC.items(), ids=list(STDLIB_METALLIC))
def test_stdlib_metallic_is_what_the_manual_says(name, bounds):
    res = matc.bake_set(str(ROOT / "matc" / "data" / "stdlib_materials" / f"{name}.mat"), None, maps=["metallic"],
                        settings=BakeSettings(width=8, height=8, samples=1))
    assert res.ok, res.diagnostics
    m = res.pixels[name]["metallic"]
    assert bounds[0] <= m.min() and m.max() <= bounds[1], (m.min(), m.max())


@pytest.mark.parametrize("ext, bits", [(".png", None), (".png", 16), (".tif", None), (".exr", None)])
def test_packed_maps_channel_order_read_back(tmp_path, ext, bits):
    """Each packed map's file read back with OpenImageIO: its channels in the
    engines' order, linear (data), alpha not premultiplied."""
    source = _material("mix(rgb(0.8, 0.8, 0.8) * light(), reflection(falloff: 0.4) * 0.8, 0.25)")
    res = matc.bake_set(source, str(tmp_path / f"{{map}}{ext}"), maps=["orm", "hdrp_mask", "urp_metallic"],
                        settings=BakeSettings(width=4, height=4, samples=1, bits=bits))
    assert res.ok, res.diagnostics
    m, r = M, 0.4
    want = {"orm": (1, r, m), "hdrp_mask": (m, 1, 1, 1 - r), "urp_metallic": (m, m, m, 1 - r)}
    for name, values in want.items():
        raw = oiio.ImageSpec()
        raw.attribute("oiio:UnassociatedAlpha", 1)      # the stored values, as an engine's importer reads them
        inp = oiio.ImageInput.open(str(tmp_path / f"{name}{ext}"), raw)
        assert inp is not None, oiio.geterror()
        spec, px = inp.spec(), inp.read_image(oiio.FLOAT)
        inp.close()
        assert spec.nchannels == len(values)
        assert spec.get_string_attribute("matc:role") in ("data", "") or ext == ".tif"
        step = 1 / 255 if bits is None and ext == ".png" else 1 / 65535 if ext != ".exr" else 1e-3
        assert np.allclose(px, values, atol=step), (name, px[0, 0])


BUMPY = """material bumpy {
    u = geometry("map_u", "map_v", "")
    output color(front: mix(rgb(0.8, 0.8, 0.8) * light(), reflection(falloff: 0.4) * 0.8, 0.25))
    output displacement(front: u * 0.5)
}
"""
#: preset -> {file's {map} part: (the map, its channels' values; None: not constant)}, and the normal's convention
PRESET_FILES = [
    ("gltf", {"base_color": (3, None), "orm": (3, (1, R, M)), "normal": (3, None)}, "opengl"),
    ("unreal", {"BC": (3, None), "ORM": (3, (1, R, M)), "N": (3, None), "H": (1, None)}, "directx"),
    ("unity-hdrp", {"BaseMap": (3, None), "MaskMap": (4, (M, 1, 1, 1 - R)), "Normal": (3, None),
                    "Height": (1, None)}, "opengl"),
    ("unity-urp", {"BaseMap": (3, None), "MetallicMap": (4, (M, M, M, 1 - R)), "NormalMap": (3, None),
                   "HeightMap": (1, None)}, "opengl"),
    ("godot", {"albedo": (3, None), "orm": (3, (1, R, M)), "normal": (3, None), "heightmap": (1, None)}, "opengl"),
]


def _read(path):
    raw = oiio.ImageSpec()
    raw.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), raw)
    assert inp is not None, oiio.geterror()
    spec, px = inp.spec(), inp.read_image(oiio.FLOAT)
    inp.close()
    return spec, px


@pytest.mark.parametrize("name, files, convention", PRESET_FILES, ids=[p[0] for p in PRESET_FILES])
def test_presets_write_each_engines_maps_names_and_normals(tmp_path, name, files, convention):
    """--preset: the engine's maps under its file names, packed masks in its
    channel order (read back with OpenImageIO), its normal convention recorded."""
    src = tmp_path / "bumpy.mat"
    src.write_text(BUMPY)
    res = matc.bake_set(str(src), str(tmp_path / "T_{material}_{map}.png"), maps=(), preset=name,
                        settings=BakeSettings(width=4, height=4, samples=1))
    assert res.ok, res.diagnostics
    made = sorted(p.name for p in tmp_path.glob("T_*.png"))
    assert made == sorted(f"T_bumpy_{part}.png" for part in files)
    colour = {"base_color", "BC", "BaseMap", "albedo"}
    for part, (channels, values) in files.items():
        spec, px = _read(tmp_path / f"T_bumpy_{part}.png")
        assert spec.nchannels == channels, part
        # the importers' encodings: sRGB base colour, linear data; 8 bits but the height's 16
        assert spec.get_string_attribute("oiio:ColorSpace") == (
            "srgb_rec709_scene" if part in colour else "lin_rec709_scene"), part
        assert spec.format == ("uint16" if channels == 1 else "uint8"), part
        if values is not None:
            assert np.allclose(px, values, atol=1 / 255), (part, px[0, 0])
    normal = next(m for m in res.sets[0].maps if m.map == "normal")
    assert normal.metadata["matc:normal_convention"] == convention


#: a quarter of the colour through a transparency: opacity 1 - 0.25 / (0.75 * 0.6 + 0.25)
GLAZED = "rgb(0.6, 0.6, 0.6) * light() * 0.75 + transparency(ior: 1.5) * 0.25"


@pytest.mark.parametrize("name, base, alpha", [("unity-urp", "BaseMap", True), ("unity-hdrp", "BaseMap", True),
                                               ("godot", "albedo", True), ("unreal", "BC", False),
                                               ("gltf", "base_color", False)])
def test_opacity_goes_into_the_base_maps_alpha_where_the_engine_reads_it(tmp_path, name, base, alpha):
    """Unity's Lit base map and Godot's albedo take opacity in their alpha, linear under sRGB colour, where the
    material transmits; Unreal and glTF (opacity and transmission of their own) keep an RGB base colour."""
    res = matc.bake_set(_material(GLAZED), str(tmp_path / "{map}.png"), maps=(), preset=name,
                        settings=BakeSettings(width=4, height=4, samples=1))
    assert res.ok, res.diagnostics
    spec, px = _read(tmp_path / f"{base}.png")
    assert spec.nchannels == (4 if alpha else 3)
    assert spec.get_string_attribute("oiio:ColorSpace") == "srgb_rec709_scene"
    rgb = (0.45 + 0.25) / 1.0       # the base colour: light's 0.45 and the transmitted 0.25
    assert np.allclose(px[..., :3], srgb_encode(rgb), atol=1 / 255)
    if alpha:
        assert np.allclose(px[..., 3], 1 - 0.25 / 0.7, atol=1 / 255)         # opacity, not sRGB-encoded
    assert res.sets[0].maps[0].map == ("base_color_opacity" if alpha else "base_color")


def test_an_opaque_material_keeps_an_rgb_base_map(tmp_path):
    res = matc.bake_set(_material("rgb(0.6, 0.6, 0.6) * light()"), str(tmp_path / "{map}.png"), maps=(),
                        preset="unity-urp", settings=BakeSettings(width=4, height=4, samples=1))
    assert res.ok, res.diagnostics
    assert _read(tmp_path / "BaseMap.png")[0].nchannels == 3


def test_directx_normals_flip_green(tmp_path):
    src = tmp_path / "ramp.mat"
    src.write_text('material ramp { v = geometry("map_v", "map_v", "map_v")\n'
                   '  output color(front: light())\n  output displacement(front: v * 0.5) }\n')
    greens = {}
    for name in ("gltf", "unreal"):
        res = matc.bake_set(str(src), str(tmp_path / f"{name}_{{map}}.png"), maps=(), preset=name,
                            settings=BakeSettings(width=4, height=4, samples=1))
        assert res.ok, res.diagnostics
        greens[name] = _read(tmp_path / f"{name}_{'N' if name == 'unreal' else 'normal'}.png")[1][..., 1]
    assert np.all(greens["gltf"] < 0.45)            # the height rises up v: the normal leans to -v
    assert np.allclose(greens["unreal"], 1 - greens["gltf"], atol=1 / 255)


def test_the_preset_choice_is_the_presets_table():
    """--preset's choices are matc.run.presets.PRESETS' names, in its order (one definition)."""
    from matc.commands.bake_cmd import command
    from matc.run.presets import PRESETS
    option = next(p for p in command.params if p.name == "preset")
    assert list(option.type.choices) == list(PRESETS)


def test_an_unknown_preset_is_refused():
    res = matc.bake_set(_material("light()"), None, maps=(), preset="cryengine")
    assert [d.code for d in res.diagnostics] == ["E901"] and "gltf, unreal" in res.diagnostics[0].message


@pytest.mark.parametrize("args, message", [
    (("--preset", "unreal", "--normal-convention", "opengl"), "--preset unreal writes directx normal maps"),
    (("--preset", "godot", "--label", "color"), "--preset bakes a texture set; --label is for a single output"),
])
def test_preset_usage_errors(tmp_path, args, message):
    src = tmp_path / "m.mat"
    src.write_text("material m { output color(front: light()) }\n")
    r = matc_cli("bake", str(src), "-o", "{map}.png", "--size", "4", *args, text=True, cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mat"]


@pytest.mark.parametrize("name, bits, ok", [("ior.png", None, False), ("ior.tif", None, False),
                                            ("ior.tif", "float", True), ("ior.exr", None, True)])
def test_an_ior_map_is_refused_where_it_would_clip(tmp_path, name, bits, ok):
    res = matc.bake_set(_material("transparency(ior: 1.33)"), str(tmp_path / name), maps=["ior"],
                        settings=BakeSettings(width=4, height=4, samples=1, pixel_type=bits))
    if ok:
        assert res.ok, res.diagnostics
        assert np.allclose(_read(tmp_path / name)[1], 1.33, atol=1e-3)
    else:
        assert [d.code for d in res.diagnostics] == ["E901"] and "clips" in res.diagnostics[0].message
        assert list(tmp_path.iterdir()) == []
