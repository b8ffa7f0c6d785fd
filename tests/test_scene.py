"""Scene files: reading and checking them, pruning materials to what a scene
renders, and --scene on compile, lint and bake."""
import json
from importlib import resources

import jsonschema
import pytest

from cli_support import matc
import robust_support as rs
from matc.compiler import compile_paths, lint_paths
from matc.diagnostics import MatcError
from matc.ir.fragments import Alternative, Color, Material, Output, Texture
from matc.readers.scene import apply_scene, load_scene, parse_scene

SRC = '''material m {
  g = geometry("map_u", "map_v")
  t = texture(4, g)
  a = alternative(t, rgb(1, 0, 0))
  c = geometry("color_r", "color_g", "color_b")
  output color(front: a * light(), back: c)
  output displacement(front: noise(perlin, g))
}'''

FULL = {
    "version": 1,
    "outputs": {"color": ["front"]},
    "layers": {"map_u": "u", "map_v": "v", "vertex": "position", "color_r": 0.5, "uvw": [1, 2, 3], "crease": None},
    "bitmaps": {"4": "wood.png"},
    "alternative": "auto",
    "alternatives": {"a": "b"},
    "lights": [{"type": "directional", "direction": [0, 0, 2], "color": 0.5},
               {"type": "point", "position": [0, 0, 3], "color": [1, 1, 1]}],
    "environment": {"type": "sky", "zenith": [1, 1, 1], "ground": 0},
    "normal": [0, 0, 1], "view": [0, 0, 1], "up": [0, 1, 0],
    "time": 1.5, "animations": {"pulse": 0.25},
}


def kinds(m):
    return sorted(type(f).__name__ for f in m.fragments.values())


def schema():
    return json.loads(resources.files("matc").joinpath("data/matc-scene.schema.json").read_text())


def test_schema_accepts_the_documented_example_and_parse_agrees():
    jsonschema.validate(FULL, schema())
    s = parse_scene(FULL, "/scenes/s.json")
    assert s.outputs == {"color": frozenset({"front"})}
    assert s.layers["color_r"] == (0.5,) and s.layers["uvw"] == (1.0, 2.0, 3.0) and s.layers["crease"] is None
    assert s.bitmaps == {4: "/scenes/wood.png"}                     # relative to the scene file
    assert s.lights[0].vector == (0.0, 0.0, 1.0) and s.lights[0].color == (0.5, 0.5, 0.5)
    ctx = s.context()
    assert ctx.time == 1.5 and ctx.animation("pulse") == (0.25,) * 3
    assert ctx.environment.kind == "sky" and ctx.environment.ground == (0.0, 0.0, 0.0)
    assert "crease" not in ctx.layers and ctx.layers["vertex"] == "position"
    assert ctx.bitmaps == {4: "/scenes/wood.png"}


@pytest.mark.parametrize("bad", [
    [], {"outputs": 3}, {"outputs": {"color": ["top"]}}, {"layers": {"x": "w"}}, {"layers": [1]},
    {"bitmaps": {"four": "x.png"}}, {"alternative": "c"}, {"alternatives": {"x": "auto"}},
    {"lights": [{"type": "spot"}]}, {"lights": [{"type": "point"}]}, {"environment": {"type": "cube"}},
    {"normal": [0, 0, 0]}, {"normal": [1, 2]}, {"time": "now"}, {"colour": 1}, {"version": 2},
])
def test_bad_scenes_are_e702_and_the_schema_agrees(bad):
    with pytest.raises(MatcError) as e:
        parse_scene(bad, "s.json")
    assert e.value.diagnostics[0].code == "E702"
    if bad != {"normal": [0, 0, 0]}:     # a zero vector is beyond what JSON Schema says
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema())


def test_load_scene_reports_unreadable_and_non_json(tmp_path):
    with pytest.raises(MatcError) as e:
        load_scene(str(tmp_path / "nosuch.json"))
    assert e.value.diagnostics[0].code == "E702"
    p = tmp_path / "s.json"
    p.write_text("{nope")
    with pytest.raises(MatcError) as e:
        load_scene(str(p))
    assert "not JSON" in e.value.diagnostics[0].message


def test_outputs_and_sides_are_dropped_and_reported(material):
    m, diags = apply_scene(material(SRC, "t.mat"), parse_scene({"outputs": {"color": ["front"]}}))
    assert [o.label for _, o in m.outputs()] == ["color"]
    out = m.outputs()[0][1]
    assert out.back is None and out.front is not None
    assert "Noise" not in kinds(m) and kinds(m).count("Geometry") == 1   # color_r... geometry went too
    assert all(d.code == "N704" for d in diags)
    text = " ".join(d.message for d in diags)
    assert "dropped output 'displacement'" in text and "dropped the back" in text


def test_auto_alternative_takes_b_when_the_scene_lacks_a_bitmap(material):
    m, diags = apply_scene(material(SRC, "t.mat"), parse_scene({"outputs": ["color"], "bitmaps": [],
                                                    "layers": ["map_u", "map_v", "color_r", "color_g",
                                                               "color_b"]}))
    assert "Texture" not in kinds(m) and "Alternative" not in kinds(m)
    assert any("takes path B" in d.message for d in diags)
    assert not [d for d in diags if d.code == "E700"]
    m, diags = apply_scene(material(SRC, "t.mat"), parse_scene({"outputs": ["color"], "bitmaps": [4]}))
    assert "Texture" in kinds(m) and any("takes path A" in d.message for d in diags)


def test_explicit_choice_by_binding_name_and_missing_layers(material):
    m, diags = apply_scene(material(SRC, "t.mat"), parse_scene({"alternatives": {"a": "b"}, "layers": ["map_u"]}))
    assert "Texture" not in kinds(m)
    missing = sorted(d.message.split("'")[3] for d in diags if d.code == "E700")
    assert missing == ["color_b", "color_g", "color_r", "map_v"]


def test_unlinked_chosen_path_gives_way_and_broken_graphs_survive():
    m = Material("m", {1: Color(1.0, 1.0, 1.0), 2: Alternative(None, 1), 3: Output("color", 2),
                       4: Output("color", 99)})
    got, diags = apply_scene(m, parse_scene({"alternative": "a"}))
    assert got.fragments[3].front == 1 and 2 not in got.fragments
    assert got.fragments[4].front == 99       # dangling: left for validation to report


def test_pre_existing_dead_fragments_are_kept_for_lint():
    m = Material("m", {1: Color(1.0, 1.0, 1.0), 2: Color(2.0, 2.0, 2.0), 3: Output("color", 1)})
    got, _ = apply_scene(m, parse_scene({"outputs": ["color"]}))
    assert set(got.fragments) == {1, 2, 3}
    assert apply_scene(m, None) == (m, [])


@pytest.fixture
def files(tmp_path):
    (tmp_path / "m.mat").write_text(SRC)
    (tmp_path / "s.json").write_text(json.dumps({"outputs": ["color"], "bitmaps": [],
                                                 "layers": ["map_u", "map_v"]}))
    (tmp_path / "ok.json").write_text(json.dumps({"outputs": {"color": ["front"]}, "bitmaps": [],
                                                  "layers": {"map_u": "u", "map_v": "v"}}))
    return tmp_path


def test_compile_and_lint_accept_a_scene(files):
    res = compile_paths([str(files / "m.mat")], scene=str(files / "ok.json"))
    assert res.program is not None
    (m,) = res.program.materials
    assert [o.label for _, o in m.outputs()] == ["color"]
    assert not any(isinstance(f, (Texture, Alternative)) for f in m.fragments.values())
    res = compile_paths([str(files / "m.mat")], scene=str(files / "s.json"))
    assert res.program is None and any(d.code == "E700" for d in res.diagnostics)   # color_r... missing
    diags = lint_paths([str(files / "m.mat")], scene=load_scene(str(files / "ok.json")))
    assert any(d.code == "N704" for d in diags)
    r = matc("lint", str(files / "m.mat"), "--scene", str(files / "nosuch.json"), text=True)
    assert r.returncode == 2
    r = matc("compile", str(files / "m.mat"), "--scene", str(files / "ok.json"),
             "-t", "json", "-o", str(files / "o.json"), text=True)
    assert r.returncode == 0, r.output


def test_bake_with_a_scene(files):
    out = files / "o.exr"
    r = matc("bake", str(files / "m.mat"), "--scene", str(files / "ok.json"), "-o", str(out),
             "--size", "4", "--shrink-constant", text=True)
    assert r.returncode == 0, r.output
    assert "N704" in r.output and "constant" in r.output       # red * light: constant on the plane
    r = matc("bake", str(files / "m.mat"), "--scene", str(files / "ok.json"), "-o", str(out),
             "--label", "displacement", text=True)
    assert r.returncode == 1 and "E701" in r.output


def test_bake_alternative_option_overrides_the_scene(files):
    import numpy as np
    import OpenImageIO as oiio
    src = files / "alt.mat"
    src.write_text("material m { output color(alternative(rgb(1, 1, 1), rgb(2, 2, 2))) }")
    sc = files / "a.json"
    sc.write_text(json.dumps({"alternative": "a"}))
    out = files / "alt.exr"
    r = matc("bake", str(src), "--scene", str(sc), "--alternative", "b", "--size", "1",
             "--pixel-type", "float", "-o", str(out), text=True)
    assert r.returncode == 0, r.output
    inp = oiio.ImageInput.open(str(out))
    px = np.asarray(inp.read_image(0, 0, 0, 3, "float"))
    inp.close()
    assert px.reshape(-1).tolist() == [2.0, 2.0, 2.0]


def test_a_scene_bitmap_path_with_a_nul_is_e703(tmp_path):
    """fuzz seed 400, scene #1388: a bitmap path holding NUL reached os.stat."""
    import json
    (tmp_path / "m.mat").write_text('material m {\n    output color(front: texture(7, geometry("map_u", "map_v", "")))\n}\n')
    (tmp_path / "scene.json").write_text(json.dumps({"version": 1, "bitmaps": {"7": "a\u0000b\u001b[2J.png"}}))
    r = rs.run_guarded(["preview", "m.mat", "-o", "p.png", "--size", "4", "--scene", "scene.json"], cwd=tmp_path,
                      timeout=120)
    assert r.status in (1, 2) and "E703" in r.text and "NUL" in r.text, r.text
    assert "internal error" not in r.text and "\x1b" not in r.text
    assert not (tmp_path / "p.png").exists()
