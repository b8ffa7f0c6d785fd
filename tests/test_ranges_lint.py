"""The value ranges where users see them: lint's W410 and W411 (with their
spans, a scene's declared layer ranges and suppressions), ``--emit ir``, and
the scene file's layer declarations."""
from __future__ import annotations

import json

import pytest

from cli_support import matc

from matc import api
from matc.diagnostics import MatcError
from matc.frontend.loader import load_source
from matc.ir.fragments import Output
from matc.passes.ranges import value_ranges
from matc.readers.scene import parse_scene


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def codes(diags, wanted=("W410", "W411")):
    return [d for d in diags if d.code in wanted]


def test_a_colour_past_one_is_w410_with_its_span_and_amount(tmp_path):
    src = write(tmp_path, "hot.mat", "material hot {\n    output color(front: light() * 2)\n}\n")
    (d,) = codes(api.lint(src, isolated=True, cache=False).diagnostics)
    assert d.code == "W410" and (d.span.line, d.span.col) == (2, 25)
    assert "by up to 1" in d.message and "red up to 2" in d.message and "[0.4, 2]" in d.message
    assert d.notes and d.notes[0].span.line == 2


def test_a_colour_below_zero_is_w410(tmp_path):
    src = write(tmp_path, "neg.mat", "material neg {\n    output color(front: 0.5 - noise(perlin_signed, "
                                     "geometry(\"map_u\", \"map_v\", \"\")))\n}\n")
    (d,) = api.lint(src, isolated=True, cache=False).diagnostics
    assert d.code == "W410" and "down to -0.5" in d.message


def test_colours_within_one_and_unbounded_ones_are_not_warned(tmp_path):
    src = write(tmp_path, "ok.mat", "material ok {\n"
                                    "    output color(front: mix(#102030, #ffffff, noise(mapping: geometry(\"map_u\", \"map_v\", \"\"))) * light())\n"
                                    "}\n"
                                    "material unknown {\n"
                                    "    output color(front: geometry(\"temp\", \"temp\", \"temp\"))\n"
                                    "}\n")
    r = api.lint(src, isolated=True, cache=False)
    assert not [d for d in r.diagnostics if d.code.startswith("E")], r.diagnostics
    assert codes(r.diagnostics) == []


@pytest.mark.parametrize("expr, low, high", [("sin(u * 6.2831853)", -1.0, 1.0), ("sin(u * 70)", -1.0, 1.0),
                                             ("cos(u * 20) * 0.5 + 0.5", 0.0, 1.0), ("pow(u, 2.2) * 1.5", 0.0, 1.5)])
def test_a_lowered_built_in_ranges_over_its_own_values_not_its_ramps_added(expr, low, high):
    src = f'material wave {{\n    u = geometry("map_u", "map_u", "map_u")\n    output color(front: {expr})\n}}\n'
    m = load_source(src, "wave.mat").materials[0]
    out = next(f for f in m.fragments.values() if isinstance(f, Output))
    got = value_ranges(m.fragments)[out.front].channels[0]
    assert low - 0.002 < got.lo <= low + 0.01 and high - 0.01 <= got.hi < high + 0.002, got


def test_a_divisor_that_can_be_zero_is_w411(tmp_path):
    src = write(tmp_path, "div.mat", "material div {\n"
                                     "    n = noise(mapping: geometry(\"map_u\", \"map_v\", \"\"))\n"
                                     "    output color(front: clamp(0.1 / n, 0, 1))\n"
                                     "}\n")
    (d,) = codes(api.lint(src, isolated=True, cache=False).diagnostics)
    assert d.code == "W411" and d.span.line == 3
    assert "can be 0" in d.message and "noise 'n'" in d.message
    assert d.notes[0].span.line == 2


def test_a_scene_declared_layer_range_is_used(tmp_path):
    src = write(tmp_path, "temp.mat", "material temp {\n    output color(front: geometry(\"temp\", \"temp\", "
                                      "\"temp\") * 0.02)\n}\n")
    assert codes(api.lint(src, isolated=True, cache=False).diagnostics) == []      # unbounded: no word
    scene = write(tmp_path, "s.json", json.dumps({"version": 1, "layers": {"temp": {"range": [0, 100]}}}))
    (d,) = codes(api.lint(src, scene=str(scene), isolated=True, cache=False).diagnostics)
    assert d.code == "W410" and "[0, 2]" in d.message
    cool = write(tmp_path, "c.json", json.dumps({"version": 1, "layers": {"temp": {"range": [0, 50]}}}))
    assert codes(api.lint(src, scene=str(cool), isolated=True, cache=False).diagnostics) == []
    r = api.compile(src, scene=str(scene))
    assert [d.code for d in r.diagnostics] == ["W410"]


def test_w410_can_be_silenced(tmp_path):
    src = write(tmp_path, "hot.mat", "material hot {\n    output color(front: light() * 2)   # matc: ignore[W410]\n}\n")
    assert codes(api.lint(src, isolated=True, cache=False).diagnostics) == []
    src = write(tmp_path, "hot2.mat", "material hot {\n    output color(front: light() * 2)\n}\n")
    assert codes(api.lint(src, isolated=True, cache=False, ignore=["W410"]).diagnostics) == []


def test_emit_ir_shows_ranges(tmp_path):
    src = write(tmp_path, "m.mat", "material m {\n    n = noise(mapping: geometry(\"map_u\", \"map_v\", \"\"))\n"
                                   "    output color(front: n * #ff8000)\n}\n")
    r = matc("compile", "--emit", "ir", src, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert any(line.startswith("  %") and "noise" in line and line.endswith("range [0, 1]") for line in lines)
    assert any("blender multiply" in line and line.endswith("range ([0, 1], [0, 0.215861], 0)") for line in lines)
    assert not any(" = output " in line and "  range " in line for line in lines)


# --------------------------------------------------------------------------- the scene file

def test_scene_layer_declarations():
    s = parse_scene({"version": 1, "layers": {"temp": {"source": 0.5, "range": [0, 100]},
                                              "rgb": {"range": [[0, 1], [-1, 1], [2, 3]]}, "map_u": "u"}})
    assert s.layers == {"temp": (0.5,), "rgb": None, "map_u": "u"}
    assert s.layer_ranges == {"temp": ((0.0, 100.0),) * 3, "rgb": ((0.0, 1.0), (-1.0, 1.0), (2.0, 3.0))}
    ctx = s.context()
    assert ctx.layer_ranges == s.layer_ranges and "rgb" not in ctx.layers


@pytest.mark.parametrize("decl, words", [
    ({"range": [5, 1]}, "lo <= hi"),
    ({"range": [0, 1], "sauce": 1}, "unknown key 'sauce'"),
    ({"source": "u"}, "needs a 'range'"),
    ({"range": [1]}, "[lo, hi] or three [lo, hi]"),
    ({"source": "w", "range": [0, 1]}, "layers.temp.source"),
])
def test_bad_layer_declarations_are_e702(decl, words):
    with pytest.raises(MatcError) as e:
        parse_scene({"version": 1, "layers": {"temp": decl}})
    (d,) = e.value.diagnostics
    assert d.code == "E702" and words in d.message


def test_no_range_warning_about_what_a_failed_expression_stands_in_for(tmp_path):
    src = write(tmp_path, "bad.mat", "material bad {\n    output color(front: light() * 2 + nope)\n}\n"
                                     "material good {\n    output color(front: light() * 2)\n}\n")
    diags = api.lint(src, isolated=True, cache=False).diagnostics
    assert sorted((d.code, d.span.line) for d in diags) == [("E104", 2), ("W410", 5)]


def test_bake_metadata_records_declared_layer_ranges_only_when_there_are_some():
    from matc.ir.context import BakeContext
    assert "layer_ranges" not in BakeContext().to_json()
    got = BakeContext(layer_ranges={"temp": ((0.0, 100.0),) * 3}).to_json()["layer_ranges"]
    assert got == {"temp": [[0.0, 100.0]] * 3}
