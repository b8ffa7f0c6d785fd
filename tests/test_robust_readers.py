"""The readers at their edges: protocol bytes, matc JSON and VML as hostile,
broken or merely real-world files give them, through every command.

Each test asserts what the user sees: a diagnostic with a location, an exit
status of 0, 1 or 2, never an exception.  Commands run in-process through
click's runner (an exception escaping a command is a test failure, not a
``matc: internal error`` line), except where a resource limit needs a process
of its own.  Undefined enum values and huge number literals go through every
reader and every report format."""
from __future__ import annotations

import copy
import functools
import json
import re
import struct
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import cli_support
from cli_support import matc
import robust_support as rs
from matc.ir import fragments as ir
from matc.backends.json_graph import SCHEMA_PATH
from matc.readers.json_graph import from_json
from matc.backends.wire import CMD_NODE_CREATE, fragment_create
from matc.readers.wire import decode_stream
from matc.backends.decompile import decompile
from matc.frontend.loader import load_source
from matc.readers.vml import load_vml_scene
from matc.limits import MAX_BITMAP_TEXELS, MAX_VML_BITMAP_VALUES
from matc.passes.validate import validate

ROOT = Path(__file__).resolve().parent.parent


def _samples() -> Path:
    """shared/vml beside the checkout (or beside a worktree's parent)."""
    for up in Path(__file__).resolve().parents:
        if (up / "shared" / "vml").is_dir():
            return up / "shared" / "vml"
    return Path("/nonexistent")


SAMPLES = _samples()
needs_samples = pytest.mark.skipif(not SAMPLES.is_dir(), reason="shared/vml samples not present")
LOCATED = re.compile(r"^(?P<file>[^\n]+?):(?P<line>\d+):(?P<col>\d+): (?P<sev>error|warning|note): "
                     r"(?P<msg>.*) \[(?P<code>[EWN]\d{3})\]$", re.M)


def run(*args) -> tuple[int, str, str]:
    """``matc ARGS`` in-process: (exit status, stdout, stderr)."""
    r = matc(*args, text=True)           # an exception out of main fails the test with its traceback
    return r.returncode, r.stdout, r.stderr


def located(stderr: str, code: str) -> list[re.Match]:
    return [m for m in LOCATED.finditer(stderr) if m["code"] == code]


# =========================================================================== undefined enumeration values

#: Every enumeration field of every fragment type, as (class, field).
ENUM_FIELDS = [(cls, wf.name) for cls in ir.FRAGMENT_CLASSES.values()
               for wf in ir.wire_fields(cls) if wf.kind == ir.ENUM]


def _undefined(cls, name) -> list[int]:
    enum = next(wf.enum for wf in ir.wire_fields(cls) if wf.name == name)
    return [v for v in range(256) if v not in {int(m) for m in enum}]


def _frag(cls, name, value) -> ir.Fragment:
    """A fragment of ``cls`` whose enum field ``name`` holds ``value`` (a raw int)."""
    kw = {name: value}
    if cls is ir.Light:
        kw.setdefault("type", ir.LightType.DIRECT)
    for wf in ir.wire_fields(cls):
        if wf.kind == ir.REF:
            kw[wf.name] = 2          # the color fragment below
    return cls(**kw)


def as_bytes(cls, name, value) -> bytes:
    node = struct.pack(">BIBB", CMD_NODE_CREATE, 5, 2, 0)
    return (node + fragment_create(5, 0, _frag(cls, name, value))
            + fragment_create(5, 1, ir.Output("color", 0, None)) + fragment_create(5, 2, ir.Color(1.0, 1.0, 1.0)))


def as_json(cls, name, value) -> str:
    frag = {"id": 1, "fragment": cls.TYPE.name.lower(), name: value}
    if cls is ir.Light and name != "type":
        frag["type"] = "direct"
    for wf in ir.wire_fields(cls):
        if wf.kind == ir.REF:
            frag[wf.name] = 3
    doc = {"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [
        frag, {"id": 2, "fragment": "output", "label": "color", "front": 1, "back": None},
        {"id": 3, "fragment": "color", "red": 1, "green": 1, "blue": 1}]}]}
    return json.dumps(doc, indent=1)


def as_vml(cls, name, value) -> str:
    tag = "fragment-" + cls.TYPE.name.lower()
    links = "".join(f"<{wf.name}>f2</{wf.name}>" for wf in ir.wire_fields(cls) if wf.kind == ir.REF)
    return ('<?xml version="1.0"?>\n<vml version="1.0">\n<node-material id="n1" name="m">\n<fragments>\n'
            '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
            f'<{tag} id="f1">\n  <{name}>{value}</{name}>{links}\n</{tag}>\n'
            '<fragment-color id="f2"><color>1 1 1</color></fragment-color>\n'
            '</fragments>\n</node-material>\n</vml>\n')


def read_as(kind: str, cls, name, value):
    """(materials, reader diagnostics, where the fragment is) for one reader."""
    if kind == "bytes":
        res = decode_stream(as_bytes(cls, name, value), source="e.bin")
        return res.materials, res.diagnostics, (1, 8)          # the command starts at byte 7
    if kind == "json":
        program, diags = from_json(as_json(cls, name, value), "e.json")
        return program.materials, diags, (8, 5)       # the fragment's object
    res = load_vml_scene(as_vml(cls, name, value).encode(), "e.vml")
    return res.materials, res.diagnostics, (6, 1)


@pytest.mark.parametrize("kind", ["bytes", "json", "vml"])
@pytest.mark.parametrize("cls,name", ENUM_FIELDS, ids=lambda x: getattr(x, "__name__", x))
@pytest.mark.slow
def test_every_undefined_value_of_every_enum_field_is_e201_at_its_fragment(kind, cls, name):
    for value in _undefined(cls, name):
        mats, diags, where = read_as(kind, cls, name, value)
        assert not [d for d in diags if d.level >= 2], (value, diags)
        (m,) = mats
        for found in (validate(m), decompile([m]).diagnostics):
            e201 = [d for d in found if d.code == "E201" and f"'{name}'" in d.message]
            assert len(e201) == 1, (value, found)
            assert (e201[0].span.line, e201[0].span.col) == where, (value, e201[0].span)
            assert str(value) in e201[0].message


@pytest.mark.parametrize("kind", ["bytes", "json", "vml"])
@pytest.mark.parametrize("cls,name,value", [
    (ir.Blender, "type", 7), (ir.Blender, "type", 9), (ir.Light, "type", 128), (ir.Ramp, "channel", 93),
    (ir.Noise, "type", 7), (ir.Ramp, "type", 3), (ir.Ramp, "channel", 255)],
    ids=lambda x: getattr(x, "__name__", str(x)))
def test_undefined_enum_values_through_every_command(tmp_path, kind, cls, name, value):
    src = tmp_path / f"e.{'bin' if kind == 'bytes' else kind}"
    text = {"bytes": as_bytes, "json": as_json, "vml": as_vml}[kind](cls, name, value)
    src.write_bytes(text if isinstance(text, bytes) else text.encode())
    for args in (["import", src, "-o", tmp_path / "out.mat"], ["lint", src],
                 ["compile", "-t", "bytes", src, "-o", tmp_path / "o.bin"], ["compile", "-t", "json", src],
                 ["compile", "-t", "glsl", src], ["bake", src, "--size", "4", "-o", tmp_path / "o.exr"],
                 ["preview", src, "--size", "8", "-o", tmp_path / "p.png"]):
        rc, out, err = run(*args)
        got = located(out + err, "E201")
        assert rc == 1 and got, (args, rc, out, err)
        assert all(m["file"] == str(src) for m in got), got
    # import still writes what it could read, and says what it wrote instead
    imported = (tmp_path / "out.mat").read_text()
    assert not [d for d in load_source(imported, "out.mat").diagnostics if d.level >= 2]


# =========================================================================== JSON of every wrong type

_EVERYTHING = '''material everything {
    g = geometry("map_u", "map_v", "")
    n = noise(perlin, g)
    r = ramp(n, green, smooth) { 0: rgb(0, 0, 0) 1: rgb(1, 1, 1) }
    t = texture(4, g, filtered: false)
    l = light(direct, normal_falloff: 0.5, brdf: 3, brdf_r: "a")
    v = volume(diffusion: 0.5, color: rgb(0.1, 0.2, 0.3))
    m = matrix(g, [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])
    c = min(m, rgb(0.5, 0.5, 0.5))
    a = alternative(c, view())
    x = mix(r, t, l) + v + reflection(0.5) + transparency(refraction_index: 1.5) + animation("k") + a + rgb(0.2, 0.3, 0.4)
    output color(front: x, back: x)
}
'''


def _document() -> dict:
    """A matc-graph document with every fragment type, every field, and spans."""
    from matc.backends.json_graph import to_json
    loaded = load_source(_EVERYTHING, "e.mat")
    assert not loaded.diagnostics
    doc = json.loads(to_json(ir.Program(tuple(loaded.materials), "e.mat"), spans=True))
    types = {f["fragment"] for f in doc["materials"][0]["fragments"]}
    assert types == {t.name.lower() for t in ir.FragmentType}
    return doc


DOC = _document()
#: One value of each JSON type, and the numbers and strings that are JSON but no double or no id.
WRONG = ["null", "true", "0", "-1", "1.5", "1e400", "1" + "0" * 400, '""', '"x"', '"nan"', '"NaN"',
         "[]", "{}", "[1]", '{"a": 1}']
_HOLE = "\u0000hole\u0000"


def _paths(v, at=()):
    yield at
    if isinstance(v, dict):
        for k, x in v.items():
            yield from _paths(x, at + (k,))
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from _paths(x, at + (i,))


def _holed(doc, path) -> str:
    """``doc`` as JSON text with the value at ``path`` replaced by a hole (the
    text of _HOLE) for _with's values: made once a path, not once a value."""
    if not path:
        return json.dumps(_HOLE)
    d = copy.deepcopy(doc)
    cur = d
    for k in path[:-1]:
        cur = cur[k]
    cur[path[-1]] = _HOLE
    return json.dumps(d, indent=1)


def _with(doc, path, text: str, holed: str | None = None) -> str:
    """``doc`` as JSON text with the value at ``path`` replaced by the JSON
    ``text``; ``holed``: _holed(doc, path), where the caller has it."""
    return (_holed(doc, path) if holed is None else holed).replace(json.dumps(_HOLE), text)


@functools.lru_cache(maxsize=None)
def _validator():
    """jsonschema's validator of the schema, which finds an item of an array
    valid once: an item equal to one found valid before (the same JSON
    text, types told apart) under the same ``items`` part is valid again,
    as the schema has no keyword that looks beyond the item (no
    $dynamicRef, no unevaluated*), so checking it again would only repeat
    that finding.  Each document of the test below is DOC with one value
    replaced: its other fragments are DOC's, checked once, not once a
    document (their walks were over a third of that test's CPU)."""
    import jsonschema
    from jsonschema import _keywords
    schema = json.loads(SCHEMA_PATH.read_text())
    assert not re.search(r'"\$dynamic|"\$recursive|"unevaluated', SCHEMA_PATH.read_text())
    valid: set = set()

    def items(validator, sub, instance, schema_part):
        if sub is False or schema_part.get("prefixItems") or not validator.is_type(instance, "array"):
            yield from _keywords.items(validator, sub, instance, schema_part)
            return
        for index, item in enumerate(instance):
            seen = (id(sub), json.dumps(item))
            if seen in valid:
                continue
            errors = list(validator.descend(instance=item, schema=sub, path=index))
            if not errors:
                valid.add(seen)
            yield from errors
    once = jsonschema.validators.extend(jsonschema.Draft202012Validator, {"items": items})
    return once(schema)


def _schema_valid(text: str) -> bool:
    return _validator().is_valid(json.loads(text))


def _check_json(text: str):
    """from_json never raises; what it rejects is E503 with a line:col that exists."""
    program, diags = from_json(text, "w.json")
    lines = text.split("\n")
    for d in diags:
        assert d.code == "E503" and d.span is not None, d
        assert 1 <= d.span.line <= len(lines) and 1 <= d.span.col <= len(lines[d.span.line - 1]) + 1, d
    return program, diags


@pytest.mark.parametrize("path", list(_paths(DOC)), ids=lambda p: "/" + "/".join(map(str, p)))
@pytest.mark.slow
def test_every_value_replaced_by_every_json_type_is_e503_with_a_location(path):
    holed = _holed(DOC, path)
    for wrong in WRONG:
        text = _with(DOC, path, wrong, holed)
        program, diags = _check_json(text)
        # what the schema rejects, the reader rejects (the reader is stricter in
        # places: -0 as an id, numbers beyond a double, ids used twice)
        if not diags:
            assert _schema_valid(text), (path, wrong)


def _two_materials(*wrongs) -> dict:
    """DOC's material twice, the second's fragments each replaced by ``wrongs``' values in turn."""
    doc = copy.deepcopy(DOC)
    second = copy.deepcopy(doc["materials"][0])
    second["name"] = "n"
    for i, (key, wrong) in enumerate(wrongs):
        second["fragments"][2 * i + 1][key] = wrong
    doc["materials"].append(second)
    return doc


def test_the_walk_of_a_wrong_graph_left_to_its_wrong_items_finds_what_the_whole_walk_finds():
    """schema_check walks only the materials and fragments jsonschema_rs
    finds wrong: the problems are the ones a walk of the whole document finds
    (their paths in its numbering, their values its own), also where the
    limit cuts them short."""
    from matc.readers import json_graph, schema_check
    name, one_by_one = json_graph._SCHEMA, json_graph._CHECKED_ONE_BY_ONE
    docs = [json.loads(_with(DOC, path, wrong)) for path in list(_paths(DOC))[::11] for wrong in ("null", "[1]", "1.5")]
    many = [_two_materials(("id", "x"), ("fragment", "nope"), ("extra", 1), ("red", [])),
            _two_materials(("id", -1), ("span", {"line": "a"}))]
    for doc, limit in [(d, 100) for d in docs + many] + [(d, 3) for d in many]:
        whole = list(schema_check.problems(name, doc, limit))
        assert list(schema_check.problems(name, doc, limit, items_of=one_by_one)) == whole, doc
    assert any(p.at[:2] == ("materials", 1) for p in schema_check.problems(name, many[0], items_of=one_by_one))


@pytest.mark.parametrize("where", ["fragment", "id", "name", "format", "version", "materials", "fragments"])
@pytest.mark.parametrize("wrong", ["[]", "{}", "[[]]", '{"x": []}'])
def test_unhashable_json_values_through_lint_compile_and_import(tmp_path, where, wrong):
    doc = copy.deepcopy(DOC)
    path = {"fragment": ("materials", 0, "fragments", 0, "fragment"), "id": ("materials", 0, "fragments", 0, "id"),
            "name": ("materials", 0, "name"), "format": ("format",), "version": ("version",),
            "materials": ("materials",), "fragments": ("materials", 0, "fragments")}[where]
    src = tmp_path / "w.json"
    src.write_text(_with(doc, path, wrong))
    if _schema_valid(src.read_text()):       # "materials": [] and "fragments": [] are JSON the schema allows
        return
    for args in (["lint", src], ["compile", "-t", "json", src], ["import", src]):
        rc, out, err = run(*args)
        assert rc == 1 and located(out + err, "E503"), (args, rc, out, err)


_json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2 ** 70, 2 ** 70) | st.floats(allow_nan=False, allow_infinity=False)
    | st.sampled_from(["nan", "inf", "-inf", "-0.0", "NaN", "color", "fade", ""]) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6)
_ALL_PATHS = list(_paths(DOC))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_ALL_PATHS), _json_values), min_size=1, max_size=3))
@pytest.mark.slow
def test_random_values_at_random_paths_never_raise(changes):
    doc = copy.deepcopy(DOC)
    text = json.dumps(doc)
    for path, value in changes:
        try:
            text = _with(json.loads(text), path, json.dumps(value))
        except (KeyError, IndexError, TypeError):   # an earlier change removed the path
            continue
    program, diags = _check_json(text)
    for m in program.materials:                      # what is read, the next stages take
        validate(m)
        decompile([m])


# =========================================================================== real VML


def vml(body: str, extra: str = "", name: str = "m", node: str = "n3") -> str:
    return (f'<?xml version="1.0"?>\n<vml version="1.0">\n<node-material id="{node}" name="{name}">\n'
            f' <fragments>\n{body} </fragments>\n</node-material>\n{extra}</vml>\n')


OUT = '  <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
UV = '  <fragment-geometry id="f2"><layer_r>map_u</layer_r><layer_g>map_v</layer_g><layer_b></layer_b></fragment-geometry>\n'
CLAMP_AS_SAVED = OUT + ('  <fragment-clamp id="f1">\n   <min>true</min>\n   <col>0.5 0.25 1</col>\n'
                        '   <data>f2</data>\n  </fragment-clamp>\n') + UV


def test_clamp_as_the_uni_verse_saver_writes_it_keeps_its_limit(tmp_path):
    res = load_vml_scene(vml(CLAMP_AS_SAVED).encode(), "c.vml")
    assert res.diagnostics == []
    clamp = res.materials[0].fragments[1]
    assert (clamp.min, clamp.limit, clamp.data) == (True, (0.5, 0.25, 1.0), 2)
    src = tmp_path / "c.vml"
    src.write_text(vml(CLAMP_AS_SAVED))
    rc, out, err = run("compile", "-t", "json", src)
    assert rc == 0 and '"red": 0.5' in out and "W604" not in err


FRESH = '<node-material id="n7" name="fresh">\n <fragments></fragments>\n</node-material>\n'


def test_a_newly_created_material_node_is_skipped_with_a_warning_not_an_error(tmp_path):
    src = tmp_path / "f.vml"
    src.write_text(vml(CLAMP_AS_SAVED, extra=FRESH + '<node-material id="n8" name="bare"/>\n'))
    res = load_vml_scene(src.read_bytes(), str(src))
    assert [m.name for m in res.materials] == ["m"]
    w605 = [d for d in res.diagnostics if d.code == "W605"]
    lines = src.read_text().split("\n")
    assert {d.span.line for d in w605} == {k + 1 for k, t in enumerate(lines) if 'id="n7"' in t or 'id="n8"' in t}
    rc, out, err = run("compile", "-t", "json", src)
    assert rc == 0 and '"name": "m"' in out and "E207" not in err
    rc, out, err = run("lint", src)
    assert rc == 0 and "E207" not in out + err
    # import writes a .mat that compiles, with the other material in it
    rc, out, err = run("import", src, "-o", tmp_path / "f.mat")
    assert rc == 0, err
    assert run("compile", "-t", "json", tmp_path / "f.mat")[0] == 0


def test_a_file_of_only_empty_materials_imports_nothing_and_says_so(tmp_path):
    src = tmp_path / "e.vml"
    src.write_text('<?xml version="1.0"?>\n<vml version="1.0">\n' + FRESH + "</vml>\n")
    rc, out, err = run("import", src, "-o", tmp_path / "e.mat")
    assert rc == 2 and "W605" in err and "no material to import" in err
    assert not (tmp_path / "e.mat").exists()


BITMAP = ('<node-bitmap id="n3" name="tex">\n <dimensions>8 8 1</dimensions>\n <layers>\n'
          '  <layer-uint8 name="color_r"><tiles><tile tile_x="0" tile_y="0" tile_z="0">'
          + " 255" * 64 + '</tile></tiles></layer-uint8>\n </layers>\n</node-bitmap>\n')
TEXTURE = OUT + ('  <fragment-texture id="f1"><bitmap>n3</bitmap><layer_r>color_r</layer_r>'
                 '<layer_g>color_r</layer_g><layer_b>color_r</layer_b><mapping>f2</mapping></fragment-texture>\n') + UV


def test_a_material_and_a_bitmap_may_share_an_id(tmp_path):
    res = load_vml_scene(vml(TEXTURE, extra=BITMAP).encode(), "s.vml")
    assert res.diagnostics == []                     # no W607, no W611
    assert [m.name for m in res.materials] == ["m"] and 3 in res.bitmaps
    assert res.materials[0].fragments[1].bitmap == 3
    # ...but two nodes of one kind with one id still are one node (the last)
    twice = vml(TEXTURE, extra=BITMAP + BITMAP.replace('name="tex"', 'name="tex2"'))
    res = load_vml_scene(twice.encode(), "s.vml")
    assert [d.code for d in res.diagnostics] == ["W607"] and res.bitmaps[3].name == "tex2"


def test_a_texture_without_filtered_is_unfiltered_as_the_reference_loader_reads_it():
    res = load_vml_scene(vml(TEXTURE, extra=BITMAP).encode(), "t.vml")
    assert res.materials[0].fragments[1].filtered is False
    on = TEXTURE.replace("<mapping>", "<filtered>true</filtered><mapping>")
    assert load_vml_scene(vml(on, extra=BITMAP).encode(), "t.vml").materials[0].fragments[1].filtered is True


def _at(text: str, span) -> str:
    line = text.split("\n")[span.line - 1]
    return line[span.col - 1:span.end_col - 1]


@pytest.mark.parametrize("element,value,code", [
    ("normal_falloff", "abc", "E601"), ("normal_falloff", "1.0f", "W602"), ("type", "VN_M_LIGHT_NOPE", "E603"),
    ("brdf", "n99", "W611"), ("brdf", "x!", "E601"), ("brdf_r", " padded", "W602")])
def test_value_diagnostics_underline_the_value_itself(element, value, code):
    for pad in ("", "  ", "\n      "):
        light = {"type": "VN_M_LIGHT_DIRECT", "normal_falloff": "0", element: value}
        body = "".join(f"<{k}>{pad}{v}</{k}>" for k, v in light.items())
        text = vml(OUT + f'  <fragment-light id="f1">{body}</fragment-light>\n')
        res = load_vml_scene(text.encode(), "v.vml")
        (d,) = [d for d in res.diagnostics if d.code == code]
        assert _at(text, d.span) == value.strip(), (pad, d.span, d.message)


def test_layer_name_typo_in_vml_points_at_the_layer_element(tmp_path):
    src = tmp_path / "l.vml"
    text = vml(OUT + '  <fragment-geometry id="f1">\n   <layer_r>map_u</layer_r>\n'
                     '   <layer_g>map_vv</layer_g>\n   <layer_b></layer_b>\n  </fragment-geometry>\n')
    src.write_text(text)
    rc, out, err = run("lint", src)
    (w402,) = located(out, "W402")
    line = text.split("\n")[int(w402["line"]) - 1]
    assert line.strip() == "<layer_g>map_vv</layer_g>" and line[int(w402["col"]) - 1:].startswith("map_vv")


def test_import_writes_the_same_exr_twice_and_stamps_no_time(tmp_path):
    import OpenImageIO as oiio
    src = tmp_path / "t.vml"
    src.write_text(vml(TEXTURE, extra=BITMAP))
    images = []
    for k in (1, 2):
        rc, out, err = run("import", src, "-o", tmp_path / f"i{k}" / "t.mat")
        assert rc == 0, err
        images.append((tmp_path / f"i{k}" / "t.n3.exr").read_bytes())
    assert images[0] == images[1]
    inp = oiio.ImageInput.open(str(tmp_path / "i1" / "t.n3.exr"))
    try:
        assert "DateTime" not in [a.name for a in inp.spec().extra_attribs]
    finally:
        inp.close()


# =========================================================================== bounded memory

HUGE_BITMAP = ('<?xml version="1.0"?><vml><node-bitmap id="n1" name="b"><dimensions>65535 65535 65535'
               '</dimensions><layers><layer-uint8 name="color_r"/></layers></node-bitmap></vml>')


def test_a_bitmap_declaring_65535_cubed_texels_is_e601_before_anything_is_allocated():
    assert len(HUGE_BITMAP) < 200
    res = load_vml_scene(HUGE_BITMAP.encode(), "h.vml")
    (d,) = [d for d in res.diagnostics if d.code == "E601"]
    assert str(MAX_BITMAP_TEXELS) in d.message and _at(HUGE_BITMAP, d.span) == "65535 65535 65535"
    assert res.bitmaps == {}


def test_bitmaps_at_the_texel_limit_cost_what_their_tiles_hold():
    side = 1 << 14                                    # side * side == MAX_BITMAP_TEXELS
    assert side * side == MAX_BITMAP_TEXELS
    one = (f'<node-bitmap id="n{{k}}" name="b"><dimensions>{side} {side} 1</dimensions><layers>'
           '<layer-uint8 name="color_r"><tiles><tile tile_x="1" tile_y="2" tile_z="0">'
           + " 7" * 64 + '</tile></tiles></layer-uint8></layers></node-bitmap>')
    res = load_vml_scene(f"<vml>{one.format(k=1)}</vml>".encode(), "b.vml")
    assert [d.code for d in res.diagnostics] == ["W605", "W612"]     # missing tiles; no material
    layer = res.bitmaps[1].layers["color_r"]
    assert list(layer.tiles) == [(1, 2, 0)]
    # a second bitmap of that size would take the file past its total
    n = MAX_VML_BITMAP_VALUES // (side * side) + 1
    res = load_vml_scene(("<vml>" + "".join(one.format(k=k) for k in range(n)) + "</vml>").encode(), "b.vml")
    assert len(res.bitmaps) == n - 1 and [d.code for d in res.diagnostics].count("E601") == 1


def _limited(args, memory: int):
    """``python -m matc ARGS`` with its address space limited to ``memory`` bytes."""
    pytest.importorskip("resource")
    return cli_support.process(*args, memory=memory, text=True, check=False)


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS as a memory bound is Linux's")
def test_huge_declared_bitmaps_stay_within_a_memory_limit(tmp_path):
    src = tmp_path / "h.vml"
    side = 1 << 14
    src.write_text(f'<vml><node-bitmap id="n1"><dimensions>{side} {side} 1</dimensions><layers>'
                   '<layer-uint8 name="color_r"/></layers></node-bitmap>'
                   + HUGE_BITMAP.split("<vml>")[1].replace('id="n1"', 'id="n2"'))
    for args in (["lint", src], ["import", src], ["compile", "-t", "json", src]):
        r = _limited(args, 1 << 30)
        assert r.returncode in (1, 2) and "MemoryError" not in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert "E601" in r.stderr + r.stdout


# =========================================================================== bounded output


def test_a_thousand_duplicate_fragment_ids_are_one_diagnostic():
    text = vml(OUT.replace("\n", "") + '<fragment-view id="f1"/>' * 1000 + "\n")
    res = load_vml_scene(text.encode(), "d.vml")
    (d,) = [d for d in res.diagnostics if d.code == "W607"]
    assert "1000" in d.message and len(d.notes) == 1
    assert list(res.materials[0].fragments) == [0, 1]


def test_duplicate_node_ids_names_fields_and_layers_are_one_diagnostic_each():
    nodes = "".join(f'<node-material id="n1" name="m"><fragments>{OUT}<fragment-view id="f1"/>'
                    f'<fragment-color id="f2">{"<color>1 1 1</color>" * 50}</fragment-color>'
                    '</fragments></node-material>' for _ in range(300))
    layers = "".join('<layer-uint8 name="a"/>' for _ in range(100))
    res = load_vml_scene(f'<vml>{nodes}<node-bitmap id="n2"><dimensions>8 8 1</dimensions><layers>{layers}'
                         f'</layers></node-bitmap></vml>'.encode(), "d.vml")
    w607 = [d for d in res.diagnostics if d.code == "W607"]
    assert len(w607) == 3, [d.message for d in w607]       # node id, the <color> field, the layer name
    assert len(res.materials) == 1


def test_many_dangling_links_do_not_list_every_fragment_each_time():
    body = "".join(f'<fragment-output id="f{i}"><label>l{i}</label><front>f9999</front></fragment-output>'
                   for i in range(1000))
    res = load_vml_scene(vml(body).encode(), "g.vml")
    w606 = [d for d in res.diagnostics if d.code == "W606"]
    assert len(w606) == 1000 and max(len(d.message) for d in w606) < 400


def test_ids_too_long_for_an_integer_are_diagnostics():
    big = "9" * 5000
    text = vml(f'<fragment-output id="f{big}"><label>color</label><front>f{big}</front></fragment-output>'
               f'<fragment-light id="f1"><type>{big}</type><brdf>n{big}</brdf></fragment-light>',
               extra=f'<node-bitmap id="n{big}"><dimensions>8 8 1</dimensions></node-bitmap>')
    res = load_vml_scene(text.encode(), "i.vml")
    assert {"E608", "E601", "E603"} <= {d.code for d in res.diagnostics}
    assert max(len(d.message) for d in res.diagnostics) < 600


@needs_samples
@pytest.mark.parametrize("path", sorted(SAMPLES.glob("*.vml")) if SAMPLES.is_dir() else [], ids=lambda p: p.name)
def test_the_samples_still_read_cleanly_and_import_to_source_that_compiles(tmp_path, path):
    assert load_vml_scene(path.read_bytes(), str(path)).diagnostics == []
    rc, out, err = run("import", path, "-o", tmp_path / "s.mat")
    assert rc == 0, err
    assert run("compile", "-t", "json", tmp_path / "s.mat")[0] == 0


def test_a_vml_bitmap_of_no_texels_is_e700_not_an_internal_error(tmp_path):
    """fuzz seed 600, vml #1054: <dimensions>0 0 0</dimensions> reached the texture look-up."""
    (tmp_path / "in.vml").write_text(
        '<?xml version="1.0"?>\n<vml version="1.0">\n<node-bitmap id="n4" name="empty">\n'
        '<dimensions>0 0 0</dimensions>\n<layers><layer-uint8 name="col_r"></layer-uint8></layers>\n'
        '</node-bitmap>\n<node-material id="n1" name="m"><fragments>\n'
        '<fragment-geometry id="f2"><layer_r>map_u</layer_r><layer_g>map_v</layer_g><layer_b></layer_b>'
        '</fragment-geometry>\n'
        '<fragment-texture id="f1"><bitmap>n4</bitmap><layer_r>col_r</layer_r><layer_g></layer_g><layer_b></layer_b>'
        '<mapping>f2</mapping></fragment-texture>\n'
        '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
        '</fragments></node-material>\n</vml>\n')
    r = rs.run_guarded(["bake", "in.vml", "-o", "o.png", "--size", "2", "--samples", "4", "-q"], cwd=tmp_path,
                      timeout=120)
    assert r.status == 1 and "E700" in r.text and "internal error" not in r.text, r.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vml"]


# --------------------------------------------------------------------------- undefined enum values through every reader

def _golden_lines(name):
    lines = []
    for line in (ROOT / "tests/golden/wire" / name).read_text().splitlines():
        code, _, comment = line.partition("#")
        fields = code.replace("|", " ").split()
        if fields:
            lines.append((fields, line.split("  # ", 1)[-1] if "  # " in line else ""))
    return lines


def _bytes_with(kind: str, index: int, value: int) -> bytes:
    """A golden stream with field ``index`` of its first ``kind`` fragment set to ``value``."""
    for golden in sorted((ROOT / "tests/golden/wire").glob("*.hex")):
        lines = _golden_lines(golden.name)
        hit = next((k for k, (_, c) in enumerate(lines) if re.match(rf"#\d+ {kind} type=", c)), None)
        if hit is not None:
            fields = list(lines[hit][0])
            fields[index] = f"{value:02x}"
            lines[hit] = (fields, "")
            return bytes.fromhex("".join("".join(f) for f, _ in lines))
    pytest.skip(f"no golden stream has a {kind}")


ENUM_BYTES = {"blender-7": ("blender", 4, 7), "blender-9": ("blender", 4, 9), "light-128": ("light", 4, 128),
              "ramp-channel-93": ("ramp", 5, 93), "ramp-type-3": ("ramp", 4, 3), "noise-7": ("noise", 4, 7)}


def _json_with(kind: str, key: str, value):
    for golden in sorted((ROOT / "tests/golden/json").glob("*.json")):
        doc = json.loads(golden.read_text())
        for m in doc.get("materials", []):
            for f in m.get("fragments", []):
                if f.get("fragment") == kind and key in f:
                    f[key] = value
                    return json.dumps(doc).encode()
    pytest.skip(f"no golden JSON has a {kind} with {key}")


ENUM_JSON = {"blender-7": ("blender", "type", 7), "blender-bogus": ("blender", "type", "bogus"),
             "ramp-channel-93": ("ramp", "channel", 93), "ramp-type-bogus": ("ramp", "type", "wobbly"),
             "noise-7": ("noise", "type", 7), "light-128": ("light", "type", 128)}

ENUM_VML_CASES = {"blend-bogus": ("VN_M_BLEND_BOGUS", "VN_M_LIGHT_DIRECT"), "blend-7": ("7", "VN_M_LIGHT_DIRECT"),
                  "light-128": ("VN_M_BLEND_MULTIPLY", "128"), "light-bogus": ("VN_M_BLEND_MULTIPLY", "VN_M_LIGHT_X")}
ENUM_MAT = {"noise": "material m { output color(front: noise(bogus, 1)) }\n",
            "light": "material m { output color(front: light(sideways)) }\n",
            "ramp-channel": "material m { output color(front: ramp(0.5, channel: purple) { 0: rgb(0,0,0) 1: rgb(1,1,1) }) }\n",
            "ramp-mode": "material m { output color(front: ramp(0.5, mode: wobbly) { 0: rgb(0,0,0) 1: rgb(1,1,1) }) }\n"}
ENUM_COMMANDS = {"compile": ["compile", "P", "--target", "json"], "lint": ["lint", "P"], "import": ["import", "P"],
                 "bake": ["bake", "P", "-o", "o.png", "--size", "2", "-q"]}


def _enum_inputs():
    for k, (kind, idx, v) in ENUM_BYTES.items():
        yield f"bytes-{k}", "e.bin", lambda kind=kind, idx=idx, v=v: _bytes_with(kind, idx, v)
    for k, (kind, key, v) in ENUM_JSON.items():
        yield f"json-{k}", "e.json", lambda kind=kind, key=key, v=v: _json_with(kind, key, v)
    for k, (b, l_) in ENUM_VML_CASES.items():
        yield f"vml-{k}", "e.vml", lambda b=b, l_=l_: rs.BLEND_LIGHT_VML.format(blend=b, light=l_).encode()
    for k, src in ENUM_MAT.items():
        yield f"mat-{k}", "e.mat", lambda src=src: src.encode()


ENUM_INPUTS = {name: (file, make) for name, file, make in _enum_inputs()}


@pytest.mark.parametrize("command", list(ENUM_COMMANDS))
@pytest.mark.parametrize("case", list(ENUM_INPUTS))
def test_an_undefined_enum_value_is_a_located_error(case, command, tmp_path):
    file, make = ENUM_INPUTS[case]
    data = make()
    (tmp_path / file).write_bytes(data)
    argv = [file if a == "P" else a for a in ENUM_COMMANDS[command]]
    run = rs.run_guarded(cwd=tmp_path, argv=argv)
    rs.assert_kept(run, input_bytes=len(data), text_stdout=True)
    assert run.status == 1, f"{argv}: status {run.status}\n{run.err.decode('utf-8', 'replace')}"
    assert rs.LOCATION.search(run.text), f"no location in\n{run.text}"


# --------------------------------------------------------------------------- huge number literals through every reader and report format

HUGE = {"digits": "9" * 400, "exponent": "1e999"}


def _huge_input(kind: str, n: str) -> str:
    """A material of ``kind`` with the literal ``n`` wherever a number goes,
    node ids and bitmap sizes included (int(inf) raised OverflowError there)."""
    if kind == "mat":
        return ("material m {\n  g = geometry(\"map_u\", \"map_v\")\n"
                f"  t = texture({n}, g)\n  l = light(direct, falloff: {n}, brdf: {n})\n"
                f"  c = clamp(g * {n}, -{n}, {n})\n  r = ramp(g) {{\n    {n}: {n}\n    0: 1\n  }}\n"
                "  output color(front: t + l + c + r)\n}\n")
    if kind == "json":
        frags = [f'{{"id": 1, "fragment": "texture", "bitmap": {n}, "mapping": 2, "layer_r": "", '
                 f'"layer_g": "", "layer_b": "", "filtered": true}}',
                 f'{{"id": 2, "fragment": "color", "red": {n}, "green": 0, "blue": 0}}',
                 '{"id": 3, "fragment": "output", "label": "color", "front": 1, "back": null}']
        return ('{"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [\n'
                + ",\n".join(frags) + "\n]}]}\n")
    return ('<?xml version="1.0"?>\n<vml version="1.0">\n<node-material id="n3" name="m">\n <fragments>\n'
            '  <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
            '  <fragment-texture id="f1"><bitmap>n7</bitmap><mapping>f2</mapping></fragment-texture>\n'
            f'  <fragment-color id="f2"><color>{n} 0 1</color></fragment-color>\n'
            f'  <fragment-light id="f4"><type>{n}</type><normal_falloff>{n}</normal_falloff></fragment-light>\n'
            ' </fragments>\n</node-material>\n'
            f'<node-bitmap id="n7" name="b"><dimensions>{n} 8 1</dimensions></node-bitmap>\n'
            f'<node-bitmap id="n8" name="c"><dimensions>8 8 1</dimensions><layers><layer-uint8 name="color_r">'
            f'<tiles><tile tile_x="{n}" tile_y="0" tile_z="0">1</tile></tiles></layer-uint8></layers></node-bitmap>\n'
            '</vml>\n')


@pytest.mark.parametrize("kind", ["mat", "json", "vml"])
@pytest.mark.parametrize("literal", list(HUGE))
@pytest.mark.parametrize("argv", [["lint", "--format", f] for f in ("text", "json", "sarif", "github")]
                         + [["compile", "--target", t, "-o", "out"] for t in ("json", "glsl", "bytes")]
                         + [["import", "-o", "out.mat"], ["fmt", "--check"]],
                         ids=lambda a: " ".join(a[:3]))
def test_huge_number_literals_in_every_input_and_output_format(tmp_path, kind, literal, argv):
    if argv[0] == "fmt" and kind != "mat":
        pytest.skip("fmt reads .mat only")
    text = _huge_input(kind, HUGE[literal])
    (tmp_path / f"in.{kind}").write_text(text)
    run = rs.run_guarded(cwd=tmp_path, argv=argv[:1] + [f"in.{kind}"] + argv[1:])
    rs.assert_kept(run, len(text), text_stdout=argv[0] != "compile")
    assert run.status in (1, 2) if argv[0] != "import" else run.status in (0, 1), run.text
    if argv[0] == "lint" and argv[2] in ("json", "sarif"):
        doc = json.loads(run.out)
        if argv[2] == "json":
            assert doc["counts"]["error"] >= 1 and any(d["location"] for d in doc["diagnostics"])
        else:
            results = doc["runs"][0]["results"]
            assert results and all(r["locations"][0]["physicalLocation"]["region"]["startLine"] >= 1
                                   for r in results if "locations" in r)
    if argv[0] == "lint" and argv[2] == "text":
        assert rs.located(run, "E102") or rs.located(run, "E107") or rs.located(run, "E503") or rs.located(run, "E601"), run.text
