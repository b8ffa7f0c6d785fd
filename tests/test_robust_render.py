"""Rendering diagnostics safely and boundedly: no file is read to draw a
caret, excerpts are windows of a bounded size, every format escapes control
characters, and no input can make an unbounded report: control characters
in every message field, and names that hold them in every JSON, GLSL, IR and
report matc writes."""
from __future__ import annotations

import json
import os
import re
import sys
import unicodedata
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import cli_support
import robust_support as rs

from matc import limits, report

from matc.ir import fragments as ir
from matc.diagnostics import Note, diag
from matc.report import FORMATS, format_github, format_text, remember_source, source_of
from matc.system import run_state
from matc.system.run_state import run_scope

ROOT = Path(__file__).resolve().parent.parent
FORMAT_NAMES = list(FORMATS)


@pytest.fixture(autouse=True)
def _a_run():
    """Each test is one run: what it remembers ends with it (matc.system.run_state)."""
    with run_scope():
        yield


def matc(*args, cwd=None):
    """``matc ARGS`` in-process without MATC_PATH (bytes arguments decode as a real argv's do)."""
    r = cli_support.matc(*args, cwd=cwd, env={"MATC_PATH": None})
    for stream in (r.stdout, r.stderr):
        assert b"internal error" not in stream, r.stderr.decode(errors="replace")
    return r


def unsafe_chars(text: str, allow: str = "\n") -> set:
    """Characters a terminal or log viewer may act on: controls, bidi and
    other format characters, surrogates, line and paragraph separators."""
    return {ch for ch in text if ch not in allow and unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Zl", "Zp")}


def assert_safe(fmt: str, out: str):
    assert not unsafe_chars(out, "\n\t" if fmt == "text" else "\n"), (fmt, out[:500])
    if fmt in ("json", "sarif"):
        json.loads(out)


# --------------------------------------------------------------------------- no file is read

def test_a_caret_is_never_drawn_from_a_file_on_disk(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOKEN=hunter2\n")
    out = format_text([diag("E103", "x", ir.Span(str(secret), 1, 1, 1, 5))])
    assert "hunter2" not in out and out.count("\n") == 1


def test_protocol_bytes_show_no_source_line(tmp_path):
    p = tmp_path / "outs.bin"
    p.write_bytes(_unlinked_outputs(3))
    out = matc("lint", p).stdout.decode()
    assert "[W406]" in out and not [l for l in out.splitlines() if l.startswith("    ")]


# --------------------------------------------------------------------------- excerpts

def _caret_column(lines: list[str]) -> int:
    """The index, in the excerpt line, of the character above the caret."""
    return lines[1].index("^")


def test_a_long_line_shows_a_window_around_the_span():
    line = "a" * 5000 + "TARGET" + "b" * 5000
    remember_source("long.mat", line + "\n")
    text = format_text([diag("E104", "m", ir.Span("long.mat", 1, 5001, 1, 5007))])
    _, excerpt, caret = text.splitlines()
    assert excerpt.startswith("    …") and excerpt.endswith("…")
    assert len(excerpt) - 4 <= limits.MAX_EXCERPT_CHARS
    at = _caret_column([excerpt, caret])
    assert excerpt[at:at + 6] == "TARGET" and caret[at:] == "^~~~~~"


@pytest.mark.parametrize("col", [1, 2, 50, 159, 160, 161, 1000, 1999, 2000, 2001])
def test_the_caret_is_under_its_character_wherever_it_is(col):
    line = "".join(chr(ord("A") + i % 26) for i in range(2000))
    remember_source("cols.mat", line)
    text = format_text([diag("E104", "m", ir.Span("cols.mat", 1, col, 1, col + 1))])
    _, excerpt, caret = text.splitlines()
    assert len(excerpt) - 4 <= limits.MAX_EXCERPT_CHARS
    at = _caret_column([excerpt, caret])
    if col <= len(line):
        assert excerpt[at] == line[col - 1]
    else:                                   # just past the end of the line
        assert at == len(excerpt)


def test_escaped_characters_keep_the_caret_aligned():
    line = "x\x1b[2J\u202e = \x07 + nope"
    remember_source("esc.mat", line)
    col = line.index("nope") + 1
    _, excerpt, caret = format_text([diag("E104", "m", ir.Span("esc.mat", 1, col, 1, col + 4))]).splitlines()
    assert "\x1b" not in excerpt and "\\x1b" in excerpt and "\\u202e" in excerpt
    at = _caret_column([excerpt, caret])
    assert excerpt[at:at + 4] == "nope" and caret.endswith("^~~~")


def test_a_line_of_escapes_is_still_bounded():
    remember_source("ctl.mat", "\x01" * 10000 + "\U0001f600" * 10000)
    for col in (1, 5000, 10001, 15000):
        _, excerpt, _ = format_text([diag("E101", "m", ir.Span("ctl.mat", 1, col, 1, col + 1))]).splitlines()
        assert len(excerpt) - 4 <= limits.MAX_EXCERPT_CHARS and not unsafe_chars(excerpt)


def test_tabs_keep_the_caret_aligned():
    remember_source("tab.mat", "\t\tx = nope")
    _, excerpt, caret = format_text([diag("E104", "m", ir.Span("tab.mat", 1, 7, 1, 11))]).splitlines()
    assert caret == "    \t\t    ^~~~"


# --------------------------------------------------------------------------- every format escapes

HOSTILE = ["\x1b]0;pwned\x07", "\x1b[2J", "\u202eevil", "a\nb", "\r", "\x7f\x85\x9b", "\udcff\udc80",
           "100%", "x::error file=y::forged", "a,b:c", "\u2028", "\x00"]


@pytest.mark.parametrize("fmt", FORMAT_NAMES)
def test_hostile_text_in_every_field_is_escaped(fmt):
    diags = []
    for i, h in enumerate(HOSTILE):
        f = f"dir{h}/file{h}.mat"
        remember_source(f, f"line {h} here\n")
        diags.append(diag("E104", f"message {h}", ir.Span(f, 1, 6, 1, 6 + len(h)),
                          [Note(f"note {h}", ir.Span(f, 1, 1, 1, 2))]))
    out = FORMATS[fmt](diags)
    assert_safe(fmt, out)
    out.encode("utf-8")                                   # no lone surrogate
    if fmt == "github":
        lines = out.splitlines()
        assert len(lines) == len(diags) and all(l.startswith("::error file=") for l in lines)
        # The properties end at the first "::"; the file name cannot end them early.
        assert all(l.split("::", 2)[1].count("title=") == 1 for l in lines)


@settings(max_examples=200, deadline=None)
@given(message=st.text(), file=st.text(min_size=1), source=st.text(), col=st.integers(1, 300))
def test_any_text_renders_safely_in_every_format(message, file, source, col):
    remember_source(file, source)
    d = diag("E104", message, ir.Span(file, 1, col, 1, col + 3), [Note(message, ir.Span(file, 1, 1, 1, 1))])
    for fmt in FORMAT_NAMES:
        out = FORMATS[fmt]([d])
        assert_safe(fmt, out)
        out.encode("utf-8")
        if fmt == "github":
            assert out.count("\n") == 1 and out.startswith("::error ")


def test_messages_are_bounded():
    out = format_text([diag("E104", "x" * 100_000)])
    assert len(out) < limits.MAX_MESSAGE_CHARS + 100


def test_notes_are_bounded():
    notes = [Note(f"note {i}") for i in range(1000)]
    out = format_text([diag("E105", "m", None, notes)])
    assert out.count("note:") == limits.MAX_NOTES_SHOWN + 1 and "990 more notes" in out


def test_control_characters_from_a_mat_file_never_appear_raw(tmp_path):
    src = tmp_path / "evil.mat"
    src.write_bytes(b'import "\x1b]0;title\x07.mat"\n'
                    b"material m\x1b[31m { output color(1) }\n"
                    b'material n { output color(front: geometry("\x1b[2J\xe2\x80\xae", "", "") + nope) }'
                    b" # \x1b[5m\x07\xe2\x81\xa6 comment\n")
    for fmt in FORMAT_NAMES:
        r = matc("lint", "-f", fmt, src)
        assert r.returncode == 1
        out = r.stdout.decode("utf-8")
        assert {"E101", "E103", "E104"} <= set(re.findall(r"E\d{3}", out))
        assert_safe(fmt, out)
        assert not unsafe_chars(r.stderr.decode("utf-8"))
    text = matc("lint", src).stdout.decode()
    assert "\\x1b[5m\\x07\\u2066 comment" in text             # the comment, in the excerpt, escaped


# --------------------------------------------------------------------------- file names that are not UTF-8

@pytest.fixture
def latin1_file(tmp_path):
    if sys.platform in ("win32", "darwin"):
        pytest.skip("file names here are always Unicode")
    name = os.fsencode(tmp_path) + b"/caf\xe9 \x1b[31m.mat"
    with open(name, "wb") as f:
        f.write(b"material m {\n    unused = view()\n    output color(front: 1)\n}\n")
    return name


@pytest.mark.parametrize("fmt", FORMAT_NAMES)
def test_a_non_utf8_file_name_lints_in_every_format(latin1_file, fmt):
    r = matc("lint", "-f", fmt, "--fail-on", "never", latin1_file)
    assert r.returncode == 0, r.stderr
    out = r.stdout.decode("utf-8")
    assert_safe(fmt, out)
    shown = "\n".join(_strings(json.loads(out))) if fmt in ("json", "sarif") else out
    # SARIF names the file by a URI: its bytes, percent-encoded.
    name = "caf%E9%20%1B%5B31m.mat" if fmt == "sarif" else "caf\\xe9 \\x1b[31m.mat"
    assert "W401" in shown and name in shown


def _strings(doc):
    if isinstance(doc, str):
        yield doc
    elif isinstance(doc, dict):
        for v in doc.values():
            yield from _strings(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _strings(v)


def test_a_non_utf8_file_name_compiles_to_glsl(latin1_file, tmp_path):
    from glsl_support import glslang
    out = tmp_path / "shader.frag"
    r = matc("compile", "-t", "glsl", "--glsl-form", "fragment", "-o", out, latin1_file)
    assert r.returncode == 0, r.stderr
    source = out.read_bytes()
    assert source.isascii()
    header = [l for l in source.decode().splitlines() if l.startswith("// Generated by matc")]
    assert header and "from caf\\xe9 \\x1b[31m.mat:" in header[0] and str(tmp_path) not in header[0]
    rc, msg = glslang(source.decode(), "frag")
    assert rc == 0, msg


# --------------------------------------------------------------------------- bounded reports

def _unlinked_outputs(n: int) -> bytes:
    from matc.backends.wire import encode_material
    return encode_material(ir.Material("m", {i: ir.Output(label=f"o{i}") for i in range(1, n + 1)}), 1,
                           create_node=True)


@pytest.mark.parametrize("fmt", FORMAT_NAMES)
def test_250_unlinked_outputs_make_a_small_report(tmp_path, fmt):
    p = tmp_path / "outs.bin"
    p.write_bytes(_unlinked_outputs(250))
    assert len(p.read_bytes()) < 4600
    r = matc("lint", "-f", fmt, p)
    assert len(r.stdout) < 100_000, len(r.stdout)
    out = r.stdout.decode()
    if fmt in ("text", "github"):
        assert "200 more W406 diagnostics" in out
    if fmt == "json":
        doc = json.loads(out)
        assert doc["counts"]["warning"] == 500 and len(doc["diagnostics"]) == 100
        assert {(g["code"], g["count"]) for g in doc["not_shown"]} == {("W405", 200), ("W406", 200)}
    if fmt == "sarif":
        notes = json.loads(out)["runs"][0]["invocations"][0]["toolExecutionNotifications"]
        assert len(notes) == 2


@pytest.mark.parametrize("fmt", FORMAT_NAMES)
def test_1000_duplicate_ids_on_one_line_make_a_small_report(tmp_path, fmt):
    p = tmp_path / "dup.vml"
    p.write_text('<?xml version="1.0"?><vml version="1.0"><node-material id="n3" name="m"><fragments>'
                 '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>'
                 # 1000 ids given twice: one W607 each (one id given 1000 times is one W607)
                 + "".join(f'<fragment-view id="f{i}"/>' * 2 for i in range(1, 1001))
                 + "</fragments></node-material></vml>")
    assert 50_000 < p.stat().st_size < 60_000 and p.read_text().count("\n") == 0
    r = matc("lint", "-f", fmt, p)
    assert len(r.stdout) < 200_000, len(r.stdout)
    assert (b"more W607 diagnostics" if fmt != "json" else b'"count": 950') in r.stdout


def test_the_cap_is_per_code_and_file():
    diags = [diag("W401", f"w{i}", ir.Span(f, i + 1, 1, i + 1, 2)) for f in ("a.mat", "b.mat") for i in range(60)]
    diags += [diag("E104", "e", ir.Span("a.mat", 1, 1, 1, 2))]
    out = format_text(diags)
    assert out.count("[W401]") == 2 * limits.MAX_DIAGNOSTICS_PER_CODE + 2 and out.count("[E104]") == 1
    assert "10 more W401 diagnostics in a.mat not shown" in out
    assert "10 more W401 diagnostics in b.mat not shown" in out


def test_github_notes_for_left_out_groups_are_one_line_each():
    diags = [diag("W401", "w", ir.Span("a\n::error::x.mat", i + 1, 1, i + 1, 2)) for i in range(60)]
    lines = format_github(diags).splitlines()
    assert len(lines) == limits.MAX_DIAGNOSTICS_PER_CODE + 1 and lines[-1].startswith("::notice file=")


def test_report_has_no_file_reading_code():
    """report.py draws carets only from remembered sources."""
    source = Path(report.__file__).read_text()
    assert not re.search(r"\bopen\(|read_text|read_bytes", source)


@settings(max_examples=200, deadline=None)
@given(text=st.text(alphabet="ab\r\n\x1b", max_size=300), block=st.sampled_from([1, 2, 3, 16]))
def test_any_line_of_a_remembered_source_is_found(text, block):
    import unittest.mock
    # a path for each block size: the run keeps a source's line index while its text
    # is the one remembered (report.remember_source), and the index is the block's
    path = f"lines-{block}.mat"
    with unittest.mock.patch.object(report, "_BLOCK", block):
        remember_source(path, text)
        lines = text.split("\n")
        for n in range(len(lines) + 2):
            got = report._line_bounds(run_state.current(), path, n)
            if 0 < n <= len(lines):
                want = lines[n - 1][:-1] if lines[n - 1].endswith("\r") else lines[n - 1]
                assert got is not None and text[got[1]:got[2]] == want
            else:
                assert got is None


def test_a_caret_on_the_last_of_millions_of_lines_does_not_split_the_file():
    """16 Mi lines: the old renderer split the whole text (and a list of
    lines costs gigabytes); a block index finds the line at once."""
    import threading
    n = limits.MAX_TEXT_BYTES
    remember_source("many.mat", "\n" * (n - 1) + "nope")
    out, texts = [], run_state.current().sources      # a new thread is outside the run: it is handed the texts
    t = threading.Thread(target=lambda: out.append(format_text([diag("E104", "m", ir.Span("many.mat", n, 1, n, 5))],
                                                               sources=texts)), daemon=True)
    t.start()
    t.join(60)                               # only catches a hang
    assert out and out[0].splitlines()[1:] == ["    nope", "    ^~~~"]


# --------------------------------------------------------------------------- one run's texts, and no other's

def _forgotten_between_runs():
    """Run outside the test's run: two library calls, as a long-lived process makes them."""
    import matc
    from matc.system import run_state
    assert run_state.current() is None
    bad = matc.Source("material m { output color(front: nowhere) }\n", "one.mat")
    first = matc.lint(bad)
    second = matc.lint(matc.Source("material n { output color(front: elsewhere) }\n", "two.mat"))
    return first, second


def test_two_library_calls_do_not_see_each_other_s_texts():
    from contextvars import Context
    first, second = Context().run(_forgotten_between_runs)     # outside the fixture's run
    assert set(first.sources) == {"one.mat"} and set(second.sources) == {"two.mat"}
    assert source_of("one.mat") is None and source_of("two.mat") is None     # nothing stayed behind
    text = format_text(first.diagnostics, sources=first.sources)
    assert "    material m { output color(front: nowhere) }" in text and "^~~~~~~" in text
    for other in (format_text(first.diagnostics, sources=second.sources), format_text(first.diagnostics)):
        assert other == "one.mat:1:34: error: 'nowhere' is not defined in material 'm' [E104]\n"  # no excerpt


def test_emit_ir_escapes_a_material_name_from_json(tmp_path):
    """fuzz seed 400, json #15171: `--emit ir` printed a JSON material's name raw."""
    import json
    from matc import api
    red = api.compile(api.Source("material m { output color(front: rgb(1, 0, 0)) }\n", "m.mat"), target="json")
    doc = json.loads(red.output)
    doc["materials"][0]["name"] = "\x1b]0;pwned\x07"
    (tmp_path / "m.json").write_text(json.dumps(doc))
    r = rs.run_guarded(["compile", "m.json", "--target", "json", "--emit", "ir"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b"\x1b" not in r.out and b"material \\x1b]0;pwned\\x07" in r.out


def test_emit_ir_prints_a_pass_that_changed_nothing_in_one_line(tmp_path):
    """fuzz seed 500, mat #5978: 1,650 minus signs printed the whole graph five
    times (580 KB for 1.7 KB); a pass that leaves the graph as it was says so."""
    text = "material m {\n  output color(front: rgb(1, 1, 1) * " + "-" * 1650 + "1)\n}\n"
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_guarded(["compile", "in.mat", "--target", "bytes", "--emit", "ir"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b";; m after prune\n(unchanged)\n" in r.out
    assert not rs.problems(r, len(text))


# --------------------------------------------------------------------------- control characters in every message field

CONTROL = "\x1b]0;t\x07\x1b[2J\x9b\u202e"
CONTROL_INPUTS = {
    "mat-string": ("c.mat", f'material m {{\n  output color(front: geometry("{CONTROL}"))\n}}\n'),
    "mat-label": ("c.mat", f'material m {{\n  output "{CONTROL}"(front: rgb(1, 1, 1))\n}}\n'),
    "mat-import": ("c.mat", f'import "{CONTROL}"\n' + rs.GOOD_MAT),
    "mat-stray": ("c.mat", f"material m {{\n  output color(front: rgb(1, 1, 1)) {CONTROL}\n}}\n"),
    "json-name": ("c.json", json.dumps({"format": "matc-graph", "version": 1, "materials": [
        {"name": CONTROL, "fragments": [{"id": 1, "fragment": "color", "red": CONTROL}]}]}, ensure_ascii=False)),
    "json-key": ("c.json", json.dumps({"format": "matc-graph", "version": 1, CONTROL: 1, "materials": []},
                                      ensure_ascii=False)),
    "vml-name": ("c.vml", rs.BLEND_LIGHT_VML.format(blend="VN_M_BLEND_MULTIPLY", light="VN_M_LIGHT_DIRECT")
                 .replace('name="m"', f'name="{CONTROL}"').replace("<front>f1", f"<front>{CONTROL}")),
    "vml-tag": ("c.vml", rs.BLEND_LIGHT_VML.format(blend="VN_M_BLEND_MULTIPLY", light="VN_M_LIGHT_DIRECT")
                .replace("</fragments>", "<fragment-\x1b[2Jx/></fragments>")),
}


@pytest.mark.parametrize("command", ["compile-json", "compile-glsl", "lint-text", "lint-json", "lint-sarif",
                                     "lint-github", "import", "fmt-check"])
@pytest.mark.parametrize("case", list(CONTROL_INPUTS))
def test_control_characters_are_printed_escaped(case, command, tmp_path, monkeypatch):
    if command == "fmt-check" and not case.startswith("mat-"):
        pytest.skip("fmt reads matc source only")
    monkeypatch.chdir(tmp_path)
    name, text = CONTROL_INPUTS[case]
    (tmp_path / name).write_bytes(text.encode("utf-8"))
    argv, _, _ = rs.reading_argv(command, name)
    run = rs.run_inprocess(argv)
    rs.assert_kept(run, input_bytes=len(text), names=(name,), leak_check=False)


# --------------------------------------------------------------------------- names with control characters in the JSON, GLSL, IR and reports matc writes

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
    run = rs.run_guarded(cwd=tmp_path, argv=["compile", "n.json", "-t", "json", "-o", "out.json"])
    rs.assert_kept(run)
    assert run.status == 0, run.text
    data = (tmp_path / "out.json").read_bytes()
    _assert_nothing_raw(data, "compile --target json")
    assert "é名\U0001f600" in data.decode()                          # printable text stays readable
    doc = json.loads(data)
    assert {f.get("layer_r") for f in doc["materials"][0]["fragments"]} >= set(NAMES)   # same meaning
    assert doc["materials"][0]["name"] == NAMES[0] + NAMES[1]
    # and it reads back as the same graph
    back = rs.run_guarded(cwd=tmp_path, argv=["compile", "out.json", "-t", "json", "-o", "again.json"])
    assert back.status == 0 and (tmp_path / "again.json").read_bytes() == data, back.text


def test_emit_ir_escapes_names_too(tmp_path):
    (tmp_path / "n.json").write_text(_names_json())
    run = rs.run_guarded(cwd=tmp_path, argv=["compile", "n.json", "-t", "json", "-o", "out.json", "--emit", "ir"])
    rs.assert_kept(run)
    _assert_nothing_raw(run.out + run.err, "--emit ir")


@pytest.mark.parametrize("fmt", ["json", "sarif", "text", "github"])
def test_lint_reports_of_names_hold_no_raw_controls(tmp_path, fmt):
    (tmp_path / "n.json").write_text(_names_json())
    run = rs.run_guarded(cwd=tmp_path, argv=["lint", "n.json", "--format", fmt, "--fail-on", "never"])
    rs.assert_kept(run)
    _assert_nothing_raw(run.out + run.err, f"lint --format {fmt}")
    if fmt in ("json", "sarif"):
        json.loads(run.out)


@pytest.mark.parametrize("form", ["functions", "fragment", "compute"])
def test_glsl_from_hostile_names_is_ascii_and_valid(tmp_path, form):
    from glsl_support import assert_glslang_all_ok, functions_harness
    (tmp_path / "n.json").write_text(_names_json())
    (tmp_path / "s.json").write_text(json.dumps({"layers": {n: "u" for n in NAMES}}))   # the compute form's
    run = rs.run_guarded(cwd=tmp_path, argv=["compile", "n.json", "-t", "glsl", "--glsl-form", form, "-o", "out.glsl",
                            "--interface-out", "iface.json", "--scene", "s.json"])
    rs.assert_kept(run)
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
    run = rs.run_guarded(cwd=tmp_path, argv=["bench", name, "--format", "json", "--sizes", "4", "--samples", "1"], timeout=120)
    rs.assert_kept(run)
    assert run.status == 0, run.text
    _assert_nothing_raw(run.out, "bench --json")
    assert json.loads(run.out)
