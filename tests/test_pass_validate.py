"""validate() beyond tests/fixtures/passes/validate.txt: values the printout cannot
show (ints for floats, enums of the wrong enumeration, garbage), limits too long
to print, and the order the pipeline runs its checks in."""
from __future__ import annotations

import dataclasses

import pytest

from matc.ir import fragments as ir
from matc.diagnostics import CODES, Severity
from matc.ir.fragments import Clamp, Color, Light, LightType, Material, Noise, Output, Ramp, RampPoint, Span
from matc.passes import validate

def span(line):
    return Span("t.mat", line, 3, line, 9)


def mat(frags, **kw):
    base = {100: Color(0.0, 0.0, 0.0), 101: Output("color", 100)}
    base.update(frags)
    return Material("t", base, span=span(1), **kw)


def one(material, code):
    ds = [d for d in validate(material) if d.code == code]
    assert len(ds) == 1, validate(material)
    return ds[0]


def test_floats_must_be_floats_and_bools_bools():
    m = mat({1: Color(1, 0.0, 0.0), 2: Clamp(1, 0.0, 0.0, 0.0, data=100), 3: Output("color", 1, 2)})
    ds = validate(m)
    assert [d.code for d in ds] == ["E200", "E200"]
    assert "field 'red'" in ds[0].message and "real number" in ds[0].message
    assert "field 'min'" in ds[1].message and "true or false" in ds[1].message


def test_enum_of_the_wrong_enumeration_is_a_bad_field():
    d = one(mat({1: Noise(ir.RampType.LINEAR, 100)}), "E200")
    assert "RampType" in d.message


def test_ramp_point_limits(codes):
    pts = tuple(RampPoint(float(i), 0.0, 0.0, 0.0) for i in range(ir.RAMP_MAX_POINTS + 1))
    assert codes(validate(mat({1: Ramp(mapping=100, points=pts[:-1])}))) == []
    assert "47 points" in one(mat({1: Ramp(mapping=100, points=pts)}), "E204").message


def test_too_many_fragments():
    frags = {i: Color(0.0, 0.0, 0.0) for i in range(ir.MAX_FRAGMENTS)}
    frags[-1] = Output("color", 0)
    ds = validate(Material("big", frags))
    assert [d.code for d in ds] == ["E209"]
    assert "65535 fragments" in ds[0].message
    del frags[1]
    assert validate(Material("big", frags)) == []


@pytest.mark.parametrize("junk", [None, "x", 1.5, [1], (), object()])
def test_garbage_in_any_field_is_reported_never_raised(junk, codes):
    bases = [Color(0.0, 0.0, 0.0), Light(LightType.DIRECT)] + [
        cls() for t, cls in ir.FRAGMENT_CLASSES.items() if t not in (ir.FragmentType.COLOR, ir.FragmentType.LIGHT)]
    for base in bases:
        for wf in ir.wire_fields(base):
            frag = dataclasses.replace(base, **{wf.name: junk})
            ds = validate(mat({1: frag}))
            assert all(d.code in CODES for d in ds)
    assert codes(validate(Material("t", {1: "not a fragment", 2: Output()}))) == ["E200"]


def test_a_link_to_an_output_is_an_error():
    assert CODES["E211"].severity == Severity.ERROR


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


def test_the_ranges_of_e208_are_the_ir_schemas():
    """Each number field's range is declared with the field (matc.ir.fragments: ValueRange);
    the validator enforces exactly those, in their words, and the language server's hovers
    say the same words of the builtin parameter of that name."""
    import math
    from matc.frontend.builtins import BUILTINS
    from matc.lsp.features import builtin_markdown
    ranged = {(cls.__name__, wf.name): wf.range for cls in ir.FRAGMENT_CLASSES.values()
              for wf in ir.wire_fields(cls) if wf.range is not None}
    assert ranged == {("Light", "normal_falloff"): ir.UNIT, ("Reflection", "normal_falloff"): ir.UNIT,
                      ("Transparency", "normal_falloff"): ir.UNIT, ("Transparency", "refraction_index"): ir.POSITIVE,
                      ("Volume", "diffusion"): ir.NON_NEGATIVE}
    assert ir.value_ranges() == {"normal_falloff": ir.UNIT, "refraction_index": ir.POSITIVE,
                                 "diffusion": ir.NON_NEGATIVE}
    plain = {"Light": Light(LightType.DIRECT), "Reflection": ir.Reflection(), "Transparency": ir.Transparency(),
             "Volume": ir.Volume()}
    for (name, field), r in ranged.items():
        inside = (r.low + min(r.high, 1.0)) / 2
        outside = [math.nan, r.low - 1.0, *([r.low] if r.low_open else []), *([r.high] if r.high_open else []),
                   *([] if r.high_open else [r.high + 1.0])]
        for v in [inside, *([r.low] if not r.low_open else [])]:
            frag = dataclasses.replace(plain[name], **{field: v})
            assert [d for d in validate(mat({1: frag})) if d.code == "E208"] == [], (name, field, v)
        for v in outside:
            frag = dataclasses.replace(plain[name], **{field: v})
            d = one(mat({1: frag}), "E208")
            assert f"field '{field}' is {v!r}; it must be {r.words}" in d.message, d.message
    words = builtin_markdown(BUILTINS["transparency"])
    assert ir.UNIT.words in words and ir.POSITIVE.words in words

