"""The front end by declarations (matc.frontend.chunks, matc.frontend.incremental):
the same tree, diagnostics and lint as one pass over the whole text, with only
what an edit touched parsed and lowered again."""
from __future__ import annotations

import dataclasses
import random
import threading
from pathlib import Path

import pytest

from matc import api
from matc.frontend import ast as A
from matc.frontend.chunks import ChunkCache, parse_chunked
from matc.frontend.incremental import Cancelled, Session
from matc.frontend.parser import parse
from matc.lsp.lint_worker import lint as lsp_lint
from matc.system.inputs import Source

STDLIB = sorted((Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials").glob("*.mat"))
#: What random edits insert: brackets, keywords at a line's start, names, comments.
PIECES = ["{", "}", "(", ")", "\n", "\n\n", "material ", "fn ", "import ", "x", "=", ",", ":", "#", '"', " ", "1",
          "output ", "nope", "a = 1\n"]


def dump(node) -> list:
    """Every node's type and every field, spans included (explicit stack: deep trees)."""
    out, stack = [], [node]
    while stack:
        x = stack.pop()
        if isinstance(x, (list, tuple)):
            out.append(("seq", len(x)))
            stack += reversed(list(x))
        elif dataclasses.is_dataclass(x) and type(x).__module__ == A.__name__:
            out.append(type(x).__name__)
            stack += [getattr(x, f.name) for f in dataclasses.fields(x)]
        else:
            out.append(repr(x))
    return out


def parsed(module, diags):
    return (dump(module.items) if module else None, dump(module.comments) if module else None,
            [(d.code, d.message, d.span) for d in diags])


def mutate(rng: random.Random, text: str, edits: int) -> str:
    for _ in range(edits):
        p = rng.randrange(len(text) + 1)
        if rng.random() < 0.6:
            text = text[:p] + rng.choice(PIECES) + text[p:]
        else:
            text = text[:p] + text[p + rng.randint(1, 5):]
    return text


@pytest.mark.parametrize("seed", range(4))
def test_chunked_parse_is_the_whole_parse_of_randomly_broken_files(seed):
    rng, cache = random.Random(seed), ChunkCache()
    texts = [p.read_text() for p in STDLIB]
    for _ in range(60):
        text = mutate(rng, rng.choice(texts), rng.randint(0, 8))
        assert parsed(*parse_chunked(text, "/x/a.mat", cache)) == parsed(*parse(text, "/x/a.mat")), text


FIXTURES = sorted((Path(__file__).resolve().parent).rglob("*.mat"))
#: Texts at the edges of the lexer and the table: empty, comments only, CRLF,
#: tabs, no final newline, keywords run into names, deep nesting (E109), a
#: character no terminal takes, a ramp point's parenthesised position.
EDGES = ["", "# only a comment", "\r\n\r\n", "material m {\r\n\ta = 1\r\n}", "materialx = 1", "fnord",
         "material m { a = " + "(" * 300 + "1" + ")" * 300 + " }", "material m { a = " + "-" * 300 + "1 }",
         "material m { \u00e9 = 1 }", "material m { r = ramp(x) { -2: inf (-1): 0.25 } }",
         'import "a.mat"\nfn f(a, b,) = [a, b,]\nmaterial m { output color(front: f(1, 2), back: #aBcDeF) }']


@pytest.mark.parametrize("seed", range(3))
def test_the_fast_parse_is_lark_s_parse(seed, monkeypatch):
    """matc.frontend.fast_parse gives Lark's tree, comments and diagnostics,
    or hands the text to Lark: the stdlib and every fixture, the edge cases,
    randomly broken files, from any first line."""
    import matc.frontend.parser as P
    from matc.frontend.fast_parse import Unclean
    rng = random.Random(seed)
    texts = [p.read_text(encoding="utf-8", errors="replace") for p in STDLIB + FIXTURES]
    cases = (texts + EDGES if seed == 0 else []) + [mutate(rng, rng.choice(texts), rng.randint(1, 6)) for _ in range(80)]
    firsts = [rng.choice([1, 1, 7]) for _ in cases]
    clean = []
    real = P.parse_clean

    def counted(*a):
        got = real(*a)
        clean.append(1)
        return got
    monkeypatch.setattr(P, "parse_clean", counted)
    fast = [parsed(*parse(t, "/x/a.mat", k)) for t, k in zip(cases, firsts)]
    assert len(clean) > (len(texts) if seed == 0 else 5)         # the fast loop did parse most clean texts

    def refuse(*a):
        raise Unclean()
    monkeypatch.setattr(P, "parse_clean", refuse)
    for t, k, got in zip(cases, firsts, fast):
        assert parsed(*parse(t, "/x/a.mat", k)) == got, t
    # the formatter's lexing, comments and white space kept, is Lark's too
    from matc.frontend.fast_parse import lex_all

    def toks(got):
        return [(t.type, str(t), t.start_pos, t.line, t.column, t.end_line, t.end_column, t.end_pos) for t in got]
    lexed = 0
    lark = P._Parser().lark
    for t in cases:
        try:
            fast_toks = toks(lex_all(lark, t))
        except Unclean:
            continue
        lexed += 1
        assert fast_toks == toks(lark.lex(t, dont_ignore=True)), t
    assert lexed > len(cases) // 2


def test_a_broken_declaration_is_parsed_with_what_its_recovery_runs_into():
    # the unclosed '{' is closed by the next 'material': alone, each chunk would say otherwise
    text = "material a {\n  x = 1\nmaterial b { output color(front: 1) }\nfn f(x) = x\n"
    assert parsed(*parse_chunked(text, "a.mat", ChunkCache())) == parsed(*parse(text, "a.mat"))


def key(diags):
    return [(d.code, d.message, d.span, d.notes, d.replacement) for d in diags]


def big(n: int) -> str:
    return "fn tint(x, c) = x * c\nfn spare(x) = x + 1\n\n" + "".join(
        f"material m{i} {{\n    a = tint(light(direct_and_ambient), rgb(0.{i % 10}, 0.5, 0.5))\n"
        f"    unused{i} = 1\n    output color(front: a * 3)\n}}\n\n" for i in range(n))


def test_an_edit_relints_only_the_material_it_touched_and_moves_the_others(tmp_path):
    path, s = str(tmp_path / "big.mat"), Session()
    text = big(30)
    with s.active():
        lsp_lint(text, path)
    assert s.lowered == 30
    # a line inserted into m3: m3 is lowered again, m4.. keep their findings, a line further down
    edited = text.replace("    unused3 = 1\n", "    unused3 = 1\n\n")
    s.chunks.parsed = 0
    with s.active():
        got = lsp_lint(edited, path)
    assert s.lowered == 31 and s.chunks.parsed == 1
    assert key(got) == key(lsp_lint(edited, path))
    assert [d.span.line for d in got if "unused29" in d.message] == [edited.split("\n").index("    unused29 = 1") + 1]
    assert any(" at " in d.message and "W410" == d.code for d in got)      # "blender at L:C" moved too
    # a function no material names changed: nothing is lowered again
    edited = edited.replace("x + 1", "x + 2")
    with s.active():
        got = lsp_lint(edited, path)
    assert s.lowered == 31 and key(got) == key(lsp_lint(edited, path))
    # a function changed: every material that may call it is lowered again
    with s.active():
        got = lsp_lint(edited.replace("x * c", "x * c * 2"), path)
    assert s.lowered == 61 and key(got) == key(lsp_lint(edited.replace("x * c", "x * c * 2"), path))


@pytest.mark.parametrize("settled", [False, True])
def test_what_a_moving_edit_asks_is_told_then_or_between_jobs_alike(tmp_path, settled):
    """A kept material's movable is told by the first edit that moves it, or
    before by settle() (a lint process with no job waiting), the same; a
    settle() told work came does nothing."""
    path, s = str(tmp_path / "big.mat"), Session()
    text = big(12)
    with s.active():
        lsp_lint(text, path)
    s.settle(lambda: True)
    assert all(k.movable is None for k in s._kept[path].values())
    if settled:
        s.settle(lambda: False)
        assert all(k.movable is not None for k in s._kept[path].values())
    edited = text.replace("material m0 {", "\nmaterial m0 {")       # every material a line further down
    with s.active():
        got = lsp_lint(edited, path)
    assert s.lowered == 12 and key(got) == key(lsp_lint(edited, path))


def test_a_format_after_a_lint_lays_out_the_lints_parse_and_parses_nothing(tmp_path):
    from matc.frontend.format import format_source
    from matc.frontend.format_pieces import PieceCache
    from matc.lsp.lint_worker import laid_out
    path, s, cache = str(tmp_path / "big.mat"), Session(), PieceCache()
    text = big(30).replace("x * c", "x*c  # tint").replace("a * 3)\n}\n\n", "a * 3)\n}\n# next\n\n\n")
    text = text.replace("    unused7 = 1\n", "    unused7=1\n\n\n")
    with s.active():
        lsp_lint(text, path)
    s.chunks.parsed = 0
    with s.active():
        got = laid_out(text, path, s.chunks, cache, None)
    assert s.chunks.parsed == 0
    assert "".join(new for _, _, new in got) == format_source(text, path)
    lines = text.split("\n")
    m7 = lines.index("material m7 {") + 1
    with s.active():
        got = laid_out(text, path, s.chunks, cache, [m7 + 1, m7 + 1])
    assert [(a, b) for a, b, _ in got] == [(m7 - 3, lines.index("    unused7=1") + 5)]
    assert "    unused7 = 1\n\n    output" in got[0][2] and s.chunks.parsed == 0
    with s.active():
        assert laid_out(text.replace("a * 3", "a *"), path, s.chunks, cache, None) is None


@pytest.mark.parametrize("seed", range(3))
def test_a_session_lints_random_edit_sequences_as_matc_lint_does(seed, tmp_path):
    rng, s = random.Random(seed), Session()
    path = str(tmp_path / "edited.mat")
    for src in rng.sample(STDLIB, 3):
        text = src.read_text()
        for _ in range(8):
            text = mutate(rng, text, 1)
            with s.active():
                got = api.lint(Source(text, path)).diagnostics
            assert key(got) == key(api.lint(Source(text, path)).diagnostics), text


def test_a_cancelled_session_stops_and_keeps_what_it_had(tmp_path):
    path, s = str(tmp_path / "c.mat"), Session()
    text = big(40)
    with s.active():
        lsp_lint(text, path)
    edited = text.replace("unused", "spare")
    timer = threading.Timer(0.05, s.cancel)
    timer.start()
    with pytest.raises(Cancelled):
        with s.active():
            while True:                 # lints until the cancel lands between two declarations
                s.forget(path)
                lsp_lint(edited, path)
    timer.join()
    with s.active():                    # the next run is not cancelled, and is what lint says
        assert key(lsp_lint(edited, path)) == key(api.lint(Source(edited, path)).diagnostics)
