"""Reading VML: the samples, messy files, and never crashing."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from cli_support import matc
from hypothesis import HealthCheck, given, settings, strategies as st

from matc.ir import fragments as ir
from matc.compiler import lint_paths
from matc.backends.decompile import decompile
from matc.ir.graph import same_graph
from matc.frontend.loader import load_source
from matc.readers.vml import load_vml, load_vml_scene, read_real

SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "vml"
SAMPLE_FILES = sorted(SAMPLES.glob("*.vml")) if SAMPLES.is_dir() else []


def load(text: str | bytes, name="t.vml"):
    data = text.encode("utf-8") if isinstance(text, str) else text
    return load_vml_scene(data, name)


def mat(body: str, extra: str = "", name="m") -> str:
    return (f'<?xml version="1.0"?>\n<vml version="1.0">\n{extra}'
            f'<node-material id="n3" name="{name}">\n<fragments>\n{body}</fragments>\n</node-material>\n</vml>\n')


# --------------------------------------------------------------------------- the samples


@pytest.mark.skipif(not SAMPLE_FILES, reason="shared/vml samples not present")
@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.name)
def test_samples_read_cleanly_and_round_trip(path):
    res = load_vml_scene(path.read_bytes(), str(path))
    assert res.diagnostics == []
    assert res.materials
    d = decompile(res.materials)
    assert d.diagnostics == []
    back = load_source(d.text, "x.mat")
    assert back.diagnostics == []
    for a, b in zip(res.materials, back.materials):
        assert same_graph(a, b), d.text


@pytest.mark.skipif(not SAMPLE_FILES, reason="shared/vml samples not present")
def test_sphere_latin1_and_spans_point_at_xml_lines():
    path = SAMPLES / "sphere.vml"
    res = load_vml_scene(path.read_bytes(), "sphere.vml")
    (m,) = res.materials
    assert m.name == "sphere-mat"
    blender = m.fragments[1]
    assert isinstance(blender, ir.Blender) and blender.type == ir.BlendType.MULTIPLY
    assert (blender.data_a, blender.data_b) == (2, 3)
    assert blender.span.line == 77
    assert m.fragments[3].type == ir.LightType.DIRECT_AND_AMBIENT


@pytest.mark.skipif(not SAMPLE_FILES, reason="shared/vml samples not present")
def test_texturequad_keeps_the_bitmap():
    res = load_vml_scene((SAMPLES / "texturequad.vml").read_bytes(), "tq.vml")
    tex = res.materials[0].fragments[1]
    assert isinstance(tex, ir.Texture) and tex.bitmap == 4 and tex.mapping == 2
    bm = res.bitmaps[4]
    assert (bm.width, bm.height, bm.depth) == (8, 8, 1)
    assert list(bm.layers) == ["color_r", "color_g", "color_b"]
    r = bm.layers["color_r"]
    assert r.type == "uint8" and r.values[:5] == (255.0, 255.0, 255.0, 224.0, 0.0)
    assert r.normalised()[3] == 224 / 255
    assert bm.layers["color_b"].values[8 * 5 + 4] == 32.0      # row 5, column 4
    arr = bm.as_array("color_g")
    assert arr.shape == (1, 8, 8) and arr[0, 0, 4] == 1.0


def test_latin1_without_declaration_is_read_with_a_warning(codes):
    res = load(mat('<fragment-output id="f0"><label>color</label></fragment-output>\n',
                   name="caf\xe9").encode("latin-1"))
    assert sorted(codes(res)) == ["W609"]
    assert res.materials[0].name == "café"


def test_latin1_declared_reads_silently():
    text = mat('<fragment-output id="f0"><label>color</label></fragment-output>\n', name="caf\xe9")
    data = text.replace('version="1.0"?>', 'version="1.0" encoding="latin1"?>', 1).encode("latin-1")
    res = load(data)
    assert res.diagnostics == [] and res.materials[0].name == "café"


# --------------------------------------------------------------------------- messy VML

MESSY = """<?xml version="1.0"?>
<vml version="1.0">
<node-object id="n1" name="thing">
 <links>
  <link node="n2" label="geometry" target="0"/>
  <link node="n3" label="material" target="0"/>
 </links>
</node-object>
<node-geometry id="n2" name="geo">
 <layers>
  <layer-vertex-xyz name="vertex"><v>0 0 0 0</v></layer-vertex-xyz>
  <layer-polygon-corner-real name="map_u"><p>0 1 1 0</p></layer-polygon-corner-real>
  <layer-polygon-corner-real name="map_v"><p>0 0 1 1</p></layer-polygon-corner-real>
 </layers>
</node-geometry>
<node-material id="n3" name="messy">
 <fragments>
  <fragment-output id="f0">
   <label>color</label>
   <front>f1</front>
  </fragment-output>
  <fragment-blender id="f1">
   <type>VN_M_BLEND_ADD</type>
   <data_a>f2</data_a>
   <data_b>f9</data_b>
  </fragment-blender>
  <fragment-color id="f2">
   <color>0.25 0.5 1e0</color>
  </fragment-color>
  <fragment-color id="f2">
   <color>1.0f 1,5 .5</color>
  </fragment-color>
  <fragment-light id="f4">
   <type>VN_M_LIGHT_BACK</type>
  </fragment-light>
  <fragment-geometry id="f5">
   <layer_r>map_uu</layer_r>
   <layer_g> map_v</layer_g>
   <layer_b></layer_b>
  </fragment-geometry>
  <fragment-sparkle id="f6"/>
  <fragment-color id="f7">
   <colour>1 1 1</colour>
  </fragment-color>
  <fragment-reflection id="f8">
   <normal_falloff>abc</normal_falloff>
  </fragment-reflection>
  <fragment-blender id="f10">
   <type>VN_M_BLEND_DOT</type>
   <data_a>f2</data_a>
   <data_b>f2</data_b>
  </fragment-blender>
  <fragment-transparency id="f11">
   <normal_falloff>1.#INF</normal_falloff>
   <refraction_index>0x1.8p0</refraction_index>
  </fragment-transparency>
  <fragment-color>
   <color>0 0 0</color>
  </fragment-color>
 </fragments>
</node-material>
<node-weird id="n7"/>
</vml>
"""


def test_messy_vml_every_problem_has_a_diagnostic_and_the_rest_converts():
    res = load(MESSY, "messy.vml")
    by_code: dict = {}
    for d in res.diagnostics:
        by_code.setdefault(d.code, []).append(d)
    msgs = "\n".join(f"{d.code} {d.span.line}: {d.message}" for d in res.diagnostics)
    # dangling link f9, read as none
    assert any("f9" in d.message and d.span.line == 25 for d in by_code["W606"]), msgs
    # duplicate f2: the later one wins
    assert any("f2" in d.message for d in by_code["W607"]), msgs
    (m,) = res.materials
    assert m.fragments[2].rgb == (1.0, 1.5, 0.5)
    assert m.fragments[1].data_b is None
    # odd numbers were flagged (in the replaced fragment) and the light's published name
    assert any("float suffix" in d.message for d in by_code["W602"]), msgs
    assert any("published text" in d.message for d in by_code["W602"]), msgs
    assert m.fragments[4].type == ir.LightType.BACK_DIRECT
    # missing normal_falloff -> default, with a warning
    assert any("normal_falloff" in d.message for d in by_code["W605"]), msgs
    assert m.fragments[4].normal_falloff == 0.0
    # layer typo checked against the geometry the object links, with a hint
    typo = [d for d in by_code["W610"] if "map_uu" in d.message]
    assert typo and "did you mean 'map_u'" in typo[0].message and typo[0].span.line == 37, msgs
    assert m.fragments[5].layer_g == "map_v"                    # spaces stripped (W602)
    # unknown elements: fragment type, field, node
    assert {"fragment-sparkle", "colour", "node-weird"} <= {
        w for d in by_code["W604"] for w in ("fragment-sparkle", "colour", "node-weird") if w in d.message}, msgs
    assert "did you mean 'color'" in next(d.message for d in by_code["W604"] if "colour" in d.message)
    # a number that is no number, an enum the protocol lacks, a fragment without id
    assert any("'abc' is not a number" in d.message for d in by_code["E601"]), msgs
    assert any("VN_M_BLEND_DOT" in d.message for d in by_code["E603"]), msgs
    assert "E608" in by_code
    # MSVC infinity and a C99 hex float were read
    assert m.fragments[11].normal_falloff == math.inf and m.fragments[11].refraction_index == 1.5
    # every diagnostic has a real XML line
    assert all(d.span is not None and 1 <= d.span.line <= MESSY.count("\n") for d in res.diagnostics)


def test_lint_on_vml_reports_graph_problems_at_xml_lines(tmp_path):
    p = tmp_path / "messy.vml"
    p.write_text(MESSY)
    diags = lint_paths([str(p)])
    got = {(d.code, d.span.line) for d in diags if d.span}
    assert ("W606", 25) in got
    assert any(c == "E210" and line == 22 for c, line in got)          # the blender lost its B input
    assert all(d.span.file == str(p) for d in diags if d.span)


def test_dead_fragments_are_reported_by_lint_at_their_element(tmp_path):
    p = tmp_path / "dead.vml"
    p.write_text(mat('<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
                     '<fragment-color id="f1"><color>1 0 0</color></fragment-color>\n'
                     '<fragment-view id="f2"/>\n'))
    diags = lint_paths([str(p)])
    assert [(d.code, d.span.line) for d in diags if d.code == "W400"] == [("W400", 7)]


def test_enum_spellings(codes):
    body = "".join(f'<fragment-blender id="f{i}"><type>{t}</type><data_a>f9</data_a></fragment-blender>\n'
                   for i, t in enumerate(["VN_M_BLEND_MULTIPLY", "M_BLEND_SUBTRACT", "divide", "1"], 1))
    res = load(mat(body + '<fragment-color id="f9"><color>0 0 0</color></fragment-color>'))
    assert sorted(codes(res)) == []
    types = [res.materials[0].fragments[i].type for i in (1, 2, 3, 4)]
    assert types == [ir.BlendType.MULTIPLY, ir.BlendType.SUBTRACT, ir.BlendType.DIVIDE, ir.BlendType.ADD]


def test_ramp_matrix_clamp_volume_and_split_channels(codes):
    body = """<fragment-ramp id="f1"><type>VN_M_RAMP_SMOOTH</type><channel>VN_M_RAMP_GREEN</channel>
<mapping>f2</mapping><ramp><ramppoint pos="0">0 0 0</ramppoint><ramppoint pos="1.0">1 0.5 0.25</ramppoint></ramp>
</fragment-ramp>
<fragment-view id="f2"/>
<fragment-matrix id="f3"><data>f1</data><matrix>1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 2</matrix></fragment-matrix>
<fragment-clamp id="f4"><min>false</min><red>0.5</red><green>0.25</green><blue>0</blue><data>f3</data></fragment-clamp>
<fragment-volume id="f5"><diffusion>0.5</diffusion><color>0.1 0.2 0.3</color></fragment-volume>
<fragment-texture id="f6"><bitmap>n40</bitmap><layer_r>color_r</layer_r><layer_g>color_g</layer_g>
<layer_b>color_b</layer_b><filtered>0</filtered><mapping>f2</mapping></fragment-texture>
"""
    res = load(mat(body))
    assert sorted(codes(res)) == ["W611"]                        # n40 is not in the file
    fr = res.materials[0].fragments
    assert fr[1].type == ir.RampType.SMOOTH and fr[1].channel == ir.RampChannel.GREEN
    assert fr[1].points[1] == ir.RampPoint(1.0, 1.0, 0.5, 0.25)
    assert fr[3].matrix[-1] == 2.0 and fr[3].data == 1
    assert (fr[4].min, fr[4].limit, fr[4].data) == (False, (0.5, 0.25, 0.0), 3)
    assert (fr[5].diffusion, fr[5].col_g) == (0.5, 0.2)
    assert fr[6].bitmap == 40 and fr[6].filtered is False


def test_wrong_vector_lengths_and_bad_ids(codes):
    body = ('<fragment-color id="f1"><color>1 2</color></fragment-color>\n'
            '<fragment-matrix id="f2"><matrix>1 2 3</matrix></fragment-matrix>\n'
            '<fragment-view id="zz"/>\n<fragment-view id="f70000"/>\n')
    res = load(mat(body))
    assert sorted(codes(res)).count("E601") == 2 and sorted(codes(res)).count("E608") == 2
    fr = res.materials[0].fragments
    assert fr[1].rgb == (0.0, 0.0, 0.0) and fr[2].matrix == ir.IDENTITY16


def test_truncated_xml_keeps_the_complete_materials(codes):
    two = (mat('<fragment-output id="f0"><label>color</label></fragment-output>\n', name="first")
           .replace("</vml>\n", "") + '<node-material id="n4" name="second"><fragments><fragment-view id="f1"/>')
    res = load(two)
    assert "E600" in sorted(codes(res))
    assert [m.name for m in res.materials] == ["first"]
    e600 = next(d for d in res.diagnostics if d.code == "E600")
    assert e600.notes and "n4" in e600.notes[0].message


@pytest.mark.parametrize("data", [b"", b"not xml at all", b"<", b"\xff\xfe\x00<", b"<vml>",
                                  b"<other/>", b'<?xml version="1.0" encoding="klingon"?><vml/>',
                                  b"<vml><node-material><fragments><fragment-color id='f1'>"
                                  b"<color>nan inf -inf</color></fragment-color></fragments>"
                                  b"</node-material></vml>"])
def test_garbage_never_raises(data):
    res = load_vml(data, "g.vml")
    assert all(d.code in ("E600", "W604", "W612", "W609", "E601", "E608", "W605") for d in res.diagnostics)


@pytest.mark.parametrize("text,value,odd", [
    ("1", 1.0, False), (".5", 0.5, False), ("1e0", 1.0, False), ("-0.0", -0.0, False),
    ("1.0f", 1.0, True), ("1,5", 1.5, True), ("0x10", 16.0, True), ("0x1p-1", 0.5, True),
    ("1.#INF", math.inf, True), ("-1.#INF", -math.inf, True), ("NaN", math.nan, False),
    ("1_000", None, True), ("", None, True), ("1.2.3", None, True)])
def test_read_real(text, value, odd):
    v, how = read_real(text)
    if value is None:
        assert v is None and how
    elif value != value:
        assert v != v
    else:
        assert v == value and math.copysign(1, v) == math.copysign(1, value) and bool(how) == odd


# --------------------------------------------------------------------------- fuzzing


def _mutate(data: bytes, draws) -> bytes:
    b = bytearray(data)
    for kind, pos, val in draws:
        if not b:
            break
        p = pos % len(b)
        if kind == 0:
            b[p] = val
        elif kind == 1:
            del b[p:p + val % 16]
        else:
            b[p:p] = bytes([val]) * (1 + val % 4)
    return bytes(b)


_SEED_DOCS = [p.read_bytes() for p in SAMPLE_FILES] + [MESSY.encode()]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(_SEED_DOCS),
       st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10 ** 6), st.integers(0, 255)), max_size=8))
def test_mutated_vml_never_raises_and_what_it_reads_decompiles(doc, draws):
    res = load_vml_scene(_mutate(doc, draws), "fuzz.vml")
    for d in res.diagnostics:
        assert d.span is None or d.span.line >= 1
    out = decompile(res.materials)
    assert load_source(out.text, "x.mat").materials is not None


def test_cli_lint_and_compile_accept_vml(tmp_path):
    if not SAMPLE_FILES:
        pytest.skip("no samples")
    r = matc("compile", "-t", "json", SAMPLES / "sphere.vml", text=True)
    assert r.returncode == 0, r.stderr
    assert "sphere-mat" in r.stdout
    p = tmp_path / "messy.vml"
    p.write_text(MESSY)
    r = matc("lint", p, text=True)
    assert r.returncode == 1
    assert f"{p}:25:" in r.stdout and "Traceback" not in r.stdout + r.stderr


def test_fields_without_an_ir_default_get_the_language_default(codes):
    res = load(mat('<fragment-light id="f1"/>\n<fragment-color id="f2"/>\n'))
    fr = res.materials[0].fragments
    assert fr[1].type == ir.LightType.DIRECT_AND_AMBIENT and fr[2].rgb == (0.0, 0.0, 0.0)
    assert sorted(codes(res)) == ["W605", "W605", "W605"]


# --------------------------------------------------------------------------- matc import checks the graph

_OUT = '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
#: code -> a material body whose graph (not its XML) is wrong on line 6
GRAPH_ERRORS = {
    "E202": _OUT + '<fragment-geometry id="f1"><layer_r>abcdefghijklmnop</layer_r></fragment-geometry>\n',
    "E203": _OUT + ('<fragment-ramp id="f1"><mapping>f2</mapping><ramp><ramppoint pos="1">0 0 0</ramppoint>'
                    '<ramppoint pos="0.5">1 1 1</ramppoint></ramp></fragment-ramp>\n<fragment-view id="f2"/>\n'),
    "E208": _OUT + '<fragment-light id="f1"><normal_falloff>1.5</normal_falloff></fragment-light>\n',
}


@pytest.mark.parametrize("code", list(GRAPH_ERRORS))
def test_import_reports_what_lint_finds_in_the_graph_and_exits_1(tmp_path, code):
    src, out = tmp_path / "in.vml", tmp_path / "out.mat"
    src.write_text(mat(GRAPH_ERRORS[code]))
    lint = matc("lint", src, text=True)
    assert lint.returncode == 1 and "in.vml:6:1: error" in lint.stdout and f"[{code}]" in lint.stdout
    r = matc("import", src, "-o", out, text=True)
    assert r.returncode == 1, r.stderr
    assert "in.vml:6:1: error" in r.stderr and f"[{code}]" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    text = out.read_text()               # what could be read is written, whole (matc-import(1))
    assert text.startswith("# Imported from in.vml") and f"# 6: {code} " in text and text.endswith("}\n")
