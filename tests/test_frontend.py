"""The front end: parsing, error recovery, and lowering to the fragment graph."""
import math

import pytest

from matc.ir import fragments as ir
from matc.frontend.loader import load_source
from matc.frontend.parser import parse

EXAMPLE = '''
# comments run to the end of the line
fn tint(x, c) = x * c                    # reusable expressions, expanded inline

material marble {
    uv    = geometry("map_u", "map_v", "")
    n     = noise(perlin, uv * 8)
    veins = ramp(n, channel: red, mode: smooth) {
        0.0: rgb(0.10, 0.10, 0.12)
        0.5: #d9d9cc
        1.0: rgb(1, 1, 1)
    }
    lit   = tint(veins, light(direct_and_ambient, falloff: 0.1))
    output color(front: lit, back: lit)
    output displacement(front: n * 0.02)
}
'''


def lower(src, path="t.mat"):
    r = load_source(src, path)
    return r.materials, r.diagnostics


def codes(diags):
    return [d.code for d in diags]


def test_issue_example_lowers_to_expected_fragments():
    mats, diags = lower(EXAMPLE)
    assert diags == []
    (m,) = mats
    kinds = [type(f).__name__ for f in m.fragments.values()]
    assert sorted(kinds) == sorted(["Geometry", "Color", "Blender", "Noise", "Ramp", "Light", "Blender",
                                    "Output", "Color", "Blender", "Output"])
    ramp = next(f for f in m.fragments.values() if isinstance(f, ir.Ramp))
    assert ramp.type == ir.RampType.SMOOTH and ramp.channel == ir.RampChannel.RED
    assert [p.pos for p in ramp.points] == [0.0, 0.5, 1.0]
    assert ramp.points[1].rgb == (0xd9 / 255, 0xd9 / 255, 0xcc / 255)
    light = next(f for f in m.fragments.values() if isinstance(f, ir.Light))
    assert light.normal_falloff == 0.1 and light.brdf == ir.NO_NODE
    outs = dict((o.label, o) for _, o in m.outputs())
    assert outs["color"].front == outs["color"].back
    lit = m.fragments[outs["color"].front]
    assert isinstance(lit, ir.Blender) and lit.type == ir.BlendType.MULTIPLY and lit.name == "lit"
    assert m.fragments[lit.data_a] is ramp


def test_every_fragment_span_points_into_the_source():
    (m,), _ = lower(EXAMPLE)
    for f in m.fragments.values():
        assert f.span is not None and f.span.file == "t.mat" and f.span.line >= 1


def test_bindings_are_declarations_order_does_not_matter():
    a, _ = lower("material m { output color(x) x = y * 2 y = view() }")
    b, _ = lower("material m { y = view() x = y * 2 output color(x) }")
    ka = sorted(ir.fragment_key(f) for f in a[0].fragments.values())
    kb = sorted(ir.fragment_key(f) for f in b[0].fragments.values())
    assert ka == kb


def test_cycle_through_bindings_is_representable():
    (m,), diags = lower("material m { a = b + 1  b = a * 2  output color(a) }")
    assert diags == []
    add = next(f for f in m.fragments.values() if isinstance(f, ir.Blender) and f.type == ir.BlendType.ADD)
    mul = m.fragments[add.data_a]
    assert isinstance(mul, ir.Blender) and m.fragments[mul.data_a] is add


def test_alias_only_cycle_is_reported_with_every_binding():
    _, diags = lower("material m { a = b  b = c  c = a  output color(a) }")
    (d,) = [d for d in diags if d.code == "E300"]
    assert "a -> b -> c -> a" in d.message and len(d.notes) == 3


def test_negative_zero_literal_survives():
    (m,), _ = lower("material m { output color(-0.0) }")
    c = next(f for f in m.fragments.values() if isinstance(f, ir.Color))
    assert math.copysign(1, c.red) == -1


def test_unary_minus_of_expression_is_multiply_by_minus_one():
    (m,), _ = lower("material m { output color(-view()) }")
    mul = next(f for f in m.fragments.values() if isinstance(f, ir.Blender))
    assert mul.type == ir.BlendType.MULTIPLY and m.fragments[mul.data_b].rgb == (-1.0, -1.0, -1.0)


def test_mix_is_glsl_mix():
    (m,), _ = lower("material m { a = view() b = geometry(\"map_u\") output color(mix(a, b, 0.25)) }")
    fade = next(f for f in m.fragments.values() if isinstance(f, ir.Blender))
    assert fade.type == ir.BlendType.FADE
    # mix(a, b, t) = a*(1-t) + b*t = FADE(A=b, B=a, control=t)
    assert isinstance(m.fragments[fade.data_a], ir.Geometry) and isinstance(m.fragments[fade.data_b], ir.View)


def test_clamp_limits_are_constant_expressions():
    (m,), diags = lower("material m { lim = rgb(0.25, 0.5, 1) * 2  output color(min(view(), lim)) }")
    assert diags == []
    c = next(f for f in m.fragments.values() if isinstance(f, ir.Clamp))
    assert c.min and c.limit == (0.5, 1.0, 2.0)
    # the binding used as a constant does not also become a fragment
    assert not any(isinstance(f, ir.Blender) for f in m.fragments.values())


def test_clamp_limit_that_varies_is_refused():
    _, diags = lower("material m { output color(max(view(), light())) }")
    assert codes(diags) == ["E110"]


def test_every_fragment_type_is_reachable():
    src = '''material all {
      g = geometry("map_u", "map_v")
      t = texture(4, g, filtered: false)
      a = alternative(t, rgb(1, 0, 0))
      l = light(back_direct_and_ambient, falloff: 0.5, brdf: 9, brdf_r: "r")
      r = reflection(0.2)  tr = transparency(0.1, ior: 1.5)  v = volume(0.3, #102030)
      n = noise(point_signed, g)  k = matrix(view(), [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1])
      c = clamp(n, 0, 1)  an = animation("pulse")
      p = ramp(c, channel: green, type: square) { 0: #000000  1: #ffffff }
      output color(front: a + l - r * tr / v, back: mix(k, p, an))
    }'''
    (m,), diags = lower(src)
    assert diags == []
    assert {f.TYPE for f in m.fragments.values()} == set(ir.FragmentType)


@pytest.mark.parametrize("src,code", [
    ("material m { output color(nosuch) }", "E104"),
    ("material m { output color(frob(1)) }", "E106"),
    ("material m { output color(light(sideways)) }", "E111"),
    ("material m { output color(rgb(1, 2)) }", "E107"),
    ("material m { output color(rgb(1, 2, 3, 4)) }", "E107"),
    ("material m { output color(light(fallof: 1)) }", "E107"),
    ("material m { x = 1 x = 2 output color(x) }", "E105"),
    ("material m { output color(1e999) }", "E102"),
    ("material m { output color(matrix(view(), [1, 2])) }", "E107"),
    ("material m { output color(texture(-1, view())) }", "E107"),
    ("fn f(x) = f(x)\nmaterial m { output color(f(1)) }", "E108"),
    ("material m { output color(\"map_u\") }", "E107"),
    ("import \"no-such-file.mat\"\nmaterial m { output color(1) }", "E103"),
])
def test_errors_have_codes_and_spans(src, code):
    _, diags = lower(src)
    assert code in codes(diags), diags
    d = next(d for d in diags if d.code == code)
    assert d.span is not None and d.span.file == "t.mat"


def test_did_you_mean():
    _, diags = lower("material m { light1 = light() output color(lihgt1) }")
    assert "did you mean 'light1'" in diags[0].message


def test_syntax_errors_are_all_reported():
    src = "material a { x = f(1, 2\n y = 3 }\nmaterial b { z = (1 + ) \n output color(z) }\nmaterial c { r = @ 3 }\n"
    module, diags = parse(src, "s.mat")
    assert module is not None
    assert [(d.code, d.span.line) for d in diags] == [("E100", 2), ("E100", 3), ("E101", 5)]


def test_unexpected_end_of_file():
    _, diags = parse("material m { output color(1 ", "e.mat")
    assert codes(diags) == ["E100"] and "end of file" in diags[0].message


def test_hex_color_versus_comment():
    (m,), diags = lower("material m { output color(#ff0000) # #00ff00 is a comment\n }")
    assert diags == []
    assert next(f for f in m.fragments.values() if isinstance(f, ir.Color)).rgb == (1.0, 0.0, 0.0)


def test_comments_are_collected():
    module, _ = parse("# one\nmaterial m { # two\n output color(1) }\n")
    assert [c.text for c in module.comments] == ["# one", "# two"]


def test_function_argument_lowered_once_per_call():
    (m,), _ = lower("fn sq(x) = x * x\nmaterial m { output color(sq(view())) }")
    assert sum(isinstance(f, ir.View) for f in m.fragments.values()) == 1


def test_import_from_stdlib_dir(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "helpers.mat").write_text("fn double(x) = x * 2\n")
    monkeypatch.setenv("MATC_PATH", str(lib))
    src = tmp_path / "a.mat"
    src.write_text('import "helpers.mat"\nmaterial m { output color(double(view())) }\n')
    (m,), diags = lower(src.read_text(), str(src))
    assert diags == []


def test_unused_import_is_a_warning(tmp_path):
    (tmp_path / "h.mat").write_text("fn double(x) = x * 2\n")
    src = tmp_path / "a.mat"
    _, diags = lower('import "h.mat"\nmaterial m { output color(1) }\n', str(src))
    assert codes(diags) == ["W408"]


def test_deep_nesting_does_not_recurse_out():
    from matc.system.deep import run_deep
    src = "material m { output color(" + "(" * 10000 + "view()" + ")" * 10000 + " + " + \
          " + ".join(["1"] * 10000) + ") }"
    mats, diags = run_deep(lower, src)
    assert diags == [] and len(mats[0].fragments) > 20000


@pytest.mark.parametrize("src", ["materialm { output color(1) }", "fnf(x) = x", "importx \"a.mat\""])
def test_keywords_end_at_a_word_boundary(src):
    _, diags = parse(src, "k.mat")
    assert codes(diags) == ["E100"]
