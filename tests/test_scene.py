"""Scene files: reading and checking them, pruning materials to what a scene
renders, and --scene on compile, lint and bake; hostile scene files (deep
nesting, lone surrogates, numbers out of range) through every command that
takes one."""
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
from matc.limits import MAX_JSON_DEPTH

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


# --------------------------------------------------------------------------- scene files: deep nesting, lone surrogates, numbers out of range, long alternative chains

SCENE_MAT = '''material m {
  g = geometry("map_u", "map_v")
  t = texture(4, g)
  a = alternative(t, rgb(1, 0, 0))
  output color(front: a * light(), back: g)
}
'''

#: every command that takes --scene, with the arguments that make it quick (a
#: PNG: an EXR written in a child forked from pytest after a test wrote one
#: in-process waits for OpenEXR's thread pool, whose threads the child lacks)
SCENE_COMMANDS = {
    "lint": ["lint", "m.mat"],
    "compile": ["compile", "m.mat", "--target", "json", "-o", "out.json"],
    "bake": ["bake", "m.mat", "-o", "out.png", "--size", "2", "-q"],
    "preview": ["preview", "m.mat", "-o", "out.png", "--size", "4", "--samples", "1"],
    "bench": ["bench", "m.mat", "--sizes", "4", "--samples", "1"],
}


def scene_run(tmp_path, command, scene_text: str | bytes, timeout=rs.HANG_SECONDS):
    (tmp_path / "m.mat").write_text(SCENE_MAT)
    data = scene_text.encode() if isinstance(scene_text, str) else scene_text
    (tmp_path / "s.json").write_bytes(data)
    run = rs.run_guarded(cwd=tmp_path, argv=SCENE_COMMANDS[command] + ["--scene", "s.json"], timeout=timeout)
    rs.assert_kept(run, len(data))
    return run


def where(text: str, marker: str) -> tuple[int, int]:
    """(line, col) of the first ``marker`` in ``text``."""
    at = text.index(marker)
    return text.count("\n", 0, at) + 1, at - (text.rfind("\n", 0, at) + 1) + 1


def assert_e702_at(run, line: int, col: int, words: str = ""):
    """E702, exit status 2, at s.json:LINE:COL."""
    hits = rs.located(run, "E702")
    assert run.status == 2 and hits, run.text
    assert (hits[0]["file"], int(hits[0]["line"]), int(hits[0]["col"])) == ("s.json", line, col), run.text
    assert words in hits[0]["msg"], run.text


@pytest.mark.parametrize("command", list(SCENE_COMMANDS))
@pytest.mark.parametrize("opening", ["[", '{"a":'])
def test_a_scene_nested_100000_deep_is_e702_at_the_first_bracket_too_deep(tmp_path, command, opening):
    closing = "]" if opening == "[" else "}"
    text = opening * 100_000 + "1" + closing * 100_000
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, 1, MAX_JSON_DEPTH * len(opening) + 1, f"nested deeper than {MAX_JSON_DEPTH} levels")
    assert not list(tmp_path.glob("out.*"))


def test_nesting_up_to_the_limit_is_read_and_refused_for_what_it_is(tmp_path):
    # the whole file an array 64 deep: shallow enough to read, but not a scene
    run = scene_run(tmp_path, "lint", "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH)
    assert_e702_at(run, 1, 1, "the scene must be an object")


@pytest.mark.parametrize("command", ["lint", "compile", "bake"])
@pytest.mark.parametrize("text, marker", [
    ('{"layers": ["map_u", "a\\ud800"]}', '"a'),
    ('{\n "bitmaps": {"4": "\\udfff.png"}}', '"\\udfff'),
    ('{"alternatives": {"\\ud800": "a"}}', '"a"'),
    ('{"outputs": {"color\\udc00": ["front"]}}', '["front"]'),
])
def test_a_lone_surrogate_in_a_scene_is_e702_at_the_string(tmp_path, command, text, marker):
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, *where(text, marker), "lone surrogate")


def test_a_surrogate_pair_is_one_character_and_fine(tmp_path):
    run = scene_run(tmp_path, "lint", '{"layers": ["map_u", "map_v", "\\ud83d\\ude00"]}')
    assert run.status == 0, run.text


BIG = "9" * 400

#: (scene text, where the offending value starts, words of the message)
OUT_OF_RANGE = [
    ('{"time": 1e999}', "1e999", "time must be a finite number"),
    ('{"time": -%s}' % BIG, "-9", "time must be a finite number"),
    ('{"lights": [{"direction": [1e999, 0, 1]}]}', "1e999", "lights[0].direction[0]"),
    ('{"lights": [{"direction": [0, 0, 0]}]}', "[0", "no direction"),
    ('{"lights": [{"type": "point", "position": [0, %s, 0]}]}' % BIG, "9", "lights[0].position[1]"),
    ('{"lights": [{"color": [1, 1, -1e400]}]}', "-1e400", "lights[0].color[2]"),
    ('{"lights": [{"color": 1e999}]}', "1e999", "lights[0].color"),
    ('{"environment": {"color": 1e999}}', "1e999", "environment.color"),
    ('{"environment": {"type": "sky", "zenith": [0, 1e999, 0]}}', "1e999", "environment.zenith[1]"),
    ('{"environment": {"type": "sky", "ground": %s}}' % BIG, "9", "environment.ground"),
    ('{"normal": [0, 0, 1e999]}', "1e999", "normal[2]"),
    ('{"view": [0, 0, 0]}', "[", "no direction"),
    ('{"up": [1e999, 1, 0]}', "1e999", "up[0]"),
    ('{"animations": {"pulse": [0, 1e999, 0]}}', "1e999", "animations.pulse[1]"),
    ('{"bitmaps": [-1]}', "-1", "not a node id"),
    ('{"bitmaps": [4294967295]}', "4294967295", "not a node id"),
    ('{"bitmaps": [1e300]}', "1e300", "not a node id"),
    ('{"bitmaps": [true]}', "true", "not a node id"),
    ('{"bitmaps": {"99999999999": "x.png"}}', '"x.png"', "not a node id"),
    ('{"time": NaN}', "NaN", "NaN is not JSON"),
    ('{"time": -Infinity}', "-Infinity", "Infinity is not JSON"),
    ('{"version": true}', "true", "version"),
    ('{"time": [%s]}' % ", ".join(["0"] * 50_000), "[", "time must be a number, not an array"),
]


@pytest.mark.parametrize("text, marker, words", OUT_OF_RANGE, ids=[c[2] for c in OUT_OF_RANGE])
def test_scene_numbers_out_of_range_are_e702_at_the_value(tmp_path, text, marker, words):
    run = scene_run(tmp_path, "lint", text)
    assert_e702_at(run, *where(text, marker), words)


@pytest.mark.parametrize("command", ["compile", "bake", "preview", "bench"])
def test_every_command_checks_scene_numbers(tmp_path, command):
    text = '{\n  "time": 1,\n  "lights": [{"direction": [0, 1e999, 1]}]\n}'
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, *where(text, "1e999"), "lights[0].direction[1] must be a finite number")
    assert not list(tmp_path.glob("out.*"))


def test_a_layers_numbers_may_be_anything_even_beyond_a_double(tmp_path):
    run = scene_run(tmp_path, "bake", '{"layers": {"map_u": 1e999, "map_v": -%s}, "alternative": "b"}' % BIG)
    assert run.status == 0, run.text


def test_a_scene_that_is_not_utf8_is_e702_at_the_byte(tmp_path):
    run = scene_run(tmp_path, "lint", b'{\n  "layers": ["a\xffb"]}')
    assert_e702_at(run, *where('{\n  "layers": ["a?b"]}', "?"), "not UTF-8")


def test_a_scene_with_a_byte_order_mark_is_read(tmp_path):
    run = scene_run(tmp_path, "lint", b'\xef\xbb\xbf{"time": 1e999}')
    assert_e702_at(run, *where('{"time": 1e999}', "1e999"), "time")


def _alternative_chain(n: int) -> str:
    """A matc JSON material of ``n`` alternatives, each taking the one before
    as its path A: the worst case of choosing paths "auto"."""
    frags = [{"id": 1, "fragment": "geometry", "layer_r": "map_u", "layer_g": "map_v", "layer_b": ""},
             {"id": 2, "fragment": "color", "red": 1, "green": 0, "blue": 0}]
    frags += [{"id": i, "fragment": "alternative", "alt_a": i - 1 if i > 3 else 1, "alt_b": 2}
              for i in range(3, n + 3)]
    frags.append({"id": n + 3, "fragment": "output", "label": "color", "front": n + 2, "back": None})
    return json.dumps({"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": frags}]})


@pytest.mark.parametrize("scene", [
    {"layers": ["map_u"]},                                              # auto: every path checked
    {"layers": ["map_u", "map_v"], "alternatives": {str(i): "a" for i in range(100_000)}},
])
@pytest.mark.slow
def test_a_chain_of_30000_alternatives_under_a_scene_does_not_hang(tmp_path, scene):
    """Choosing a path once walked what the path reads per alternative, and
    following chains of choices walked each chain per alternative: both
    quadratic (10,000 took a minute)."""
    (tmp_path / "m.json").write_text(_alternative_chain(30_000))
    (tmp_path / "s.json").write_text(json.dumps(scene))
    run = rs.run_guarded(cwd=tmp_path, argv=["compile", "m.json", "--target", "json", "-o", "out.json", "--scene", "s.json"], timeout=60)
    rs.assert_kept(run, 4 << 20)
    assert run.status in (0, 1), run.text
    assert "takes path" in run.text and "more N704 diagnostics" in run.text
