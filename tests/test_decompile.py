"""Decompiling graphs to source: the source compiles back to the same graph,
and names the language cannot spell reach the source escaped (matc import)."""
from __future__ import annotations

import dataclasses
import json
import math
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robust_support as rs

from matc.ir import fragments as ir
from matc.backends.decompile import color_text, decompile, decompile_material, number_text, spellable
from matc.ir.graph import same_graph
from matc.frontend.format import format_source
from matc.frontend.loader import load_source
from matc.passes import run_pipeline
from strategies import materials


def recompile(text: str) -> list[ir.Material]:
    loaded = load_source(text, "<decompiled>")
    assert [d for d in loaded.diagnostics if d.code.startswith("E1")] == [], (text, loaded.diagnostics)
    return loaded.materials


def round_trip(m: ir.Material) -> tuple[str, ir.Material]:
    d = decompile([m])
    assert d.diagnostics == [], d.diagnostics
    (back,) = recompile(d.text)
    back2, _ = run_pipeline(back, optimise=False)
    return d.text, back2


# --------------------------------------------------------------------------- same_graph itself


def _m(frags):
    return ir.Material("m", frags)


def test_same_graph_renumbering_and_differences():
    a = _m({1: ir.Color(0.5, 0.5, 0.5), 2: ir.Output("color", 1, None)})
    b = _m({7: ir.Output("color", 3, None), 3: ir.Color(0.5, 0.5, 0.5)})
    assert same_graph(a, b)
    assert not same_graph(a, _m({1: ir.Color(0.5, 0.5, 0.5), 2: ir.Output("color", None, 1)}))
    assert not same_graph(a, _m({1: ir.Color(-0.0, 0.5, 0.5), 2: ir.Output("color", 1, None)}))
    nan = _m({1: ir.Color(math.nan, 0, 0), 2: ir.Output("color", 1, None)})
    assert same_graph(nan, nan)


def test_same_graph_pairing_by_id_order_is_only_a_shortcut():
    # Paired by id order, 3 -> 7 reads 5 where the output reads 6: not that
    # pairing, and no other (the colours differ).
    a = _m({1: ir.Color(0.5, 0.5, 0.5), 2: ir.Color(1.0, 1.0, 1.0), 3: ir.Output("color", 1, None)})
    assert not same_graph(a, _m({5: ir.Color(0.5, 0.5, 0.5), 6: ir.Color(1.0, 1.0, 1.0),
                                 7: ir.Output("color", 6, None)}))
    # The ids in the other order: not the id-order pairing, still the same graph.
    assert same_graph(a, _m({5: ir.Output("color", 7, None), 6: ir.Color(1.0, 1.0, 1.0),
                             7: ir.Color(0.5, 0.5, 0.5)}))
    # Links to no fragment are one kind of value, whatever id they name.
    assert same_graph(_m({1: ir.Output("color", 9, None)}), _m({1: ir.Output("color", 8, None)}))


def test_same_graph_sharing_is_not_duplication():
    # Two users of one colour versus two users of two equal colours (the second graph
    # keeps an unused third colour so that the counts match).
    c = ir.Color(1.0, 1.0, 1.0)
    shared = _m({1: c, 2: c, 3: ir.Blender(ir.BlendType.ADD, 1, 1), 4: ir.Blender(ir.BlendType.ADD, 2, 2),
                 5: ir.Output("color", 3, 4)})
    crossed = _m({1: c, 2: c, 3: ir.Blender(ir.BlendType.ADD, 1, 2), 4: ir.Blender(ir.BlendType.ADD, 1, 2),
                  5: ir.Output("color", 3, 4)})
    assert not same_graph(shared, crossed)
    assert same_graph(shared, shared)


# --------------------------------------------------------------------------- literals


@pytest.mark.parametrize("v", [0.0, -0.0, 0.5, -0.5, 1e-300, 5e-324, -5e-324, 1.7976931348623157e308,
                               math.inf, -math.inf, math.nan, 1 / 3, 0.1, 1e16, 123456789.0])
def test_numbers_round_trip_exactly(v):
    m = _m({1: ir.Color(v, v, v), 2: ir.Clamp(True, v, -v, v, 1), 3: ir.Output("color", 2, None)})
    text, back = round_trip(m)
    assert same_graph(m, back), text


def test_colour_literals():
    assert color_text((1.0, 0.0, 0.0), True) == "#ff0000"
    assert color_text((0.5, 0.5, 0.5), True) == "0.5"
    assert color_text((-math.inf,) * 3, True) == "rgb(-inf, -inf, -inf)"
    assert color_text((-math.inf,) * 3, False) == "-inf"
    assert color_text((0.1, 0.2, 0.3), True) == "rgb(0.1, 0.2, 0.3)"
    assert color_text((-0.0, 0.0, 0.0), True) == "rgb(-0.0, 0.0, 0.0)"   # -0.0 is not #00...
    assert number_text(-0.0) == "-0.0"


# --------------------------------------------------------------------------- idioms


def _text_of(frags) -> str:
    text, diags = decompile_material(_m(frags))
    assert diags == []
    return text


def test_idioms_operators_unary_minus_clamp_mix():
    L = ir.Light(ir.LightType.DIRECT_AND_AMBIENT)
    frags = {1: L, 2: ir.Color(-1.0, -1.0, -1.0), 3: ir.Blender(ir.BlendType.MULTIPLY, 1, 2),
             4: ir.Clamp(True, 1.0, 1.0, 1.0, 3), 5: ir.Clamp(False, 0.0, 0.0, 0.0, 4),
             6: ir.Color(0.25, 0.25, 0.25), 7: ir.View(), 8: ir.Color(0.5, 0.5, 0.5),
             9: ir.Blender(ir.BlendType.FADE, 6, 7, 8), 10: ir.Blender(ir.BlendType.ADD, 5, 9),
             11: ir.Output("color", 10, None)}
    text = _text_of(frags)
    assert "output color(front: clamp(-light(), 0.0, 1.0) + mix(view(), 0.25, 0.5))" in text
    (back,) = recompile(text)
    assert same_graph(_m(frags), back)


def test_negated_literal_stays_a_blender():
    frags = {1: ir.Color(0.5, 0.5, 0.5), 2: ir.Color(-1.0, -1.0, -1.0),
             3: ir.Blender(ir.BlendType.MULTIPLY, 1, 2), 4: ir.Output("color", 3, None)}
    text = _text_of(frags)
    assert "0.5 * -1.0" in text
    (back,) = recompile(text)
    assert same_graph(_m(frags), back)


def test_shared_dead_and_cyclic_fragments_get_bindings():
    frags = {1: ir.Geometry("map_u", "map_v", ""), 2: ir.Noise(ir.NoiseType.POINT_ZERO_TO_ONE, 1),
             3: ir.Texture(4, "color_r", "color_g", "color_b", True, 1),
             4: ir.Blender(ir.BlendType.MULTIPLY, 2, 3), 5: ir.Output("color", 4, None),
             6: ir.Reflection(0.25),                                    # dead
             7: ir.Blender(ir.BlendType.ADD, 8, 8), 8: ir.Blender(ir.BlendType.SUBTRACT, 7, 7)}  # cycle
    text = _text_of(frags)
    assert 'uv = geometry("map_u", "map_v")' in text
    assert "noise(point, uv) * texture(4, uv)" in text
    assert "refl = reflection(0.25)" in text
    (back,) = recompile(text)
    assert same_graph(_m(frags), back)


def test_ramp_matrix_volume_light_and_names():
    pts = (ir.RampPoint(0.0, 0.0, 0.0, 0.0), ir.RampPoint(0.5, 1.0, 0.5, 0.25), ir.RampPoint(1.0, 1, 1, 1))
    frags = {1: ir.View(), 2: ir.Ramp(ir.RampType.SMOOTH, ir.RampChannel.BLUE, 1, pts),
             3: ir.Matrix(tuple(float(i) for i in range(16)), 2),
             4: ir.Volume(0.5, 0.1, 0.2, 0.3), 5: ir.Light(ir.LightType.BACK_AMBIENT, 0.5, 12, "a\"b", "c\\", ""),
             6: ir.Blender(ir.BlendType.DIVIDE, 3, 4), 7: ir.Blender(ir.BlendType.SUBTRACT, 6, 5),
             8: ir.Animation("pulse"), 9: ir.Alternative(7, 8), 10: ir.Output("displacement", 9, 9)}
    text = _text_of(frags)
    assert "ramp(view(), blue, smooth) {" in text
    assert "0.5: rgb(1.0, 0.5, 0.25)" in text
    assert 'light(back_ambient, normal_falloff: 0.5, brdf: 12, brdf_r: "a\\"b", brdf_g: "c\\\\")' in text
    assert "output displacement(front: choice, back: choice)" in text
    (back,) = recompile(text)
    assert same_graph(_m(frags), back)


def test_binding_names_come_from_fragment_names_when_usable():
    c = ir.Color(0.5, 0.5, 0.5, name="base")
    frags = {1: c, 2: ir.Blender(ir.BlendType.ADD, 1, 1), 3: ir.Output("color", 2, None)}
    text = _text_of(frags)
    assert "base = 0.5" in text and "front: base + base" in text


def test_deep_chains_get_intermediate_bindings():
    frags = {0: ir.View()}
    for i in range(1, 40):
        frags[i] = ir.Blender(ir.BlendType.ADD, i - 1, None) if False else ir.Clamp(True, 1.0, 1.0, 1.0, i - 1)
    frags[40] = ir.Output("color", 39, None)
    text = _text_of(frags)
    assert max(len(line) for line in text.splitlines()) <= 100
    (back,) = recompile(text)
    assert same_graph(_m(frags), back)


def test_inexpressible_graphs_are_approximated_with_w620():
    frags = {1: ir.Blender(ir.BlendType.ADD, None, 2, 3), 2: ir.Color(1, 1, 1), 3: ir.View(),
             4: ir.Output("my label", 1, 5), 5: ir.Output("color", None, None),
             6: ir.Geometry("a\nb", "", "")}
    text, diags = decompile_material(_m(frags))
    assert {d.code for d in diags} == {"W620"}
    msgs = " | ".join(d.message for d in diags)
    assert "no data_a link" in msgs and "control" in msgs and "links to an output" in msgs
    assert "label" in msgs and "line break" in msgs
    (back,) = recompile(text)   # still compiles
    assert len(back.fragments) >= 5


def test_decompiled_text_is_canonical():
    frags = {1: ir.Color(0.1, 0.2, 0.3), 2: ir.Output("color", 1, None)}
    d = decompile([_m(frags), _m(frags)], title="two materials")
    assert format_source(d.text) == d.text
    assert "material m {" in d.text and "material m_2 {" in d.text


# --------------------------------------------------------------------------- random graphs


def _repair(m: ir.Material) -> ir.Material:
    """Make a random graph one the language can write: required links present,
    no link to an output, no control on non-fade blenders, labels that are
    names, strings without line breaks or other control characters."""
    frags = dict(m.fragments)
    fresh = max(frags) + 1
    outputs = {i for i, f in frags.items() if isinstance(f, ir.Output)}
    new = {}
    for i, f in frags.items():
        changes = {}
        for name in ir.link_fields(f):
            r = getattr(f, name)
            if r in outputs:
                r = None
                changes[name] = None
            required = name in ("data", "mapping", "data_a", "data_b", "alt_a", "alt_b") or (
                name == "control" and f.type == ir.BlendType.FADE)
            if isinstance(f, ir.Output):
                required = False
            if isinstance(f, ir.Blender) and name == "control" and f.type != ir.BlendType.FADE:
                changes[name] = None
                continue
            if r is None and required:
                new[fresh] = ir.Color(0.25, 0.5, 1.0)
                changes[name] = fresh
                fresh += 1
        for wf in ir.wire_fields(f):
            v = getattr(f, wf.name)
            if wf.kind == ir.NAME and spellable(v) != v:
                changes[wf.name] = spellable(v)
        if isinstance(f, ir.Output) and not (f.label.isidentifier() and f.label.isascii()):
            changes["label"] = "color"
        new[i] = dataclasses.replace(f, **changes) if changes else f
    return dataclasses.replace(m, fragments=new)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(materials(max_fragments=14).map(_repair))
@pytest.mark.slow
def test_random_graphs_round_trip(m):
    text, back = round_trip(m)
    assert same_graph(m, back), text
    assert format_source(text) == text


@settings(max_examples=60, deadline=None)
@given(materials(max_fragments=10))
@pytest.mark.slow
def test_any_graph_decompiles_to_source_that_parses(m):
    d = decompile([m])
    loaded = load_source(d.text, "<decompiled>")
    assert not [x for x in loaded.diagnostics if x.code in ("E100", "E101", "E102", "E104", "E106", "E107")]
    assert all(x.code == "W620" for x in d.diagnostics)
    if not d.diagnostics:
        assert same_graph(m, loaded.materials[0])


# --------------------------------------------------------------------------- matc import

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT.parent / "shared" / "vml"
GOLDEN = ROOT / "tests" / "golden" / "import"


from cli_support import matc  # noqa: E402 - the command's tests start here


@pytest.mark.skipif(not SAMPLES.is_dir(), reason="shared/vml samples not present")
@pytest.mark.parametrize("name", ["cylinder", "multimaterial", "sphere", "texturequad"])
def test_import_samples_match_golden(name, tmp_path):
    r = matc("import", str(SAMPLES / f"{name}.vml"), "-o", f"{name}.mat", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = (tmp_path / f"{name}.mat").read_text()
    assert got == (GOLDEN / f"{name}.mat").read_text()
    assert format_source(got) == got


@pytest.mark.skipif(not SAMPLES.is_dir(), reason="shared/vml samples not present")
def test_imported_texture_bakes_with_its_bitmap(tmp_path):
    r = matc("import", str(SAMPLES / "texturequad.vml"), "-o", "tq.mat", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "tq.n4.exr").exists()
    r = matc("bake", "tq.mat", "--bitmap", "4=tq.n4.exr", "--size", "8", "-o", "tq.exr", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import numpy as np
    import OpenImageIO as oiio
    img = oiio.ImageInput.open(str(tmp_path / "tq.exr"))
    px = np.asarray(img.read_image("float")).reshape(8, 8, -1)
    img.close()
    # The bitmap's four quadrants are red, green, blue and grey-ish: the bake shows them.
    colours = {tuple(int(c > 0.5) for c in px[y, x, :3]) for y in (1, 6) for x in (1, 6)}
    assert {(1, 0, 0), (0, 1, 0), (0, 0, 1)} <= colours


def test_import_bytes_and_json_give_the_compiled_graph(tmp_path):
    src = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
    if not src.exists():
        pytest.skip("stdlib not present")
    compiled = load_source(src.read_text(), str(src)).materials
    for target, ext in (("bytes", "bin"), ("json", "json")):
        out = tmp_path / f"m.{ext}"
        r = matc("compile", "-O0", "-t", target, str(src), "-o", str(out))
        assert r.returncode == 0, r.stderr
        r = matc("import", str(out), "-o", str(tmp_path / f"back_{ext}.mat"))
        assert r.returncode == 0, r.stderr
        (back,) = load_source((tmp_path / f"back_{ext}.mat").read_text(), "b.mat").materials
        assert same_graph(compiled[0], back)


def test_import_messy_vml_still_writes_and_exits_1(tmp_path):
    p = tmp_path / "m.vml"
    p.write_text('<vml><node-material id="n1" name="x y"><fragments>'
                 '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>'
                 '<fragment-blender id="f1"><type>VN_M_BLEND_ADD</type><data_a>f2</data_a><data_b>f5</data_b>'
                 '</fragment-blender><fragment-color id="f2"><color>1 0 zero</color></fragment-color>'
                 '</fragments></node-material></vml>')
    r = matc("import", str(p), "-o", str(tmp_path / "m.mat"))
    assert r.returncode == 1
    text = (tmp_path / "m.mat").read_text()
    assert "material x_y {" in text and "W606" in text and "E601" in text    # problems listed above it
    assert b"W620" in r.stderr and b"Traceback" not in r.stderr
    assert load_source(text, "m.mat").diagnostics == []


def test_import_of_nothing_is_an_error(tmp_path):
    p = tmp_path / "e.vml"
    p.write_text("<vml/>")
    r = matc("import", str(p))
    assert r.returncode == 2 and b"no material" in r.stderr
    r = matc("import", str(tmp_path / "missing.vml"))
    assert r.returncode == 2


# --------------------------------------------------------------------------- names the language cannot spell, through matc import

#: C0 but newline, DEL and C1: what an imported .mat must never hold raw
RAW_CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")
BIDI = re.compile("[\u202a-\u202e\u2066-\u2069]")


def _xml_text(s: str) -> str:
    """``s`` as XML character references (which keep tabs and newlines that
    raw text in an attribute would not)."""
    return "".join(c if c.isascii() and c.isalnum() else f"&#{ord(c)};" for c in s)


def _named_vml(name: str, material: str | None = None) -> str:
    """One material, a bitmap and a texture, with ``name`` as every name and
    string (``material``, when given, as the material's)."""
    x = _xml_text(name)
    return ('<?xml version="1.0"?>\n<vml version="1.0">\n'
            f'<node-material id="n3" name="{_xml_text(material or name)}">\n <fragments>\n'
            f'  <fragment-output id="f0"><label>{x}</label><front>f1</front></fragment-output>\n'
            '  <fragment-blender id="f1"><type>VN_M_BLEND_ADD</type><data_a>f2</data_a><data_b>f4</data_b>'
            '</fragment-blender>\n'
            f'  <fragment-geometry id="f2"><layer_r>{x}</layer_r><layer_g>a{x}</layer_g><layer_b></layer_b>'
            '</fragment-geometry>\n'
            f'  <fragment-texture id="f4"><bitmap>n5</bitmap><mapping>f5</mapping><layer_r>{x}</layer_r>'
            '</fragment-texture>\n'
            f'  <fragment-animation id="f5"><label>{x}</label></fragment-animation>\n'
            ' </fragments>\n</node-material>\n'
            f'<node-bitmap id="n5" name="{x}"><dimensions>8 8 1</dimensions><layers>'
            f'<layer-uint8 name="{x}"><tiles><tile tile_x="0" tile_y="0" tile_z="0">{" 7" * 64}</tile></tiles>'
            '</layer-uint8></layers></node-bitmap>\n</vml>\n')


def _named_json(name: str) -> str:
    frags = [{"id": 1, "fragment": "geometry", "layer_r": name, "layer_g": "", "layer_b": "", "name": name},
             {"id": 2, "fragment": "animation", "label": name},
             {"id": 3, "fragment": "blender", "type": "add", "data_a": 1, "data_b": 2, "control": None},
             {"id": 4, "fragment": "output", "label": name, "front": 3, "back": None}]
    return json.dumps({"format": "matc-graph", "version": 1, "materials": [{"name": name, "fragments": frags}]})


def import_and_compile(tmp_path, kind: str, text: str):
    """matc import, then matc compile of what it wrote: both keep every
    promise, and the .mat holds no raw control or bidi character."""
    src, out = tmp_path / f"in.{kind}", tmp_path / "out.mat"
    src.write_text(text, encoding="utf-8")
    out.unlink(missing_ok=True)
    run = rs.run_inprocess(["import", str(src), "-o", str(out), "--no-bitmaps"])
    rs.assert_kept(run, len(text))
    if run.status == 1:     # the graph read has errors (a NUL in a name: E200): lint says so too
        assert rs.run_inprocess(["lint", str(src)]).status == 1, run.text
    else:
        assert run.status == 0, run.text
    assert "E901" not in run.text, run.text            # it compiles back to the same graph, or says W620
    mat = out.read_text(encoding="utf-8")
    assert not RAW_CONTROL.search(mat) and not BIDI.search(mat), repr(mat)
    assert all(line.startswith("#") or not line.lstrip().startswith("#") for line in mat.split("\n"))
    back = rs.run_inprocess(["compile", str(out), "--target", "json", "-o", str(tmp_path / "back.json")])
    assert back.status == 0, back.text
    return run, mat


#: every character an XML 1.0 document can carry (as a character reference)
XML_CHARS = st.characters(blacklist_categories=("Cs",)).filter(
    lambda c: c in "\t\n\r" or 0x20 <= ord(c) <= 0xD7FF or 0xE000 <= ord(c) <= 0xFFFD or ord(c) >= 0x10000)
#: and with every C0 control: what JSON can carry
JSON_CHARS = st.characters(blacklist_categories=("Cs",))
#: (names are at most 15 bytes of UTF-8: what the protocol carries)
HOSTILE = ["a\nb", 'a"b', "a\\b", "\\", '"', "\u0085x", "x\u202ey", "\t", "\r\n", "\u2028", "é名", "\U0001f600",
           "\x1b]0;t\x07", "a\x00b", "\ufeff", '\\"\n}\n#']


@pytest.mark.parametrize("name", HOSTILE, ids=ascii)
@pytest.mark.parametrize("kind", ["vml", "json"])
def test_import_of_hostile_names_writes_a_mat_that_compiles(tmp_path, kind, name):
    if kind == "vml" and any(not (c in "\t\n\r" or ord(c) >= 0x20) for c in name):
        pytest.skip("XML 1.0 cannot carry C0 controls")
    run, mat = import_and_compile(tmp_path, kind, (_named_vml if kind == "vml" else _named_json)(name))
    if not (name.isascii() and name.isidentifier()):
        assert "W620" in run.text


def test_a_material_name_cannot_inject_source_through_the_header(tmp_path):
    evil = '"\n}\nmaterial injected {\n  output color(front: 1)\n}\n# '
    run, mat = import_and_compile(tmp_path, "vml", _named_vml("m", material=evil))
    assert len([line for line in mat.split("\n") if line.startswith("material ")]) == 1, mat
    assert "material injected {" not in mat.split("\n"), mat
    assert "W620" in run.text


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
# the names are read with white space around them stripped (W602), so a layer written "a" + name keeps the
# name's leading white space: that layer, not the stripped name, is the one the wire's 15 bytes bound
@given(name=st.text(XML_CHARS, min_size=1, max_size=12).filter(lambda s: len(("a" + s).strip().encode()) <= 15))
@pytest.mark.slow
def test_import_of_any_vml_name_compiles_back_or_says_w620(tmp_path, name):
    import_and_compile(tmp_path, "vml", _named_vml(name))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(name=st.text(JSON_CHARS, min_size=1, max_size=12).filter(lambda s: len(s.encode()) <= 15))
def test_import_of_any_json_name_compiles_back_or_says_w620(tmp_path, name):
    import_and_compile(tmp_path, "json", _named_json(name))


def test_a_label_made_a_name_stays_within_the_wires_length(tmp_path):
    """Found by the test above: a label of twelve digits is written out_ and
    its digits, 16 bytes, which E202 refuses; the name is cut to 15."""
    run, mat = import_and_compile(tmp_path, "json", _named_json("000000000000"))
    assert "output out_00000000000(" in mat and "W620" in run.text


def test_diagnostics_in_import_headers_are_single_line_comments(tmp_path):
    """A VML diagnostic quotes the file's text (here a <filtered> that is not a
    boolean); in the .mat header it stays one comment line."""
    evil = "x\n}\nmaterial injected {\n  output color(front: 1)\n}\n#"
    text = _named_vml("m").replace("</fragment-texture>", f"<filtered>{_xml_text(evil)}</filtered></fragment-texture>")
    (tmp_path / "in.vml").write_text(text)
    run = rs.run_guarded(cwd=tmp_path, argv=["import", "in.vml", "-o", "out.mat", "--no-bitmaps"])
    rs.assert_kept(run, len(text))
    assert run.status == 1 and "E601" in run.text, run.text       # the input's error, written anyway
    mat = (tmp_path / "out.mat").read_text()
    assert "E601" in mat and [line for line in mat.split("\n") if line.startswith("material")] == ["material m {"]
    assert not RAW_CONTROL.search(mat)
    assert rs.run_guarded(cwd=tmp_path, argv=["compile", "out.mat", "-t", "json", "-o", "back.json"]).status == 0
