"""The JSON back-end: format, schema, lossless doubles, loader diagnostics
(and JSON of every wrong type at every place, through every command)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import jsonschema
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from matc.backends import json_graph
from matc.backends.json_graph import schema, schema_text, to_json
from matc.readers.json_graph import from_json
from matc.backends.wire import EncodeError, encode_program, wire_ids
from matc.readers.wire import decode_stream
from matc.ir.fragments import (Alternative, Blender, Color, Light, Material, NO_NODE, Noise,
                     Output, Program, Span, Texture, View, fragment_key, relink)
from strategies import materials, programs
from test_wire import golden_programs
import robust_support as rs

ROOT = Path(__file__).resolve().parent.parent

GOLDEN = Path(__file__).parent / "golden" / "json"
SCHEMA_FILE = json_graph.SCHEMA_PATH
VALIDATOR = jsonschema.Draft202012Validator(schema())
UPDATE = os.environ.get("MATC_UPDATE_GOLDEN") == "1"


def keyed(m: Material) -> dict:
    return {g: fragment_key(f) for g, f in m.fragments.items()}


def renumbered(m: Material) -> dict:
    ids = wire_ids(m)
    return {ids[g]: fragment_key(relink(f, ids)) for g, f in m.fragments.items()}


def load_ok(text: str) -> Program:
    p, diags = from_json(text, "t.json")
    assert diags == []
    return p


def doc(*fragments, name="m") -> str:
    return json.dumps({"format": "matc-graph", "version": 1,
                       "materials": [{"name": name, "fragments": list(fragments)}]}, indent=2)


# --------------------------------------------------------------------------- schema

def test_schema_file_is_generated_from_the_ir():
    if UPDATE:
        SCHEMA_FILE.write_text(schema_text())
    assert SCHEMA_FILE.read_text() == schema_text(), "MATC_UPDATE_GOLDEN=1 regenerates it"
    jsonschema.Draft202012Validator.check_schema(json.loads(SCHEMA_FILE.read_text()))


def test_schema_documents_the_double_representation():
    d = schema()["description"]
    for word in ('"nan"', '"inf"', '"-inf"', '"-0.0"', "shortest round-trip"):
        assert word in d


# --------------------------------------------------------------------------- goldens

def _golden_cases():
    cases = {name: prog for name, (prog, _) in golden_programs().items() if name != "gray_big_endian"}
    sp = Span("shiny.vml", 2, 3, 2, 30)
    cases["with_spans"] = Program((Material("shiny", {
        1: Color(1.0, 0.8, 0.0, span=sp, name="gold"),
        2: Output("color", 1, None, span=Span("shiny.vml", 3, 3, 3, 20)),
    }, span=Span("shiny.vml", 1, 1, 4, 2)),), source="shiny.vml")
    return cases


@pytest.mark.parametrize("name", sorted(_golden_cases()))
def test_golden(name):
    program = _golden_cases()[name]
    text = to_json(program, spans=(name == "with_spans"))
    path = GOLDEN / f"{name}.json"
    if UPDATE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    assert path.read_text() == text, f"{path} differs; MATC_UPDATE_GOLDEN=1 rewrites it"
    VALIDATOR.validate(json.loads(text))
    back = load_ok(text)
    assert to_json(back, spans=(name == "with_spans")) == text


def test_golden_gray_text():
    # The layout itself: 2-space indent, fixed key order, one field per line.
    assert (GOLDEN / "gray.json").read_text() == """\
{
  "format": "matc-graph",
  "version": 1,
  "materials": [
    {
      "name": "gray",
      "fragments": [
        {
          "id": 1,
          "fragment": "color",
          "red": 0.5,
          "green": 0.5,
          "blue": 0.5
        },
        {
          "id": 2,
          "fragment": "output",
          "label": "color",
          "front": 1,
          "back": 1
        }
      ]
    }
  ]
}
"""


def test_spans_and_names_round_trip():
    program = _golden_cases()["with_spans"]
    back = load_ok(to_json(program, spans=True))
    (m,) = back.materials
    assert m.span == Span("shiny.vml", 1, 1, 4, 2)
    assert m.fragments[1].span == Span("shiny.vml", 2, 3, 2, 30) and m.fragments[1].name == "gold"
    assert '"source": "shiny.vml"' in to_json(program, spans=True)
    assert "span" not in to_json(program) and "shiny.vml" not in to_json(program)


# --------------------------------------------------------------------------- representation

def test_doubles_are_lossless():
    xs = [math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1.7976931348623157e308, 0.1, 1 / 3]
    m = Material("m", {1: Color(*xs[0:3]), 2: Color(*xs[3:6]), 3: Color(*xs[6:9])})
    text = to_json(Program((m,)))
    d = json.loads(text)["materials"][0]["fragments"]
    assert [d[0][k] for k in ("red", "green", "blue")] == ["nan", "inf", "-inf"]
    assert [d[1][k] for k in ("red", "green", "blue")] == ["-0.0", 0.0, 5e-324]
    assert '"blue": 0.3333333333333333' in text and '"red": 1.7976931348623157e+308' in text
    assert keyed(load_ok(text).materials[0]) == keyed(m)


def test_loader_accepts_integers_and_negative_zero_numbers_for_doubles():
    text = doc({"id": 1, "fragment": "color", "red": 1, "green": -0.0, "blue": "@"})
    (m,) = load_ok(text.replace('"@"', "-0")).materials
    c = m.fragments[1]
    assert c.red == 1.0 and isinstance(c.red, float)
    assert math.copysign(1, c.green) < 0 and math.copysign(1, c.blue) < 0


def test_enums_nodes_and_links():
    m = Material("m", {7: View(), 8: Texture(NO_NODE, "a", "b", "c", False, 7),
                       9: Light(2, 0.5, 12, "", "", ""), 10: Noise(3, None)})
    d = json.loads(to_json(Program((m,))))["materials"][0]["fragments"]
    assert d[1]["bitmap"] is None and d[1]["mapping"] == 1 and d[1]["filtered"] is False
    assert d[2]["type"] == "direct_and_ambient" and d[2]["brdf"] == 12
    assert d[3]["type"] == "point_minus_one_to_one" and d[3]["mapping"] is None


def test_undefined_enum_values_are_integers_both_ways():
    m = Material("m", {1: Blender(9, None, None, None)})
    text = to_json(Program((m,)))
    assert '"type": 9' in text
    VALIDATOR.validate(json.loads(text))
    assert load_ok(text).materials[0].fragments[1].type == 9


def test_ids_are_wire_ids_and_agree_with_the_bytes():
    program, kw = golden_programs()["ramp"]
    from_bytes = decode_stream(encode_program(program, 1)).materials[0]
    from_text = load_ok(to_json(program)).materials[0]
    assert keyed(from_text) == keyed(from_bytes)


def test_invalid_graphs_are_still_written():
    # a cycle and a dangling link: ordered anyway, the dangling id stays dangling
    m = Material("m", {5: Alternative(6, 99), 6: Alternative(5, None), 7: Output("color", 5)})
    text = to_json(Program((m,)))
    d = json.loads(text)["materials"][0]["fragments"]
    assert [f["id"] for f in d] == [1, 2, 3]
    assert d[0]["alt_b"] == 4 and d[1]["alt_a"] == 1 and d[0]["alt_a"] == 2
    back = load_ok(text).materials[0]
    assert 4 not in back.fragments and back.fragments[1].alt_b == 4
    too_long = Material("m", {1: Output("a" * 40)})
    assert load_ok(to_json(Program((too_long,)))).materials[0].fragments[1].label == "a" * 40


def test_values_json_cannot_carry_are_refused():
    for frag in (Color("x", 0, 0), Output(3), Color(True, 0, 0)):
        with pytest.raises(EncodeError) as e:
            to_json(Program((Material("m", {1: frag}),)))
        assert e.value.diagnostics[0].code == "E200"


def test_deterministic_and_ascii_free():
    p = Program((Material("m\u00e9", {1: Output("\u00e9t\u00e9")}),))
    assert to_json(p) == to_json(p) and to_json(p).endswith("}\n")
    assert '"\u00e9t\u00e9"' in to_json(p)


# --------------------------------------------------------------------------- round trips

@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
@pytest.mark.slow
def test_graph_json_graph(p):
    text = to_json(p)
    VALIDATOR.validate(json.loads(text))
    back = load_ok(text)
    assert [m.name for m in back.materials] == [m.name for m in p.materials]
    for m, b in zip(p.materials, back.materials):
        assert keyed(b) == renumbered(m)
    # and JSON -> graph -> JSON is the identity
    assert to_json(back) == text


@settings(deadline=None, max_examples=50, suppress_health_check=[HealthCheck.too_slow])
@given(materials())
@pytest.mark.slow
def test_json_and_bytes_give_the_same_graph(m):
    p = Program((m,))
    assert keyed(load_ok(to_json(p)).materials[0]) == keyed(decode_stream(encode_program(p, 1)).materials[0])


# --------------------------------------------------------------------------- loader errors

GOOD = {"id": 1, "fragment": "color", "red": 1, "green": 0, "blue": 0}

# (document, expected pointer in the message or None for syntax errors, the
#  text at the reported position, whether the schema rejects it too)
BAD = [
    ("", None, "", False),
    ('{"format": "matc-graph",}', None, "}", False),
    ('{"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [\n'
     '  {"id": 1, "fragment": "color", "red": NaN, "green": 0, "blue": 0}]}]}', None, "NaN", False),
    ('{"format": "matc-graph", "version": 1, "materials": [], "materials": []}', None, '"materials"', False),
    ('{"a": "unterminated}', None, '"', False),
    ('{"format": 1} x', None, "x", False),
    ("[" * 100 + "]" * 100, None, "[", False),
    ('{"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": '
     '[{"id": 1, "fragment": "color", "red": 1e400, "green": 0, "blue": 0}]}]}', None, "1e400", False),
    ('[1, 2]', "/", "[", True),
    (json.dumps({"format": "matc-json", "version": 1, "materials": []}), "/format", '"matc-json"', True),
    (json.dumps({"format": "matc-graph", "version": 2, "materials": []}), "/version", "2", True),
    (json.dumps({"format": "matc-graph", "version": 1}), "/", "{", True),
    (json.dumps({"format": "matc-graph", "version": 1, "materials": [], "extra": 1}), "/extra", '"extra"', True),
    (doc(dict(GOOD, red="NaN")), "/materials/0/fragments/0/red", '"NaN"', True),
    (doc(dict(GOOD, red=True)), "/materials/0/fragments/0/red", "true", True),
    (doc(dict(GOOD, fragment="colour")), "/materials/0/fragments/0/fragment", '"colour"', True),
    (doc({"id": 1, "red": 1}), "/materials/0/fragments/0", "{", True),
    (doc({k: v for k, v in GOOD.items() if k != "blue"}), "/materials/0/fragments/0", "{", True),
    (doc(dict(GOOD, id=65535)), "/materials/0/fragments/0/id", "65535", True),
    (doc(dict(GOOD, id="1")), "/materials/0/fragments/0/id", '"1"', True),
    (doc(dict(GOOD, alpha=1)), "/materials/0/fragments/0/alpha", '"alpha"', True),
    (doc(GOOD, dict(GOOD)), "/materials/0/fragments/1/id", "1", False),   # duplicate id
    (doc({"id": 1, "fragment": "blender", "type": "mix"}), "/materials/0/fragments/0/type", '"mix"', True),
    (doc({"id": 1, "fragment": "blender", "type": "FADE"}), "/materials/0/fragments/0/type", '"FADE"', True),
    (doc({"id": 1, "fragment": "blender", "type": 256}), "/materials/0/fragments/0/type", "256", True),
    (doc({"id": 1, "fragment": "output", "front": -1}), "/materials/0/fragments/0/front", "-1", True),
    (doc({"id": 1, "fragment": "clamp", "min": 1}), "/materials/0/fragments/0/min", "1", True),
    (doc({"id": 1, "fragment": "light", "type": "direct", "brdf": 2 ** 32}),
     "/materials/0/fragments/0/brdf", "4294967296", True),
    (doc({"id": 1, "fragment": "matrix", "matrix": [1.0] * 15}), "/materials/0/fragments/0/matrix", "[", True),
    (doc({"id": 1, "fragment": "matrix", "matrix": [1.0] * 15 + ["x"]}),
     "/materials/0/fragments/0/matrix/15", '"x"', True),
    (doc({"id": 1, "fragment": "ramp", "points": [{"pos": 0, "red": 0, "green": 0}]}),
     "/materials/0/fragments/0/points/0", "{", True),
    (doc({"id": 1, "fragment": "ramp", "points": [[0, 0, 0, 0]]}), "/materials/0/fragments/0/points/0", "[", True),
    (doc({"id": 1, "fragment": "animation", "label": 5}), "/materials/0/fragments/0/label", "5", True),
    (doc({"id": 1, "fragment": "view", "span": "nowhere"}), "/materials/0/fragments/0/span", '"nowhere"', True),
    (doc({"id": 1, "fragment": "view", "name": None}), "/materials/0/fragments/0/name", "null", True),
    (doc(GOOD, name=3), "/materials/0/name", "3", True),
]


@pytest.mark.parametrize("text, pointer, at, schema_rejects", BAD)
def test_bad_documents_give_e503_with_a_location(text, pointer, at, schema_rejects):
    program, diags = from_json(text, "bad.json")
    assert program.materials == () and diags
    assert all(d.code == "E503" for d in diags)
    d = next((d for d in diags if pointer is None or f"at {pointer}:" in d.message), None)
    assert d is not None, [x.message for x in diags]
    # the span's line:col points at the offending text
    lines = text.split("\n")
    offset = sum(len(x) + 1 for x in lines[:d.span.line - 1]) + d.span.col - 1
    assert d.span.file == "bad.json"
    assert text[offset:offset + len(at)] == at, (d.span, text[offset:offset + 20])
    if pointer is not None:       # the schema agrees, except where it cannot say (unique ids)
        assert VALIDATOR.is_valid(json.loads(text)) != schema_rejects


def test_location_on_a_later_line():
    text = doc(GOOD, dict(GOOD, id=2, green="zero"))
    (d,) = from_json(text, "x.json")[1]
    assert d.span.line == text[:text.index('"zero"')].count("\n") + 1
    assert "/materials/0/fragments/1/green" in d.message


def test_several_errors_are_all_reported_in_order():
    _, diags = from_json(doc(dict(GOOD, red="a"), dict(GOOD, id=2, blue="b")))
    assert [d.message.split(":")[0] for d in diags] == [
        "at /materials/0/fragments/0/red", "at /materials/0/fragments/1/blue"]


def test_bytes_input():
    assert from_json(doc(GOOD).encode())[1] == []
    assert from_json("\ufeff" + doc(GOOD))[1] == []
    _, diags = from_json(b"\xff\xfe{}")
    assert diags[0].code == "E503" and "UTF-8" in diags[0].message


def test_a_document_reads_the_same_whatever_its_white_space_and_key_spelling():
    """Plain keys are read a faster way than keys with escapes, a '/' or a
    '~' (their pointers escaped), and than what is wrong: the same values, the
    same places, the same findings either way."""
    good = {"format": "matc-graph", "version": 1,
            "materials": [{"name": "m", "fragments": [GOOD, {"id": 2, "fragment": "output", "label": "color",
                                                             "front": 1, "back": None}]}]}
    texts = [json.dumps(good), json.dumps(good, indent=3), json.dumps(good, separators=(",", ":")),
             json.dumps(good, indent="\t", separators=(" ,\r\n", "\n :  "))]
    spelt = [t.replace('"fragment"', '"\\u0066ragment"') for t in texts]
    read = [from_json(t, "x.json") for t in texts + spelt]
    assert all(not diags for _, diags in read)
    assert all([keyed(m) for m in p.materials] == [keyed(m) for m in read[0][0].materials] for p, _ in read)
    for t in texts + spelt:             # each fragment's span is where its object is
        (m,) = from_json(t, "x.json")[0].materials
        starts = [k for k, c in enumerate(t) if c == "{"][2:]
        assert [(f.span.line, f.span.col) for f in m.fragments.values()] == \
            [(t[:k].count("\n") + 1, k - t.rfind("\n", 0, k)) for k in starts]
    # a key twice is that, at the second, before its missing colon; a '/' and a '~' escaped in the pointer
    for second in ('"red" 2', '"\\u0072ed" 2'):
        (d,) = from_json('{"red": 1,\n  ' + second + "}", "x.json")[1]
        assert d.message == "not valid JSON: duplicate key 'red'" and (d.span.line, d.span.col) == (2, 3)
    text = json.dumps(dict(good, **{"a/b~c": 1}), indent=1)
    (d,) = from_json(text, "x.json")[1]
    at = text.index('"a/b~c"')
    assert d.message.startswith("at /a~1b~0c: unknown key 'a/b~c'")
    assert (d.span.line, d.span.col) == (text[:at].count("\n") + 1, at - text.rfind("\n", 0, at))


def test_lone_surrogate_is_refused():
    _, diags = from_json(doc({"id": 1, "fragment": "animation", "label": "\\ud800"}).replace("\\\\", "\\"))
    assert diags and diags[0].code == "E503"


def test_integral_floats_count_as_integers_like_the_schema():
    (m,) = load_ok(doc(dict(GOOD, id=3.0))).materials
    assert list(m.fragments) == [3]
    assert VALIDATOR.is_valid(json.loads(doc(dict(GOOD, id=3.0))))


@settings(deadline=None, max_examples=300)
@given(st.text(max_size=200))
def test_never_raises_on_random_text(text):
    program, diags = from_json(text)
    assert diags or program is not None


@settings(deadline=None, max_examples=300)
@given(st.data())
@pytest.mark.slow
def test_never_raises_on_mutated_documents(data):
    text = (GOLDEN / "ramp.json").read_text()
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 8)))
        text = text[:i] + data.draw(st.sampled_from(["", "0", '"', "{", "]", ",", "null", "-", "1e999",
                                                     "\\u", "true", '"nan"', "9" * 50])) + text[j:]
    program, diags = from_json(text)
    for d in diags:
        assert d.code == "E503" and d.span is not None and d.span.line >= 1
    if not diags:
        to_json(program)           # whatever loads can be written again


# --------------------------------------------------------------------------- JSON of every wrong type at every place

WRONG_VALUES = {"list": [], "object": {}, "string": "x", "empty": "", "int": 7, "negative": -1, "float": 1.5,
                "huge": 10 ** 30, "bool": True, "null": None, "nested": [[{"a": []}]], "control": "\x1b[2J\x07"}
GOLDEN_JSON = json.loads((ROOT / "tests/golden/json/program.json").read_text())


def _json_places():
    """Every place in program.json: (label, path of keys)."""
    places = [("top-level", ())]

    def walk(v, path):
        if isinstance(v, dict):
            for k, x in v.items():
                places.append(("/".join(map(str, path + (k,))), path + (k,)))
                walk(x, path + (k,))
        elif isinstance(v, list):
            for i, x in enumerate(v[:2]):
                places.append(("/".join(map(str, path + (i,))), path + (i,)))
                walk(x, path + (i,))
    walk(GOLDEN_JSON, ())
    return places


def _replaced(path, value):
    doc = json.loads(json.dumps(GOLDEN_JSON))
    if not path:
        return value
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    return doc


def _json_run(tmp_path, doc, command):
    data = json.dumps(doc).encode()
    (tmp_path / "w.json").write_bytes(data)
    argv = {"compile": ["compile", "w.json", "--target", "json"], "lint": ["lint", "w.json", "--format", "sarif"],
            "import": ["import", "w.json"]}[command]
    return rs.run_inprocess(argv), len(data)


@pytest.mark.parametrize("command", ["compile", "lint", "import"])
@pytest.mark.parametrize("place", [label for label, _ in _json_places()])
@pytest.mark.slow
def test_json_of_every_wrong_type_at_every_place(place, command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = dict(_json_places())[place]
    for kind, value in WRONG_VALUES.items():
        run, size = _json_run(tmp_path, _replaced(path, value), command)
        rs.assert_kept(run, input_bytes=size, names=("w.json",), leak_check=False)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(place=st.sampled_from([p for _, p in _json_places()]),
       value=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                          lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                                      max_size=3), max_leaves=8),
       command=st.sampled_from(["compile", "lint", "import"]))
@pytest.mark.slow
def test_json_any_value_anywhere(tmp_path_factory, place, value, command):
    tmp_path = tmp_path_factory.mktemp("j")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        run, size = _json_run(tmp_path, _replaced(place, value), command)
    finally:
        os.chdir(cwd)
    rs.assert_kept(run, input_bytes=size, names=("w.json",), leak_check=False)
