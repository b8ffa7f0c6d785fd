"""One checker: back-ends trust what the pipeline checked; the JSON and scene
readers check against their shipped schemas, with or without jsonschema_rs."""
from __future__ import annotations

import json

import jsonschema
import pytest

from matc.backends import json_graph as json_writer
from matc.backends.wire import EncodeError, encode_material
from matc.diagnostics import MatcError
from matc.ir.fragments import Animation, Color, Material, Output, Program
from matc.passes import run_pipeline, validate, writable_problems
from matc.readers import json_graph, schema_check
from matc.readers.scene import parse_scene


def good() -> Material:
    return Material("m", {1: Color(0.5, 0.5, 0.5), 2: Output("color", 1, 1)})


def test_the_pipeline_marks_what_it_checked_and_back_ends_do_not_check_again(monkeypatch):
    m, diags = run_pipeline(good())
    assert diags == [] and m.checked and not good().checked
    assert writable_problems(m) == []

    def no_second_check(_):
        raise AssertionError("checked again")
    monkeypatch.setattr("matc.passes.representable", no_second_check)
    monkeypatch.setattr("matc.backends.json_graph.representable", no_second_check)
    assert encode_material(m, 1)
    assert json_writer.to_json(Program((m,)))


def test_an_unchecked_material_is_put_to_the_same_checker():
    bad = Material("m", {1: Animation("x" * 20), 2: Output("color", 1)})
    with pytest.raises(EncodeError) as e:
        encode_material(bad, 1)
    # the wire refuses what the validator says of the field, in the validator's words
    (wire,) = e.value.diagnostics
    (pipeline,) = [d for d in validate(bad) if d.code == "E202"]
    assert wire == pipeline


def test_a_failed_pipeline_leaves_the_material_unchecked():
    m, diags = run_pipeline(Material("m", {1: Output("color", 99)}))
    assert diags and not m.checked


BAD_GRAPHS = [
    {"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [
        {"id": 1, "fragment": "color", "red": "x", "green": 0, "blue": 0}]}]},
    {"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [{"id": 1}]}]},
    {"format": "matc-graph", "version": 1, "materials": [], "extra": True},
]


@pytest.mark.parametrize("doc", BAD_GRAPHS)
def test_the_json_reader_says_the_same_without_jsonschema_rs(monkeypatch, doc):
    text = json.dumps(doc, indent=1)
    with_fast = json_graph.from_json(text, "d.json")[1]
    monkeypatch.setattr(schema_check, "_fast", lambda name: None)
    assert json_graph.from_json(text, "d.json")[1] == with_fast and with_fast


def test_a_valid_graph_reads_the_same_without_jsonschema_rs(monkeypatch):
    text = json_writer.to_json(Program((good(),)))
    fast = json_graph.from_json(text, "g.json")
    monkeypatch.setattr(schema_check, "_fast", lambda name: None)
    assert json_graph.from_json(text, "g.json") == fast and fast[1] == []


def test_an_image_environment_needs_a_file_by_the_schema():
    bad = {"environment": {"type": "image"}}
    with pytest.raises(MatcError) as e:
        parse_scene(bad, "s.json", json.dumps(bad))
    assert e.value.diagnostics[0].code == "E702" and "'file'" in e.value.diagnostics[0].message
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema_check.schema("matc-scene.schema.json"))


def test_scene_messages_keep_line_and_column():
    text = '{\n  "lights": [\n    {"type": "spot"}\n  ]\n}'
    with pytest.raises(MatcError) as e:
        parse_scene(json.loads(text), "s.json", text)
    d = e.value.diagnostics[0]
    assert (d.span.line, d.span.col) == (3, 14) and "lights[0].type" in d.message
