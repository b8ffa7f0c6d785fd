"""Recovery: one run reports every finding, compile prints warnings, and
messages name what the author wrote (tests/test_multi_mistake.py checks a
corpus; these pin the single behaviours)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import cli_support
import matc
import robust_support as rs
from matc.frontend import parser as P
from matc.frontend.ast import Binding, ERROR_NAME, MaterialDecl, Name
from matc.frontend.parser import parse

ROOT = Path(__file__).resolve().parent.parent
TYPO = 'material m {\n    uv = geometry("map_U", "map_v", "")\n    output color(front: uv)\n}\n'


def codes(text: str, name: str = "t.mat"):
    return [(d.code, d.span.line, d.span.col) for d in matc.lint(matc.Source(text, name)).diagnostics]


def run_matc(*args, stdin: str | None = None):
    return cli_support.matc(*args, input=stdin, text=True)


# ----------------------------------------------------------------------------- lowering

def test_a_failed_binding_stands_in_for_a_value_without_new_errors():
    src = ("material m {\n    a = nowhere\n    b = a * 2\n    c = ramp(b, channel: red) { 0.0: #000000 1.0: #ffffff }\n"
           "    output color(front: c, back: a)\n}\n")
    assert codes(src) == [("E104", 2, 9)]


def test_a_failed_binding_used_as_a_constant_adds_no_error():
    src = "material m {\n    k = nowhere\n    c = clamp(view(), low: k, high: 1)\n    output color(front: c)\n}\n"
    assert codes(src) == [("E104", 2, 9)]


def test_every_bad_argument_and_both_operands_are_reported():
    src = "material m {\n    output color(front: light(sun, falloff: x, brdf: 1.5) + nothing)\n}\n"
    assert codes(src) == [("E111", 2, 31), ("E104", 2, 45), ("E107", 2, 54), ("E104", 2, 61)]


def test_a_call_with_a_bad_argument_still_has_its_other_fields_checked():
    src = "material m {\n    l = light(sun, falloff: 1.5)\n    output color(front: l / rgb(1, 0))\n}\n"
    # E111 and the range check; the rgb() missing blue is no divisor with a zero channel
    assert codes(src) == [("E208", 2, 9), ("E111", 2, 15), ("E107", 3, 29)]


def test_a_missing_argument_after_an_unknown_keyword_is_not_reported_again():
    src = "material m {\n    output color(front: noise(perlin, mapp: view()))\n}\n"
    assert [c for c, _, _ in codes(src)] == ["E107"]


def test_warnings_come_with_errors_and_none_about_what_failed():
    src = ("material m {\n    g = geometry(\"map_U\", \"\", \"\")\n    n = noise(perlin3, g)\n"
           "    a = alternative(n, rgb(1, 0, 0))\n    output color(front: a)\n}\n")
    # no W400 for g (a failed binding used it), no W403 for a stand-in path
    assert codes(src) == [("W402", 2, 9), ("E111", 3, 15)]


def test_what_a_failed_argument_of_a_call_uses_is_not_dead():
    # saturate(a * nope): the failed argument named a, which is no dead light (W400)
    src = "material m {\n    a = light(direct)\n    output color(front: saturate(a * nope))\n}\n"
    assert codes(src) == [("E104", 3, 38)]
    src = src.replace("saturate(a * nope)", "clamp(a * nope, low: 0, high: 1)")
    assert codes(src) == [("E104", 3, 35)]


def test_an_alias_cycle_stands_in_for_a_value():
    src = "material m {\n    a = b\n    b = a\n    output color(front: a + 1)\n}\n"
    assert [c for c, _, _ in codes(src)] == ["E300"]


def test_errors_in_an_exponential_expansion_unwind_at_once():
    # 2**40 expansions if every error were recovered from inside function bodies
    fns = "".join(f"fn f{i}(x) = f{i + 1}(x) + f{i + 1}(x)\n" for i in range(40)) + "fn f40(x) = x * nowhere\n"
    src = fns + "material m {\n    output color(front: f0(1))\n}\n"
    assert codes(src) == [("E104", 41, 17)]


# ----------------------------------------------------------------------------- parsing

def test_a_syntax_error_ends_at_the_next_binding():
    module, diags = parse("material m {\n    a = (1 +\n    b = 2\n    output color(front: a + b)\n}\n", "t.mat")
    assert [d.code for d in diags] == ["E100"]
    mat = module.items[0]
    assert isinstance(mat, MaterialDecl)
    names = [m.name for m in mat.members if isinstance(m, Binding)]
    assert names == ["a", "b"]


def test_a_syntax_error_ends_at_the_next_material_and_function():
    src = "material a {\n    x = [1, 2\nfn f(x) = x *\nmaterial b {\n    output color(front: f(1))\n}\n"
    module, diags = parse(src, "t.mat")
    assert [type(i).__name__ for i in module.items] == ["MaterialDecl", "FnDecl", "MaterialDecl"]
    assert len(diags) == 2


def test_a_binding_the_parser_made_of_a_placeholder_is_not_unused():
    src = "material m {\n    ramp(x) { 0.0: }\n    c = 1\n    output color(front: c)\n}\n"
    got = codes(src)
    assert got and all(c == "E100" for c, _, _ in got)
    module, _ = parse(src, "t.mat")
    placeholders = [m for m in module.items[0].members if isinstance(m, Binding) and isinstance(m.expr, Name)
                    and m.expr.id == ERROR_NAME]
    assert placeholders


# ----------------------------------------------------------------------------- messages

def test_no_message_names_an_internal_id():
    corpus = sorted((ROOT / "tests" / "corpus" / "multi").glob("*.mat"))
    diags = matc.lint([str(p) for p in corpus]).diagnostics
    texts = [d.message for d in diags] + [n.message for d in diags for n in d.notes]
    assert texts and not [t for t in texts if re.search(r"%\d", t)]


def test_an_unnamed_fragment_is_named_by_where_it_is_written():
    src = "material m {\n    output color(front: geometry(\"mapu\", \"\", \"\") / 0)\n}\n"
    ds = matc.lint(matc.Source(src, "t.mat")).diagnostics
    msgs = sorted(d.message for d in ds)
    assert msgs[0].startswith("blender at 2:25 divides by 0;")
    assert msgs[1].startswith("geometry at 2:25: field 'layer_r' names layer 'mapu'")


def test_a_graph_from_json_is_named_by_the_ids_the_file_wrote():
    doc = {"format": "matc-graph", "version": 1, "materials": [{"name": "m", "fragments": [
        {"id": 7, "fragment": "color", "red": 0.0, "green": 0.0, "blue": 0.0},
        {"id": 9, "fragment": "blender", "type": "divide", "data_a": 7, "data_b": 7, "control": None},
        {"id": 12, "fragment": "output", "label": "color", "front": 9, "back": None}]}]}
    ds = matc.lint(matc.Source(json.dumps(doc), "g.json")).diagnostics
    w404 = [d for d in ds if d.code == "W404"]
    assert w404 and w404[0].message.startswith("blender with id 9 divides by color with id 7")


# ----------------------------------------------------------------------------- compile

def test_compile_prints_warnings_and_still_compiles():
    r = run_matc("compile", "-t", "json", "-", stdin=TYPO)
    assert r.returncode == 0 and r.stdout.startswith("{")
    assert "warning:" in r.stderr and "[W402]" in r.stderr


def test_compile_with_W_error_fails_on_a_warning():
    r = run_matc("compile", "-t", "json", "-W", "error", "-", stdin=TYPO)
    assert r.returncode == 1 and r.stdout == ""
    assert "error:" in r.stderr and "[W402]" in r.stderr and "nothing written" in r.stderr


def test_compile_quiet_hides_warnings():
    r = run_matc("compile", "-t", "json", "--quiet", "-", stdin=TYPO)
    assert r.returncode == 0 and r.stdout.startswith("{") and r.stderr == ""


def test_the_library_compile_reports_warnings_and_can_make_them_errors():
    src = matc.Source(TYPO, "w.mat")
    res = matc.compile(src, target="json")
    assert res.ok and res.output and [d.code for d in res.diagnostics] == ["W402"]
    strict = matc.compile(src, target="json", warnings_as_errors=True)
    assert not strict.ok and strict.output is None and strict.exit_status() == 1


# ----------------------------------------------------------------------------- recovery at any depth
# Syntax-error recovery costs the same at any depth (fuzz seed 200, mat #1488:
# control characters 64,000 brackets deep made `matc import` run for minutes,
# because lark's accepts() copies the whole parser stack for each terminal it
# tries).  matc/frontend/parser.py asks the LALR table instead.

SNIPPETS = [
    "material m { output color(front: rgb(1, 1 1)) }\n",
    "material m { a = 1 + * 2\n output color(front: a) }\n",
    "material m { output color(front: ((((1)))))) }\n",
    "fn f(x) = x *\nmaterial m { output color(front: f(2)) }\n",
    "material m { output ramp(v, [0: #fff, 1 #000]) }\n",
    "import \"a.mat\" as\nmaterial m {",
    "material m { output color(front: [1, 2,, 3]) }\n",
    "material { } material m { output light(] }\n",
    "material m { output color(front: noise(v,, type: perlin)) }\n",
    ")))) material m { output color(front: 1) }",
]


@pytest.mark.parametrize("text", SNIPPETS)
def test_accepts_agrees_with_lark_at_every_error(text):
    """The table-driven answer is lark's own, at every error of these inputs."""
    seen = []

    def check(e):
        ip = getattr(e, "interactive_parser", None)
        if ip is None:
            return True
        assert P._accepts(ip) == ip.accepts()
        seen.append(e)
        return e.token.type != "$END"

    p = P._Parser()
    p.nesting.start()
    try:
        p.lark.parse(text, on_error=check)
    except Exception:   # an input that cannot be finished ends the parse; the checks ran before
        pass
    finally:
        p.done()
    assert seen


@pytest.mark.slow              # ~10 s of CPU each: 64,000 brackets
@pytest.mark.parametrize("depth", [64_000, 90_000])
def test_errors_deep_inside_brackets_are_reported_without_hanging(tmp_path, depth):
    half = depth // 2
    text = ("material m {\n  output color(front: rgb(1, 1, 1) * " + "(" * half + "\x1b]0;x\x07"
            + "(" * half + "1" + ")" * depth + "\n}\n")
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_guarded(["import", "in.mat", "-o", "out.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1, r.text
    assert "E101" in r.text and "E100" in r.text and "internal error" not in r.text
    assert not rs.problems(r, len(text))


@pytest.mark.slow              # 10 s of CPU (100 s under load 15 on 2 cores)
def test_unclosed_brackets_at_end_of_file_close_in_one_pass(tmp_path):
    text = "material m {\n  output color(front: " + "(" * 60_000 + "1\n"
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_guarded(["lint", "in.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1 and "E100" in r.text and "unexpected end of file" in r.text, r.text
