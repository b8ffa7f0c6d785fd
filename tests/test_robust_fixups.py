"""Regression tests for the last failure classes of issue 8: scene files
(deep nesting, lone surrogates, numbers out of range, huge alternative
chains), huge number literals in every report format, names the language
cannot spell through ``matc import``, and control characters in every JSON
and GLSL matc writes.

Runs are guarded (robust_support.run_guarded): a hang or a runaway allocation fails one
test, and every run must keep the promises of robust_support.problems."""
import json
import os
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robust_support as rs
from matc.limits import MAX_JSON_DEPTH

POSIX = pytest.mark.skipif(not hasattr(os, "fork"), reason="runs are forked")
pytestmark = POSIX

LOCATED = re.compile(r"^(?P<file>[^\n:]+):(?P<line>\d+):(?P<col>\d+): error: (?P<msg>[^\n]*)\[(?P<code>E\d+)\]$",
                     re.M)


def guarded(tmp_path, argv, timeout=rs.HANG_SECONDS):
    return rs.run_guarded(argv, timeout=timeout, cwd=tmp_path)


def assert_kept(run, input_bytes=0, stdout_is_text=True):
    why = f"{run.argv}: status {run.status}\n{run.err[:1500].decode('utf-8', 'replace')}"
    lint_text = run.argv[:1] == ["lint"] and "--format" not in run.argv
    found = rs.problems(run, input_bytes, check_stdout_controls=stdout_is_text, diagnostics_on_stdout=lint_text)
    assert not found, f"{found}\n{why}"


def located(run, code):
    return [m for m in LOCATED.finditer(run.text) if m["code"] == code]


# =========================================================================== 1. scene files

SCENE_MAT = '''material m {
  g = geometry("map_u", "map_v")
  t = texture(4, g)
  a = alternative(t, rgb(1, 0, 0))
  output color(front: a * light(), back: g)
}
'''

#: every command that takes --scene, with the arguments that make it quick (a
#: PNG: an EXR written in a child forked from pytest after a test wrote one
#: in-process waits for OpenEXR's thread pool, whose threads the child lacks)
SCENE_COMMANDS = {
    "lint": ["lint", "m.mat"],
    "compile": ["compile", "m.mat", "--target", "json", "-o", "out.json"],
    "bake": ["bake", "m.mat", "-o", "out.png", "--size", "2", "-q"],
    "preview": ["preview", "m.mat", "-o", "out.png", "--size", "4", "--samples", "1"],
    "bench": ["bench", "m.mat", "--sizes", "4", "--samples", "1"],
}


def scene_run(tmp_path, command, scene_text: str | bytes, timeout=rs.HANG_SECONDS):
    (tmp_path / "m.mat").write_text(SCENE_MAT)
    data = scene_text.encode() if isinstance(scene_text, str) else scene_text
    (tmp_path / "s.json").write_bytes(data)
    run = guarded(tmp_path, SCENE_COMMANDS[command] + ["--scene", "s.json"], timeout)
    assert_kept(run, len(data))
    return run


def where(text: str, marker: str) -> tuple[int, int]:
    """(line, col) of the first ``marker`` in ``text``."""
    at = text.index(marker)
    return text.count("\n", 0, at) + 1, at - (text.rfind("\n", 0, at) + 1) + 1


def assert_e702_at(run, line: int, col: int, words: str = ""):
    """E702, exit status 2, at s.json:LINE:COL."""
    hits = located(run, "E702")
    assert run.status == 2 and hits, run.text
    assert (hits[0]["file"], int(hits[0]["line"]), int(hits[0]["col"])) == ("s.json", line, col), run.text
    assert words in hits[0]["msg"], run.text


@pytest.mark.parametrize("command", list(SCENE_COMMANDS))
@pytest.mark.parametrize("opening", ["[", '{"a":'])
def test_a_scene_nested_100000_deep_is_e702_at_the_first_bracket_too_deep(tmp_path, command, opening):
    closing = "]" if opening == "[" else "}"
    text = opening * 100_000 + "1" + closing * 100_000
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, 1, MAX_JSON_DEPTH * len(opening) + 1, f"nested deeper than {MAX_JSON_DEPTH} levels")
    assert not list(tmp_path.glob("out.*"))


def test_nesting_up_to_the_limit_is_read_and_refused_for_what_it_is(tmp_path):
    # the whole file an array 64 deep: shallow enough to read, but not a scene
    run = scene_run(tmp_path, "lint", "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH)
    assert_e702_at(run, 1, 1, "the scene must be an object")


@pytest.mark.parametrize("command", ["lint", "compile", "bake"])
@pytest.mark.parametrize("text, marker", [
    ('{"layers": ["map_u", "a\\ud800"]}', '"a'),
    ('{\n "bitmaps": {"4": "\\udfff.png"}}', '"\\udfff'),
    ('{"alternatives": {"\\ud800": "a"}}', '"a"'),
    ('{"outputs": {"color\\udc00": ["front"]}}', '["front"]'),
])
def test_a_lone_surrogate_in_a_scene_is_e702_at_the_string(tmp_path, command, text, marker):
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, *where(text, marker), "lone surrogate")


def test_a_surrogate_pair_is_one_character_and_fine(tmp_path):
    run = scene_run(tmp_path, "lint", '{"layers": ["map_u", "map_v", "\\ud83d\\ude00"]}')
    assert run.status == 0, run.text


BIG = "9" * 400

#: (scene text, where the offending value starts, words of the message)
OUT_OF_RANGE = [
    ('{"time": 1e999}', "1e999", "time must be a finite number"),
    ('{"time": -%s}' % BIG, "-9", "time must be a finite number"),
    ('{"lights": [{"direction": [1e999, 0, 1]}]}', "1e999", "lights[0].direction[0]"),
    ('{"lights": [{"direction": [0, 0, 0]}]}', "[0", "no direction"),
    ('{"lights": [{"type": "point", "position": [0, %s, 0]}]}' % BIG, "9", "lights[0].position[1]"),
    ('{"lights": [{"color": [1, 1, -1e400]}]}', "-1e400", "lights[0].color[2]"),
    ('{"lights": [{"color": 1e999}]}', "1e999", "lights[0].color"),
    ('{"environment": {"color": 1e999}}', "1e999", "environment.color"),
    ('{"environment": {"type": "sky", "zenith": [0, 1e999, 0]}}', "1e999", "environment.zenith[1]"),
    ('{"environment": {"type": "sky", "ground": %s}}' % BIG, "9", "environment.ground"),
    ('{"normal": [0, 0, 1e999]}', "1e999", "normal[2]"),
    ('{"view": [0, 0, 0]}', "[", "no direction"),
    ('{"up": [1e999, 1, 0]}', "1e999", "up[0]"),
    ('{"animations": {"pulse": [0, 1e999, 0]}}', "1e999", "animations.pulse[1]"),
    ('{"bitmaps": [-1]}', "-1", "not a node id"),
    ('{"bitmaps": [4294967295]}', "4294967295", "not a node id"),
    ('{"bitmaps": [1e300]}', "1e300", "not a node id"),
    ('{"bitmaps": [true]}', "true", "not a node id"),
    ('{"bitmaps": {"99999999999": "x.png"}}', '"x.png"', "not a node id"),
    ('{"time": NaN}', "NaN", "NaN is not JSON"),
    ('{"time": -Infinity}', "-Infinity", "Infinity is not JSON"),
    ('{"version": true}', "true", "version"),
    ('{"time": [%s]}' % ", ".join(["0"] * 50_000), "[", "time must be a number, not an array"),
]


@pytest.mark.parametrize("text, marker, words", OUT_OF_RANGE, ids=[c[2] for c in OUT_OF_RANGE])
def test_scene_numbers_out_of_range_are_e702_at_the_value(tmp_path, text, marker, words):
    run = scene_run(tmp_path, "lint", text)
    assert_e702_at(run, *where(text, marker), words)


@pytest.mark.parametrize("command", ["compile", "bake", "preview", "bench"])
def test_every_command_checks_scene_numbers(tmp_path, command):
    text = '{\n  "time": 1,\n  "lights": [{"direction": [0, 1e999, 1]}]\n}'
    run = scene_run(tmp_path, command, text)
    assert_e702_at(run, *where(text, "1e999"), "lights[0].direction[1] must be a finite number")
    assert not list(tmp_path.glob("out.*"))


def test_a_layers_numbers_may_be_anything_even_beyond_a_double(tmp_path):
    run = scene_run(tmp_path, "bake", '{"layers": {"map_u": 1e999, "map_v": -%s}, "alternative": "b"}' % BIG)
    assert run.status == 0, run.text


def test_a_scene_that_is_not_utf8_is_e702_at_the_byte(tmp_path):
    run = scene_run(tmp_path, "lint", b'{\n  "layers": ["a\xffb"]}')
    assert_e702_at(run, *where('{\n  "layers": ["a?b"]}', "?"), "not UTF-8")


def test_a_scene_with_a_byte_order_mark_is_read(tmp_path):
    run = scene_run(tmp_path, "lint", b'\xef\xbb\xbf{"time": 1e999}')
    assert_e702_at(run, *where('{"time": 1e999}', "1e999"), "time")


def _alternative_chain(n: int) -> str:
    """A matc JSON material of ``n`` alternatives, each taking the one before
    as its path A: the worst case of choosing paths "auto"."""
    frags = [{"id": 1, "fragment": "geometry", "layer_r": "map_u", "layer_g": "map_v", "layer_b": ""},
             {"id": 2, "fragment": "color", "red": 1, "green": 0, "blue": 0}]
    frags += [{"id": i, "fragment": "alternative", "alt_a": i - 1 if i > 3 else 1, "alt_b": 2}
              for i in range(3, n + 3)]
    frags.append({"id": n + 3, "fragment": "output", "label": "color", "front": n + 2, "back": None})
    return json.dumps({"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": frags}]})


@pytest.mark.parametrize("scene", [
    {"layers": ["map_u"]},                                              # auto: every path checked
    {"layers": ["map_u", "map_v"], "alternatives": {str(i): "a" for i in range(100_000)}},
])
@pytest.mark.slow
def test_a_chain_of_30000_alternatives_under_a_scene_does_not_hang(tmp_path, scene):
    """Choosing a path once walked what the path reads per alternative, and
    following chains of choices walked each chain per alternative: both
    quadratic (10,000 took a minute)."""
    (tmp_path / "m.json").write_text(_alternative_chain(30_000))
    (tmp_path / "s.json").write_text(json.dumps(scene))
    run = guarded(tmp_path, ["compile", "m.json", "--target", "json", "-o", "out.json", "--scene", "s.json"], 60)
    assert_kept(run, 4 << 20)
    assert run.status in (0, 1), run.text
    assert "takes path" in run.text and "more N704 diagnostics" in run.text


# =========================================================================== 2. huge number literals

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
    run = guarded(tmp_path, argv[:1] + [f"in.{kind}"] + argv[1:])
    assert_kept(run, len(text), stdout_is_text=argv[0] != "compile")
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
        assert located(run, "E102") or located(run, "E107") or located(run, "E503") or located(run, "E601"), run.text


# =========================================================================== 3. names through matc import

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
    assert_kept(run, len(text))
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
@given(name=st.text(XML_CHARS, min_size=1, max_size=12).filter(lambda s: len(s.strip().encode()) <= 14))
@pytest.mark.slow
def test_import_of_any_vml_name_compiles_back_or_says_w620(tmp_path, name):
    import_and_compile(tmp_path, "vml", _named_vml(name))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(name=st.text(JSON_CHARS, min_size=1, max_size=12).filter(lambda s: len(s.encode()) <= 15))
def test_import_of_any_json_name_compiles_back_or_says_w620(tmp_path, name):
    import_and_compile(tmp_path, "json", _named_json(name))


def test_diagnostics_in_import_headers_are_single_line_comments(tmp_path):
    """A VML diagnostic quotes the file's text (here a <filtered> that is not a
    boolean); in the .mat header it stays one comment line."""
    evil = "x\n}\nmaterial injected {\n  output color(front: 1)\n}\n#"
    text = _named_vml("m").replace("</fragment-texture>", f"<filtered>{_xml_text(evil)}</filtered></fragment-texture>")
    (tmp_path / "in.vml").write_text(text)
    run = guarded(tmp_path, ["import", "in.vml", "-o", "out.mat", "--no-bitmaps"])
    assert_kept(run, len(text))
    assert run.status == 1 and "E601" in run.text, run.text       # the input's error, written anyway
    mat = (tmp_path / "out.mat").read_text()
    assert "E601" in mat and [line for line in mat.split("\n") if line.startswith("material")] == ["material m {"]
    assert not RAW_CONTROL.search(mat)
    assert guarded(tmp_path, ["compile", "out.mat", "-t", "json", "-o", "back.json"]).status == 0


def test_a_run_in_the_same_process_does_not_inherit_the_last_runs_inputs(tmp_path):
    """The inputs noted to refuse an output over one are per run: in one
    process (the fuzzer's worker, a test) a file read before is not an input
    of the next run, nor is a new file that got its inode number."""
    (tmp_path / "a.mat").write_text(rs.GOOD_MAT)
    (tmp_path / "b.mat").write_text(rs.GOOD_MAT)
    assert rs.run_inprocess(["lint", str(tmp_path / "a.mat")]).status == 0
    run = rs.run_inprocess(["compile", str(tmp_path / "b.mat"), "-t", "json", "-o", str(tmp_path / "a.mat")])
    assert run.status == 0, run.text


# =========================================================================== 4. control characters in JSON and GLSL

#: names with every kind of character a terminal may act on, and printable non-ASCII
SHOWN_RAW = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\u2028\u2029\ufeff\u200b-\u200f]")
NAMES = ["c1\x85\x9b", "bi\u202edi\u2066", "del\x7f", "esc\x1b[2J", "nl\n}x", "sep\u2028", "tag\U000e0041",
         "é名\U0001f600"]


def _names_json() -> str:
    frags = []
    for i, n in enumerate(NAMES):
        frags.append({"id": i + 1, "fragment": "geometry", "layer_r": n, "layer_g": "", "layer_b": "",
                      "name": n})
    frags.append({"id": len(NAMES) + 1, "fragment": "animation", "label": NAMES[0]})
    total = len(NAMES) + 2
    for k in range(len(NAMES)):
        frags.append({"id": total + k, "fragment": "blender", "type": "add",
                      "data_a": (total + k - 1) if k else len(NAMES) + 1, "data_b": k + 1, "control": None})
    frags.append({"id": total + len(NAMES), "fragment": "output", "label": "color",
                  "front": total + len(NAMES) - 1, "back": None})
    return json.dumps({"format": "matc-graph", "version": 1,
                       "materials": [{"name": NAMES[0] + NAMES[1], "fragments": frags}]})


def _assert_nothing_raw(data: bytes, what: str):
    text = data.decode("utf-8")
    m = SHOWN_RAW.search(text)
    assert m is None, f"{what}: raw {m.group()!r} in {text[max(0, m.start() - 60):m.end() + 20]!r}"


def test_compile_json_escapes_controls_and_bidi_and_keeps_the_names(tmp_path):
    (tmp_path / "n.json").write_text(_names_json())
    run = guarded(tmp_path, ["compile", "n.json", "-t", "json", "-o", "out.json"])
    assert_kept(run)
    assert run.status == 0, run.text
    data = (tmp_path / "out.json").read_bytes()
    _assert_nothing_raw(data, "compile --target json")
    assert "é名\U0001f600" in data.decode()                          # printable text stays readable
    doc = json.loads(data)
    assert {f.get("layer_r") for f in doc["materials"][0]["fragments"]} >= set(NAMES)   # same meaning
    assert doc["materials"][0]["name"] == NAMES[0] + NAMES[1]
    # and it reads back as the same graph
    back = guarded(tmp_path, ["compile", "out.json", "-t", "json", "-o", "again.json"])
    assert back.status == 0 and (tmp_path / "again.json").read_bytes() == data, back.text


def test_emit_ir_escapes_names_too(tmp_path):
    (tmp_path / "n.json").write_text(_names_json())
    run = guarded(tmp_path, ["compile", "n.json", "-t", "json", "-o", "out.json", "--emit", "ir"])
    assert_kept(run)
    _assert_nothing_raw(run.out + run.err, "--emit ir")


@pytest.mark.parametrize("fmt", ["json", "sarif", "text", "github"])
def test_lint_reports_of_names_hold_no_raw_controls(tmp_path, fmt):
    (tmp_path / "n.json").write_text(_names_json())
    run = guarded(tmp_path, ["lint", "n.json", "--format", fmt, "--fail-on", "never"])
    assert_kept(run)
    _assert_nothing_raw(run.out + run.err, f"lint --format {fmt}")
    if fmt in ("json", "sarif"):
        json.loads(run.out)


@pytest.mark.parametrize("form", ["functions", "fragment", "compute"])
def test_glsl_from_hostile_names_is_ascii_and_valid(tmp_path, form):
    from glsl_support import assert_glslang_all_ok, functions_harness
    (tmp_path / "n.json").write_text(_names_json())
    (tmp_path / "s.json").write_text(json.dumps({"layers": {n: "u" for n in NAMES}}))   # the compute form's
    run = guarded(tmp_path, ["compile", "n.json", "-t", "glsl", "--glsl-form", form, "-o", "out.glsl",
                            "--interface-out", "iface.json", "--scene", "s.json"])
    assert_kept(run)
    assert run.status == 0, run.text
    src = (tmp_path / "out.glsl").read_bytes()
    assert src.isascii(), [line for line in src.split(b"\n") if not line.isascii()][:3]
    _assert_nothing_raw(src, "GLSL")
    text = src.decode()
    assert not any(line.strip().startswith("}x") for line in text.split("\n"))   # a newline ended no comment
    _assert_nothing_raw((tmp_path / "iface.json").read_bytes(), "--interface-out")
    json.loads((tmp_path / "iface.json").read_text())
    if form == "functions":
        names = re.findall(r"^vec3 (matc_\w+)\(MatcSurface s\)$", text, re.M)
        assert_glslang_all_ok([functions_harness(text, "450", names)], "frag")
    else:
        assert_glslang_all_ok([text], "frag" if form == "fragment" else "comp")


def test_bench_json_holds_no_raw_controls(tmp_path):
    name = "b\x85\u202e\x7f.mat"
    (tmp_path / name).write_text(rs.GOOD_MAT)
    run = guarded(tmp_path, ["bench", name, "--format", "json", "--sizes", "4", "--samples", "1"], timeout=120)
    assert_kept(run)
    assert run.status == 0, run.text
    _assert_nothing_raw(run.out, "bench --json")
    assert json.loads(run.out)


# =========================================================================== 5. what the fuzzer found


@pytest.mark.parametrize("argv", [["bake", "a\0b", "-o", "o.png"], ["lint", "ok.mat", "--scene", "s\0.json"],
                                  ["compile", "ok.mat", "-o", "out\0.json"]])
def test_an_argument_with_a_nul_character_is_a_usage_error(tmp_path, argv):
    """A real argv cannot hold NUL, but a caller in-process can pass one;
    os.stat raised ValueError inside click (fuzz_all --seed 4, cli #213)."""
    (tmp_path / "ok.mat").write_text(rs.GOOD_MAT)
    run = guarded(tmp_path, argv)
    assert_kept(run)
    assert run.status == 2 and "NUL character" in run.text and "[E901]" in run.text, run.text


@pytest.mark.parametrize("argv", [["lint", "m.mat"], ["compile", "m.mat", "-t", "json", "-o", "out.json"],
                                  ["fmt", "--check", "m.mat"]])
def test_under_an_address_space_limit_the_deep_stack_gives_way(tmp_path, argv):
    """A 512 MiB thread stack cannot be mapped under ``ulimit -v`` of a few
    hundred MiB (nor in a child forked from a large test process): that was
    RuntimeError "can't start new thread" for every command, lint included."""
    (tmp_path / "m.mat").write_text(rs.GOOD_MAT)
    run = rs.run_subprocess(argv, cwd=tmp_path, memory_bytes=450 << 20)    # a fresh process: its own size
    assert_kept(run)
    assert run.status == 0, run.text


@pytest.mark.parametrize("form", ["fragment", "compute", "points"])
def test_a_complete_shader_of_an_input_with_two_materials_of_one_name(form):
    # JSON (and byte streams) may hold two materials of one name; a complete
    # shader draws the first (fuzz seed 100, json #7397: ValueError).
    from matc.backends.glsl import emit_glsl
    from matc.frontend.loader import load_source
    from matc.ir.fragments import Program
    m = load_source("material m { output color(front: rgb(1, 0.5, 0.25)) }", "m.mat").materials[0]
    res = emit_glsl(Program((m, m)), form=form)
    assert "void main" in res.source
