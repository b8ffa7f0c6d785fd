"""matc fmt: one canonical layout, comments kept, idempotent, graph unchanged."""
from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from cli_support import matc
import robust_support as rs
from hypothesis import HealthCheck, given, settings, strategies as st

from matc.ir import fragments as ir
from matc.diagnostics import MatcError
from matc.frontend.format import format_source
from matc.frontend.loader import load_source
from matc.frontend.parser import lex

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")) + sorted((ROOT / "tests" / "golden").rglob("*.mat"))


def graph_keys(text: str, path: str) -> list:
    loaded = load_source(text, path)
    return [(m.name, [(i, ir.fragment_key(f)) for i, f in m.fragments.items()]) for m in loaded.materials], \
        sorted(d.code for d in loaded.diagnostics)


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: str(p.relative_to(ROOT)))
def test_idempotent_and_graph_preserving(path):
    text = path.read_text(encoding="utf-8")
    once = format_source(text, str(path))
    assert format_source(once, str(path)) == once
    # Compiled with the real path, so that imports resolve the same way.
    assert graph_keys(once, str(path)) == graph_keys(text, str(path))
    comments = [c for c in re.findall(r"#[^\n]*", text) if not re.fullmatch(r"#[0-9a-fA-F]{6}", c)]
    for c in comments:
        assert c.rstrip() in once


def test_canonical_layout():
    src = """import "a.mat"
import   "b.mat"
fn sq( x ) = x*x
material  m{a=mix( rgb(0.5,0.5,0.5) ,light( ) ,0.5)
r = ramp(a, green) { 0: #000000 1: #ffffff }
    output color(front:a, back : -r)}
"""
    assert format_source(src) == """import "a.mat"
import "b.mat"

fn sq(x) = x * x

material m {
    a = mix(rgb(0.5, 0.5, 0.5), light(), 0.5)
    r = ramp(a, green) {
        0: #000000
        1: #ffffff
    }
    output color(front: a, back: -r)
}
"""


def test_comments_own_line_trailing_inner_and_footer():
    src = """# file header

material m {  # body
  # about a
  a = f(x,  # first
        y)
  b = x +  # inside an operator chain
     y


  # footer of m
}  # after m
# end of file
"""
    out = format_source(src)
    assert out == """# file header

material m {  # body
    # about a
    a = f(
        x,  # first
        y,
    )
    # inside an operator chain
    b = x + y

    # footer of m
}  # after m
# end of file
"""
    assert format_source(out) == out


def test_long_calls_break_and_matrices_are_rows():
    long = "material m {\n a = mix(geometry(\"map_u\", \"map_v\", \"\"), texture(4, geometry(\"map_u\", \"map_v\")), " \
           "noise(perlin, view()))\n b = matrix(a, [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1])\n output color(front: b)\n}\n"
    out = format_source(long)
    assert "    a = mix(\n        geometry(\"map_u\", \"map_v\", \"\"),\n" in out
    assert "    b = matrix(a, [\n        1, 0, 0, 0,\n        0, 1, 0, 0,\n" in out
    assert all(len(line) <= 100 for line in out.splitlines())
    assert format_source(out) == out


def test_blank_lines_collapse_and_imports_group():
    src = "import \"a.mat\"\n\n\n\nimport \"b.mat\"\nmaterial m {\n\n\n a = 1\n\n\n\n b = 2\n\n}\n\n\n\nmaterial n {}\n"
    assert format_source(src) == ("import \"a.mat\"\n\nimport \"b.mat\"\n\nmaterial m {\n    a = 1\n\n    b = 2\n}\n\n"
                                  "material n {}\n")


def test_syntax_errors_are_refused():
    with pytest.raises(MatcError) as e:
        format_source("material m { a = }\n", "bad.mat")
    assert e.value.diagnostics[0].code == "E100"


def test_tokens_are_kept_as_written():
    src = 'material m {\n    a = 1.50e0 + #ABCDEF + (2) + "x\\"y"\n}\n'
    assert format_source(src) == src


def test_a_parenthesised_ramp_position_after_a_named_colour_round_trips():
    """The manual's spelling { -2: inf (-1): 0.25 }: fmt puts (-1) on its own
    line, which reads back as the same three points."""
    src = ('material m {\n    n = noise(perlin, geometry("map_u", "map_v", ""))\n'
           '    r = ramp(n, channel: red) { -2: inf (-1): 0.25 0: 1 }\n    output color(r)\n}\n')
    once = format_source(src)
    assert "        -2: inf\n        (-1): 0.25\n" in once and format_source(once) == once
    assert graph_keys(once, "t.mat") == graph_keys(src, "t.mat") and graph_keys(src, "t.mat")[1] == []


def test_deep_expressions_format():
    src = "material m {\n    a = " + " + ".join(["1"] * 5000) + "\n    output color(front: a)\n}\n"
    assert format_source(src) == src


# --------------------------------------------------------------------------- layout independence


def _tokens(text: str) -> list[str]:
    return [str(t) for t in lex(text) if t.type not in ("WS", "COMMENT")]


_NO_COMMENTS = [p for p in PROGRAMS]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(_NO_COMMENTS), st.randoms(use_true_random=False))
@pytest.mark.slow
def test_layout_of_the_input_does_not_matter(path, rnd):
    """Without comments and blank lines, any spacing of the same tokens formats the same."""
    toks = _tokens(path.read_text(encoding="utf-8"))
    plain = " ".join(toks)
    shuffled = "".join(t + rnd.choice([" ", "\n", "  ", "\n      ", " \n "]) for t in toks)
    assert format_source(shuffled, str(path)) == format_source(plain, str(path))


# --------------------------------------------------------------------------- the command


def run(*args, input=None, cwd=None):
    return matc("fmt", *args, input=input, cwd=cwd, text=True)


def test_cli_in_place_check_diff_and_stdin(tmp_path):
    good = tmp_path / "good.mat"
    good.write_text("material g {}\n")
    messy = tmp_path / "messy.mat"
    messy.write_text("material  m {a=1\n output color(front:a)}\n")
    os.chmod(messy, 0o640)
    r = run("--check", str(good), str(messy))
    assert r.returncode == 1 and f"would reformat {messy}" in r.stdout and str(good) not in r.stdout
    assert messy.read_text().startswith("material  m")       # --check changes nothing
    r = run("--diff", str(messy))
    assert r.returncode == 1 and "+    a = 1" in r.stdout      # as ruff format --diff: changes are findings
    assert run("--diff", str(good)).returncode == 0
    r = run(str(good), str(messy))
    assert r.returncode == 0, r.stderr
    assert messy.read_text() == "material m {\n    a = 1\n    output color(front: a)\n}\n"
    assert stat.S_IMODE(os.stat(messy).st_mode) == 0o640
    assert run("--check", str(messy)).returncode == 0
    r = run("-", input="material s {a=1}\n")
    assert r.returncode == 0 and r.stdout == "material s {\n    a = 1\n}\n"


def test_cli_syntax_error_leaves_the_file(tmp_path):
    bad = tmp_path / "bad.mat"
    bad.write_text("material m { a = }\n")
    r = run(str(bad))
    assert r.returncode == 1 and "E100" in r.stderr and "Traceback" not in r.stderr
    assert bad.read_text() == "material m { a = }\n"
    assert run(str(tmp_path / "missing.mat")).returncode == 2


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(PROGRAMS), st.randoms(use_true_random=False))
@pytest.mark.slow
def test_comments_anywhere_survive_and_formatting_is_idempotent(path, rnd):
    """Comments dropped into random gaps between tokens: all kept, the tree and
    the graph unchanged, and a second fmt changes nothing."""
    text = path.read_text(encoding="utf-8")
    toks = [t for t in lex(text) if t.type not in ("WS",)]
    out, n = [], 0
    for t in toks:
        if t.type == "COMMENT":
            out.append(str(t) + "\n")
            continue
        if rnd.random() < 0.15:
            n += 1
            out.append(rnd.choice([f"  # c{n}\n", f"\n# c{n}\n", f"\n\n# c{n}\n\n"]))
        out.append(str(t) + " ")
    mangled = "".join(out)
    once = format_source(mangled, str(path))
    assert format_source(once, str(path)) == once
    for k in range(1, n + 1):
        assert re.search(rf"# c{k}$", once, re.M)
    assert graph_keys(once, str(path)) == graph_keys(mangled, str(path))


def test_fmt_refuses_to_overwrite_an_edit_saved_while_it_ran(tmp_path, monkeypatch):
    from matc import api
    f = tmp_path / "m.mat"
    f.write_text("material m {output color(front: view())}\n")
    real = api.fmt

    def saved_meanwhile(path, *args, **kwargs):
        res = real(path, *args, **kwargs)
        with open(f, "a", encoding="utf-8") as out:       # an editor saves after the read, before the write
            out.write("# added while formatting\n")
        return res

    monkeypatch.setattr(api, "fmt", saved_meanwhile)
    r = matc("fmt", f, text=True)
    assert r.returncode == 2 and "changed while matc was working on it" in r.stderr, r.stderr
    assert f.read_text() == "material m {output color(front: view())}\n# added while formatting\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mat"]


@pytest.mark.slow
def test_fmt_diff_of_a_huge_change_is_one_hunk_that_patch_applies(tmp_path):
    """fuzz seed 600, mat #14738: 20,000 one-line functions took difflib 61 s."""
    import shutil
    import subprocess
    text = "".join(f"fn f{i}() = {i}\n" for i in range(20_000))
    (tmp_path / "in.mat").write_text(text)
    r = rs.run_guarded(["fmt", "--diff", "in.mat"], cwd=tmp_path, timeout=120)
    assert r.status == 1, r.text
    assert b"@@ -1,20000 +1,39999 @@" in r.out
    if shutil.which("patch"):
        (tmp_path / "d.diff").write_bytes(r.out)
        subprocess.run(["patch", "-s", "in.mat", "d.diff"], cwd=tmp_path, check=True, timeout=60)
        assert rs.run_guarded(["fmt", "--check", "in.mat"], cwd=tmp_path, timeout=120).status == 0


# --------------------------------------------------------------------------- piece by piece (the language server)

_PIECE_CASES = [
    'import "a.mat"\nimport "b.mat"\n\n\nimport "c.mat"\n# on d\nimport "d.mat"\n\n# on e\nimport "e.mat"\nfn f(x) = x\n',
    "# header\n\n# about m\nmaterial m {a = 1\n output color(front: a)}  # after m\n\n\n\n# about n\n\n"
    "material n {}\n# footer\n\n# last\n",
    "material a {} material b {}\n",                    # not cut: laid out whole
    "material a {}\r\n\r\nmaterial b { x = 1 }",          # CRLF, no final newline
    "material\nsplit {} fn g(x) =\n x\n# end",
    "fn one(x) = x  # trailing\nfn two(x) = x\n\n\nmaterial m {\n\n    # inner\n    a = [1, # in a list\n 2]\n}\n",
]


@pytest.mark.parametrize("text", _PIECE_CASES)
def test_piece_by_piece_is_the_whole_layout(text):
    from matc.frontend.format_pieces import format_by_pieces
    assert format_by_pieces(text) == format_source(text)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(PROGRAMS), st.randoms(use_true_random=False))
def test_piece_by_piece_with_comments_and_blank_lines_anywhere(path, rnd):
    from matc.frontend.format_pieces import format_by_pieces
    toks = [t for t in lex(path.read_text(encoding="utf-8")) if t.type != "WS"]
    out = []
    for n, t in enumerate(toks):
        if rnd.random() < 0.2:
            out.append(rnd.choice([f"  # c{n}\n", f"\n# c{n}\n", f"\n\n# c{n}\n\n", "\n\n", "\n"]))
        out.append(str(t) + ("\n" if t.type == "COMMENT" else " "))
    mangled = "".join(out)
    assert format_by_pieces(mangled, str(path)) == format_source(mangled, str(path))


def test_piece_by_piece_lays_out_again_only_what_changed():
    from matc.frontend.format_pieces import PieceCache, format_by_pieces
    text = "".join(f"material m{i} {{a={i}\noutput color(front: a)}}\n" for i in range(20))
    cache, laid = PieceCache(), []
    real = cache.laid_out
    cache.laid_out = lambda path, texts, layout: real(path, texts, lambda t: laid.append(t) or layout(t))
    assert format_by_pieces(text, "doc.mat", None, cache) == format_source(text)
    assert len(laid) == 20
    edited = text.replace("a=7", "a=  7")
    laid.clear()
    assert format_by_pieces(edited, "doc.mat", None, cache) == format_source(edited)
    assert laid == ["material m7 {a=  7\noutput color(front: a)}\n"]
    with pytest.raises(MatcError):
        format_by_pieces("material m { a = }\n")


def test_the_layout_reads_the_parse_s_tokens_as_its_own_lex():
    """The layout takes a clean parse's tokens and comments
    (format_comments._with_comments) for the stream lex_layout would give:
    the same texts at the same places, comments where they start, every
    comment included (a ramp, a string holding a hash, nested minus signs)."""
    from matc.frontend.format_comments import _with_comments
    from matc.frontend.parser import lex_layout, parse
    text = ("# head\nmaterial m {  # after the brace\n  r = ramp(geometry(\"map_u\", \"map_v\", \"\"), channel: red, mode: linear) {\n"
            "    0.0: rgb(0, 0, 0)  # a point\n    (0.5 * 2): rgb(1, 1, 1)\n  }\n"
            "  output color(front: r * -(-min(1, 2)),  # trailing\n    back: \"s#t\")\n}\n# tail\n")
    kept: list = []
    module, diags = parse(text, "m.mat", kept=kept)
    assert not diags and kept and len(module.comments) == 5
    ours = [t[1:] for t in _with_comments(kept, module.comments)]
    assert ours == [t[1:] for t in lex_layout(text, 1, code=True)]


@pytest.mark.parametrize("text", [t for t in _PIECE_CASES if "{} material" not in t and "{} fn" not in t])  # those cut
def test_a_piece_is_laid_out_with_the_file_s_tokens_on_its_lines(text, monkeypatch):
    """A piece's layout takes the tokens the file's parse kept on the
    piece's lines (format_pieces._Lexed), with the piece's comments: the
    texts and places lex_layout gives the piece's text from its first line;
    so the pieces are laid out, and checked, without lexing any of them again."""
    import matc.frontend.parser as P
    from matc.frontend import format_pieces as FP
    from matc.frontend.format_comments import _with_comments
    text = text.replace("\r\n", "\n")
    kept: list = []
    module, diags = P.parse(text, "m.mat", kept=kept)
    pieces = FP.cut(text, module)
    assert not diags and kept and pieces
    lexed, comment_lines = FP._Lexed(kept), [c.span.line for c in module.comments]
    for k, piece in enumerate(pieces):
        alone, first, last = FP._piece_module(module, comment_lines, module.items[k], piece)
        ours = [t[1:] for t in _with_comments(lexed.lines_of(first, last), alone.comments)]
        assert ours == [t[1:] for t in P.lex_layout(piece.text.lstrip("\n"), first, code=True)]
    want = format_source(text)

    def no_lexing(*a, **k):
        raise AssertionError("lexed again")
    parses, real = [], P.parse
    monkeypatch.setattr(P, "lex_layout", no_lexing)
    monkeypatch.setattr(P, "parse", lambda *a, **k: parses.append(1) or real(*a, **k))
    assert FP.format_by_pieces(text) == want
    assert len(parses) == 1         # the file's: each piece's layout is checked from its tokens (same_code)
