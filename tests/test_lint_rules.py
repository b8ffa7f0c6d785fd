"""lint_material(): W400-W407 on the unoptimised graph."""
from __future__ import annotations

import pytest

from matc.diagnostics import CODES, Severity
from matc.ir.fragments import (Alternative, Binding, Blender, BlendType, Clamp, Color, Geometry, Light, LightType,
                     Material, Noise, Output, Span, Texture, View)
from matc.passes.lint import closest_name, edit_distance, lint_material


def span(line):
    return Span("l.mat", line, 1, line, 4)


def lint(frags, bindings=(), codes=None):
    ds = lint_material(Material("m", frags, bindings=tuple(bindings)))
    assert all(CODES[d.code].severity == Severity.WARNING for d in ds)
    return [d for d in ds if codes is None or d.code in codes]


def test_a_clean_material_has_no_warnings():
    frags = {1: Geometry("map_u", "map_v", ""), 2: Texture(4, "color_r", "color_g", "color_b", True, 1),
             3: Output("color", 2, 2), 4: Output("displacement", None, 2)}
    assert lint(frags, [Binding("tex", 2, span(1), uses=2)]) == []


# --------------------------------------------------------------------------- W400 / W401

def test_dead_fragments_are_reported_once_per_dead_root():
    frags = {1: View(), 2: Color(1.0, 1.0, 1.0), 3: Blender(BlendType.ADD, 1, 2, span=span(3)),
             4: Clamp(data=3, span=span(4)), 5: Color(0.0, 0.0, 0.0, span=span(5)), 6: Output("color", 1)}
    ds = lint(frags, codes={"W400"})
    assert [d.span for d in ds] == [span(4), span(5)]
    assert "clamp with id 4 is not used by any output, nor are the 2 fragments it uses" in ds[0].message
    assert ds[1].message.startswith("color with id 5 is not used by any output; remove it")


def test_an_unused_binding_is_w401_only_with_everything_under_it():
    frags = {1: Light(LightType.DIRECT_AND_AMBIENT), 2: Color(1.0, 1.0, 1.0),
             3: Blender(BlendType.ADD, 1, 2, name="glow", span=span(3)), 4: Output("color", 1)}
    ds = lint(frags, [Binding("glow", 3, span(2)), Binding("v", 1, span(1), uses=1)])
    assert [d.code for d in ds] == ["W401"]
    assert ds[0].message.startswith("binding 'glow' is never used") and ds[0].span == span(2)


def test_a_used_binding_inside_dead_code_is_not_unused():
    # let a = ...; let b = a * 2  (b unused): one W401 for b, no W400 for a
    frags = {1: View(name="a"), 2: Color(2.0, 2.0, 2.0), 3: Blender(BlendType.MULTIPLY, 1, 2, name="b"),
             4: Geometry(), 5: Output("color", 4)}
    ds = lint(frags, [Binding("a", 1, uses=1), Binding("b", 3)])
    assert [(d.code, d.message.split()[1]) for d in ds] == [("W401", "'b'")]


def test_one_dead_input_is_counted_in_the_singular():
    (d,) = lint({1: View(), 2: Clamp(data=1), 3: Output("color")}, codes={"W400"})
    assert "clamp with id 2 is not used by any output, nor is the fragment it uses" in d.message


def test_dead_cycles_are_reported_without_a_root():
    frags = {1: Clamp(data=2), 2: Clamp(data=1), 3: View(), 4: Output("color", 3)}
    ds = lint(frags, codes={"W400"})
    assert len(ds) == 1 and "clamp with id 1" in ds[0].message


def test_no_output_is_e207s_business():
    assert lint({1: View(), 2: Clamp(data=1)}) == []


# --------------------------------------------------------------------------- W402

@pytest.mark.parametrize("name, want", [
    ("map-u", "map_u"), ("mapu", "map_u"), ("Map_U", "map_u"), ("colour_r", "color_r"), ("MAP_V", "map_v"),
    ("vertx", "vertex"), ("vetrex", "vertex"), ("normals", "normal"), ("color-b", "color_b"),
    ("color_red", "color_r"), ("colour_green", "color_g"), ("Color_Blue", "color_b"),
])
def test_layer_typos_get_a_suggestion(name, want):
    (d,) = lint({1: Geometry(name, span=span(2)), 2: Output("color", 1)})
    assert d.code == "W402" and f"did you mean '{want}'?" in d.message and d.span == span(2)
    assert "field 'layer_r'" in d.message


@pytest.mark.parametrize("name", ["map_u", "", "map_w", "color_a", "uv", "pressure", "col_r", "map_uv"])
def test_real_or_ambiguous_layer_names_are_left_alone(name):
    assert lint({1: Geometry(name, name, name), 2: Output("color", 1)}) == []


def test_texture_layers_are_checked_against_bitmap_layers():
    frags = {1: Geometry("map_u"), 2: Texture(3, "Color_R", "color_g", "vertex", True, 1), 3: Output("color", 2)}
    (d,) = lint(frags)
    assert d.code == "W402" and "'Color_R'" in d.message and "'color_r'" in d.message


def test_a_texture_layer_with_its_channel_spelt_out_is_a_near_miss():
    from matc import api
    from matc.system.inputs import Source
    src = 'material m {\n    output color(texture(3, geometry("map_u", "map_v", ""), layer_r: "color_red"))\n}\n'
    (d,) = [d for d in api.lint(Source(src, "t.mat")).diagnostics if d.code == "W402"]
    assert "'color_red'" in d.message and "did you mean 'color_r'?" in d.message
    assert (d.span.line, d.span.col) == (2, 18)       # the texture call


def test_edit_distance():
    assert edit_distance("", "abc") == 3
    assert edit_distance("kitten", "sitting") == 3
    assert edit_distance("vetrex", "vertex") == 1
    assert edit_distance("map_u", "map_u") == 0
    assert closest_name("map_w", ("map_u", "map_v")) is None
    assert closest_name("colr", ("color", "displacement", "audio"), 2) == "color"


# --------------------------------------------------------------------------- W403

def test_alternative_whose_a_needs_nothing_from_the_scene():
    frags = {1: Color(0.5, 0.5, 0.5), 2: Light(LightType.DIRECT), 3: Blender(BlendType.MULTIPLY, 1, 2),
             4: Geometry("map_u"), 5: Alternative(3, 4, span=span(5)), 6: Output("color", 5)}
    (d,) = lint(frags)
    assert d.code == "W403" and d.span == span(5)
    assert "path B can never be chosen" in d.message and "blender with id 3" in d.message
    assert d.notes[0].message == "path B is geometry with id 4"


def test_alternative_whose_a_reads_a_texture_or_layer_is_fine():
    base = {1: Geometry("map_u"), 2: Texture(9, "color_r", mapping=1), 3: Color(1.0, 1.0, 1.0),
            4: Blender(BlendType.MULTIPLY, 2, 3)}
    for a in (1, 2, 4):
        assert lint({**base, 10: Alternative(a, 3), 11: Output("color", 10)}, codes={"W403"}) == []


def test_alternative_with_identical_paths():
    frags = {1: Geometry("map_u"), 2: Noise(mapping=1), 3: Geometry("map_u"), 4: Noise(mapping=3),
             5: Alternative(2, 4), 6: Output("color", 5)}
    (d,) = lint(frags)
    assert d.code == "W403" and "compute the same thing" in d.message
    assert lint({**frags, 5: Alternative(2, None)}, codes={"W403"}) == []


# --------------------------------------------------------------------------- W404-W407

def test_division_by_a_constant_zero():
    frags = {1: Light(LightType.DIRECT_AND_AMBIENT), 2: Color(1.0, -0.0, 0.0, span=span(2)),
             3: Blender(BlendType.DIVIDE, 1, 2, span=span(3)),
             4: Color(0.0, 0.0, 0.0), 5: Blender(BlendType.DIVIDE, 4, 1), 6: Output("color", 3, 5)}
    (d,) = lint(frags)
    assert d.code == "W404" and d.span == span(3) and d.notes[0].span == span(2)
    assert "green and blue channels are 0" in d.message


@pytest.mark.parametrize("label, hint", [("colour", "color"), ("Color", "color"), ("displace", None),
                                         ("particles", None), ("audi", "audio")])
def test_unknown_output_labels(label, hint):
    (d,) = lint({1: View(), 2: Output(label, 1)})
    assert d.code == "W405" and f"'{label}'" in d.message
    assert (f"did you mean '{hint}'?" in d.message) == (hint is not None)


def test_output_without_sides():
    (d,) = lint({1: Output("color", span=span(1))})
    assert d.code == "W406" and d.span == span(1) and "invisible" in d.message


def test_two_outputs_with_one_label():
    frags = {1: Light(LightType.DIRECT_AND_AMBIENT), 2: Output("color", 1, span=span(2)), 3: Output("audio", 1),
             4: Output("color", 1, span=span(4))}
    (d,) = lint(frags)
    assert d.code == "W407" and d.span == span(4) and d.notes[0].span == span(2)
    assert "renderers use only the last" in d.message


def test_lint_tolerates_graphs_the_validator_rejects():
    frags = {1: Clamp(data=2), 2: Clamp(data=1), 3: Blender(BlendType.DIVIDE, 77, "x"), 4: Alternative(99, 1),
             5: Geometry(None, 5, "mapu"), 6: Output(7, 3, 4), 7: "junk"}
    ds = lint_material(Material("m", frags, bindings=(Binding("b", 55), Binding("c", [1]))))
    assert {d.code for d in ds} >= {"W400", "W401", "W402"}


# --------------------------------------------------------------------------- robustness

from hypothesis import given, settings, strategies as st  # noqa: E402

from matc.ir.fragments import FRAGMENT_CLASSES, FragmentType, link_fields  # noqa: E402
from matc.ir.printer import format_material  # noqa: E402
from matc.passes import (detect_cycles, fold_constants, merge_identical, prune_dead,  # noqa: E402
                         validate)

_ANY_LINK = st.one_of(st.none(), st.integers(0, 9))        # ids 0..5 exist; 6..9 dangle


@st.composite
def tangled(draw):
    """Graphs with arbitrary links: cycles, self-links, dangling ids, links to outputs."""
    frags = {}
    for fid in range(draw(st.integers(1, 6))):
        t = draw(st.sampled_from(list(FragmentType)))
        base = Color(0.0, 0.0, 0.0) if t == FragmentType.COLOR else \
            Light(LightType.DIRECT) if t == FragmentType.LIGHT else FRAGMENT_CLASSES[t]()
        links = {n: draw(_ANY_LINK) for n in link_fields(base)}
        frags[fid] = FRAGMENT_CLASSES[t](**{**base.__dict__, **links})
    bindings = tuple(Binding(f"b{i}", draw(st.integers(0, 9)), uses=draw(st.integers(0, 1)))
                     for i in range(draw(st.integers(0, 2))))
    return Material("t", frags, bindings=bindings)


@settings(max_examples=200, deadline=None)
@given(tangled())
def test_checks_lint_and_printer_never_raise(m):
    for check in (validate, detect_cycles, lint_material):
        assert all(d.code in CODES for d in check(m))
    for transform in (prune_dead, fold_constants, merge_identical):
        assert isinstance(format_material(transform(m)), str)
