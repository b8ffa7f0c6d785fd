"""validate(): field kinds, ranges, names, ramps, links, outputs."""
from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import pytest

from matc.ir import fragments as ir
from matc.diagnostics import CODES, Severity
from matc.ir.fragments import (Alternative, Blender, BlendType, Clamp, Color, Geometry, Light, LightType,
                     Material, Matrix, Noise, Output, Ramp, RampPoint, Reflection, Span,
                     Texture, Transparency, Volume)
from matc.passes import validate

FIXTURE = Path(__file__).parent / "fixtures" / "passes" / "validate.txt"


def span(line):
    return Span("t.mat", line, 3, line, 9)


def mat(frags, **kw):
    base = {100: Color(0.0, 0.0, 0.0), 101: Output("color", 100)}
    base.update(frags)
    return Material("t", base, span=span(1), **kw)


def codes(material):
    return [d.code for d in validate(material)]


def one(material, code):
    ds = [d for d in validate(material) if d.code == code]
    assert len(ds) == 1, validate(material)
    return ds[0]


def test_a_good_material_has_nothing_to_say():
    m = Material("t", {
        1: Geometry("map_u", "map_v", ""), 2: Texture(7, "color_r", "color_g", "color_b", True, 1),
        3: Light(LightType.BACK_DIRECT_AND_AMBIENT, 1.0), 4: Blender(BlendType.FADE, 2, 3, 1),
        5: Ramp(ir.RampType.SMOOTH, ir.RampChannel.BLUE, 4, (RampPoint(0.0, 0.0, 0.0, 0.0), RampPoint(1.0, 1.0, 1.0, 1.0))),
        6: Alternative(5, None), 7: Transparency(0.0, 0.5), 8: Volume(0.0, -1.0, math.nan, math.inf),
        9: Output("color", 6, 7), 10: Output("displacement", None, 8)})
    assert validate(m) == []


def test_floats_must_be_floats_and_bools_bools():
    m = mat({1: Color(1, 0.0, 0.0), 2: Clamp(1, 0.0, 0.0, 0.0, data=100), 3: Output("color", 1, 2)})
    ds = validate(m)
    assert [d.code for d in ds] == ["E200", "E200"]
    assert "field 'red'" in ds[0].message and "real number" in ds[0].message
    assert "field 'min'" in ds[1].message and "true or false" in ds[1].message


@pytest.mark.parametrize("frag, field", [
    (Light(6), "type"), (Noise(4, 100), "type"), (Blender(5, 100, 100), "type"),
    (Ramp(3, 0, 100, (RampPoint(0.0, 0.0, 0.0, 0.0),)), "type"),
    (Ramp(0, 3, 100, (RampPoint(0.0, 0.0, 0.0, 0.0),)), "channel"),
])
def test_enum_out_of_range(frag, field):
    d = one(mat({1: frag}), "E201")
    assert f"field '{field}'" in d.message and "protocol does not define" in d.message


def test_enum_of_the_wrong_enumeration_is_a_bad_field():
    d = one(mat({1: Noise(ir.RampType.LINEAR, 100)}), "E200")
    assert "RampType" in d.message


def test_names_longer_than_15_bytes():
    ok = "fifteen_bytes_x"
    accent = "\u00e9" * 8          # 8 characters, 16 bytes
    m = mat({1: Geometry(ok, accent, ""), 2: Light(LightType.DIRECT, brdf_b="x" * 16),
             3: ir.Animation("a" * 20), 4: Output("c" * 16, 1)})
    ds = [d for d in validate(m) if d.code == "E202"]
    assert len(ds) == 4
    assert "layer_g" in ds[0].message and "16 bytes" in ds[0].message
    assert "brdf_b" in ds[1].message and "label" in ds[2].message and "label" in ds[3].message


def test_nul_in_a_name():
    assert "NUL" in one(mat({1: Geometry("map\0u")}), "E200").message


@pytest.mark.parametrize("positions", [(0.0, 0.0), (1.0, 0.5)])
def test_ramp_positions_strictly_increasing(positions):
    pts = tuple(RampPoint(p, 0.0, 0.0, 0.0) for p in positions)
    d = one(mat({1: Ramp(mapping=100, points=pts)}), "E203")
    assert "point 2" in d.message and "strictly increasing" in d.message


def test_ramp_point_limits():
    pts = tuple(RampPoint(float(i), 0.0, 0.0, 0.0) for i in range(ir.RAMP_MAX_POINTS + 1))
    assert codes(mat({1: Ramp(mapping=100, points=pts[:-1])})) == []
    assert "47 points" in one(mat({1: Ramp(mapping=100, points=pts)}), "E204").message
    assert codes(mat({1: Ramp(mapping=100, points=())})) == ["E205"]
    assert codes(mat({1: Ramp(mapping=100, points=(RampPoint(math.nan, 0.0, 0.0, 0.0),))})) == ["E208"]


def test_dangling_references():
    ds = validate(mat({1: Clamp(data=55), 2: Output("color", 1, 77)}))
    assert [d.code for d in ds] == ["E206", "E206"]
    assert "field 'data' links to %55" in ds[0].message and "%77" in ds[1].message


def test_no_output():
    m = Material("lonely", {1: Color(0.0, 0.0, 0.0)}, span=span(4))
    d = one(m, "E207")
    assert "'lonely'" in d.message and d.span == span(4)


@pytest.mark.parametrize("frag, field", [
    (Light(LightType.DIRECT, -0.1), "normal_falloff"), (Light(LightType.DIRECT, math.nan), "normal_falloff"),
    (Reflection(1.5), "normal_falloff"), (Transparency(0.0, 0.0), "refraction_index"),
    (Transparency(0.0, math.inf), "refraction_index"), (Transparency(0.0, -1.3), "refraction_index"),
    (Volume(-1.0), "diffusion"), (Volume(math.nan), "diffusion"),
])
def test_ranges(frag, field):
    assert f"field '{field}'" in one(mat({1: frag}), "E208").message


def test_range_edges_are_allowed():
    m = mat({1: Light(LightType.DIRECT, 0.0), 2: Reflection(1.0), 3: Transparency(-0.0, 5e-324),
             4: Volume(0.0), 5: Clamp(True, math.nan, -math.inf, 1e308, data=100)})
    assert validate(m) == []


def test_too_many_fragments():
    frags = {i: Color(0.0, 0.0, 0.0) for i in range(ir.MAX_FRAGMENTS)}
    frags[-1] = Output("color", 0)
    ds = validate(Material("big", frags))
    assert [d.code for d in ds] == ["E209"]
    assert "65535 fragments" in ds[0].message
    del frags[1]
    assert validate(Material("big", frags)) == []


@pytest.mark.parametrize("frag, fields", [
    (Blender(BlendType.ADD, None, 100), ["data_a"]),
    (Blender(BlendType.DIVIDE, 100, None), ["data_b"]),
    (Blender(BlendType.FADE, 100, 100, None), ["control"]),
    (Blender(BlendType.FADE, None, None, None), ["data_a", "data_b", "control"]),
    (Clamp(), ["data"]), (Matrix(), ["data"]), (Ramp(points=(RampPoint(0.0, 0.0, 0.0, 0.0),)), ["mapping"]),
    (Noise(), ["mapping"]), (Texture(3), ["mapping"]), (Texture(mapping=100), ["bitmap"]),
    (Alternative(None, None), ["alt_a"]),
])
def test_missing_links(frag, fields):
    ds = [d for d in validate(mat({1: frag})) if d.code == "E210"]
    assert [f for f in fields if any(f"'{f}'" in d.message for d in ds)] == fields
    assert len(ds) == len(fields)


def test_optional_links_are_optional():
    m = mat({1: Blender(BlendType.ADD, 100, 100), 2: Alternative(None, 100), 3: Output("color", None, 1),
             4: Output("color")})
    assert validate(m) == []


def test_links_to_outputs():
    m = mat({1: Output("color", 100), 2: Clamp(data=1), 3: Output("displacement", 1, 2)})
    ds = [d for d in validate(m) if d.code == "E211"]
    assert len(ds) == 2
    assert "clamp %2" in ds[0].message and "outputs are roots" in ds[0].message
    assert "output %3" in ds[1].message and "another output" in ds[1].message
    assert CODES["E211"].severity == Severity.ERROR


def test_diagnostics_name_the_fragment_and_carry_its_span():
    m = mat({1: Blender(9, 100, 100, name="veins", span=span(12)), 2: Clamp(data=None, span=span(13))})
    a, b = validate(m)
    assert a.message.startswith("blender 'veins': field 'type'") and a.span == span(12)
    assert b.message.startswith("clamp %2: field 'data'") and b.span == span(13)


@pytest.mark.parametrize("junk", [None, "x", 1.5, [1], (), object()])
def test_garbage_in_any_field_is_reported_never_raised(junk):
    bases = [Color(0.0, 0.0, 0.0), Light(LightType.DIRECT)] + [
        cls() for t, cls in ir.FRAGMENT_CLASSES.items() if t not in (ir.FragmentType.COLOR, ir.FragmentType.LIGHT)]
    for base in bases:
        for wf in ir.wire_fields(base):
            frag = dataclasses.replace(base, **{wf.name: junk})
            ds = validate(mat({1: frag}))
            assert all(d.code in CODES for d in ds)
    assert codes(Material("t", {1: "not a fragment", 2: Output()})) == ["E200"]


def test_fixture():
    m = Material("broken", {
        1: Color(0.5, 0.5, 0.5, span=span(2), name="grey"),
        2: Light(7, 2.0, span=span(3)),
        3: Geometry("map_u", "a_very_long_layer_name", span=span(4), name="uv"),
        4: Ramp(mapping=3, points=(RampPoint(0.0, 0.0, 0.0, 0.0), RampPoint(0.0, 1.0, 1.0, 1.0)), span=span(5)),
        5: Blender(BlendType.FADE, 1, 99, span=span(6), name="mixed"),
        6: Output("color", 5, 7, span=span(7)),
        7: Output("color", 4, span=span(8)),
    }, span=span(1))
    text = "".join(f"{d.code} {d.span}: {d.message}\n" for d in validate(m))
    if os.environ.get("MATC_UPDATE_FIXTURES"):
        FIXTURE.write_text(text)
    assert text == FIXTURE.read_text()


def test_the_pipeline_runs_every_check_then_stops_on_errors():
    from matc.passes import PIPELINE, run_pipeline
    m = mat({1: Clamp(data=1), 2: Clamp(data=55), 3: Output("color", 1, 2), 4: Color(1.0, 1.0, 1.0)})
    seen = []
    out, ds = run_pipeline(m, on_pass=lambda name, mm: seen.append(name))
    assert out is m
    assert [d.code for d in ds] == ["E206", "E300"]
    assert seen == ["validate", "detect-cycles"]
    assert [p.name for p in PIPELINE if p.kind == "check"] == seen


def test_o0_runs_only_the_checks():
    from matc.passes import run_pipeline
    m = mat({1: Color(1.0, 1.0, 1.0), 2: Color(1.0, 1.0, 1.0)})   # dead and duplicate: O1 would drop them
    seen = []
    out, ds = run_pipeline(m, optimise=False, on_pass=lambda name, mm: seen.append(name))
    assert out == m and out.checked and ds == [] and seen == ["validate", "detect-cycles"]
    assert list(run_pipeline(m)[0].fragments) == [100, 101]
