"""A big document linted in shares, one a lint process (matc.lsp.linting:
_sharers, merged; matc.frontend.chunks.share_of): the findings published are
exactly those of one process's lint of the whole text, those that involve
several declarations too (a function defined twice, an import used by one
share only, a function's finding reached from materials of both shares, an
imported file's finding shown on its import)."""
from __future__ import annotations

import asyncio
import contextlib
from collections import Counter

import pytest

from matc.frontend.chunks import ChunkCache, Unshared
from matc.frontend.format_pieces import format_pieces
from matc.frontend.incremental import Session
from matc.lsp import lint_worker
from matc.lsp.linting import SPLIT_MIN_CHARS, Linters, merged, shareable


def generated(n: int) -> str:
    """n materials after three imports and three functions: lib.mat is used
    by the last material alone, unused.mat and broken.mat (a syntax error) by
    none; tint is defined twice; odd's division by zero is reached from
    materials all through the file."""
    out = ['import "lib.mat"', 'import "unused.mat"', 'import "broken.mat"', "",
           "fn tint(x, c) = x * c", "fn tint(x, c) = x + c", "fn odd(x) = x / 0", ""]
    for i in range(n):
        out += [f"material m{i} {{", '    n = noise(perlin, geometry("map_u", "map_v", "") * 8)']
        if i == n - 1:
            out.append("    h = lift(n)")
        if i % 7 == 3:
            out.append(f"    u{i} = n * 2")
        if i % 11 == 5:
            out += ["    k = odd(n)", f"    q = nope{i} + k"]
        out += [f"    output color(front: tint(n, rgb({i % 10} / 10, 0.5, 0.25)){' * h' if i == n - 1 else ''})",
                "}", "# between two materials", ""]
    return "\n".join(out)


@pytest.fixture
def doc(tmp_path):
    (tmp_path / "lib.mat").write_text("fn lift(x) = x + 1\n")
    (tmp_path / "unused.mat").write_text("fn never(x) = x * 3\n")
    (tmp_path / "broken.mat").write_text("fn lift(x) = x +\nfn used(x) = x\n")
    return str(tmp_path / "doc.mat")


def shares(text: str, path: str, n: int, sessions=None) -> list:
    parts = []
    for k in range(n):
        s = sessions[k] if sessions else Session()
        with s.active():
            s.share = (path, k, n)
            try:
                parts.append(lint_worker.lint_parts(text, path))
            finally:
                s.share = None
    return parts


@pytest.mark.parametrize("n", [2, 3])
def test_the_shares_merged_are_the_whole_files_lint(doc, n):
    text = generated(60)
    whole = lint_worker.lint(text, doc)
    codes = Counter(d.code for d in whole)
    # what holds the shares together is there to be merged
    assert codes["W408"] == 2 and codes["E105"] == 1 and codes["W404"] == 5 and codes["E104"] == 5
    assert any(d.message.startswith("in ") and "broken.mat" in d.message for d in whole)
    parts = shares(text, doc, n)
    assert all(len(here) < len(whole) for here, _ in parts)     # each share lints only its materials
    assert merged(parts) == whole


@pytest.mark.parametrize("errors", [False, True])
def test_suppressions_are_used_or_unused_as_in_the_whole_file(doc, errors):
    """A suppression used in one share is unused in the others (W990 there),
    and a file with errors in one share tells none (W990 is not said there)."""
    text = generated(60).replace("import \"broken.mat\"\n", "").replace('import "unused.mat"\n', "")
    text = text.replace("tint(x, c) = x + c", "tint2(x, c) = x + c")
    # errors in the last share alone: the others have none, and would tell their unused suppressions
    text = "\n".join(x for x in text.split("\n") if "nope" not in x or (errors and "nope49" in x))
    text = text.replace("    u3 = n * 2", "    u3 = n * 2  # matc: ignore[W401]")           # used, first share
    text = text.replace("    u52 = n * 2", "    u52 = n * 2  # matc: ignore[W401, W402]")   # W402 unused, last
    text = text.replace("material m30 {", "material m30 {  # matc: ignore[W404]")          # unused, middle
    whole = lint_worker.lint(text, doc)
    assert ("E104" in {d.code for d in whole}) == errors
    assert sum(d.code == "W990" for d in whole) == (0 if errors else 2)
    for n in (2, 3):
        assert merged(shares(text, doc, n)) == whole


def test_an_edit_lints_each_share_from_what_it_kept_and_a_syntax_error_parses_whole(doc):
    text = generated(60)
    sessions = [Session(), Session()]
    shares(text, doc, 2, sessions)
    edited = text.replace("    output color(front: tint(n, rgb(5 / 10", "    output color(front: tint(n, rgb(7 / 10", 1)
    edited = edited.replace("material m40 {\n", "material m40 {\n    z = 3\n", 1)    # a line more: the rest moves
    before = [s.lowered for s in sessions]
    assert merged(shares(edited, doc, 2, sessions)) == lint_worker.lint(edited, doc)
    # the two materials edited, and those the line more moved over to the other share (share_of: by offset)
    assert sum(s.lowered for s in sessions) - sum(before) <= 4
    broken = edited.replace("material m50 {\n", "material m50 {\n    z = (\n", 1)
    for k in range(2):
        s = Session()
        with s.active(), pytest.raises(Unshared) if k == 1 else contextlib.nullcontext():
            s.share = (doc, k, 2)       # the error is in the second share: the first parses apart
            lint_worker.lint_parts(broken, doc)


_LAYOUT = ('# head\nimport "a.mat"\nimport "b.mat"\n\n\nimport "c.mat"\nmaterial a {\n  output color(front: 1)\n}\n'
           '# c1\n\n# c2\nfn f(x) = x\nmaterial b { output color(front: f(1)) } # t\n\n\nmaterial c {\n'
           ' output color(front: 2)}\n# tail\n')


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("text", [_LAYOUT, generated(30)], ids=["layout", "generated"])
def test_the_shares_pieces_laid_out_are_the_whole_files_layout(text, n):
    def pieces(share=None, lines=None):
        return [(p.first_line, p.last_line, new)
                for p, new in format_pieces(text, "doc.mat", ChunkCache(), None, lines, share)]
    whole = pieces()
    assert sorted(p for k in range(n) for p in pieces((k, n))) == whole
    assert all(len(pieces((k, n))) < len(whole) for k in range(n))
    line = len(text.split("\n")) - 4
    assert sorted(p for k in range(n) for p in pieces((k, n), (line, line))) == pieces(lines=(line, line)) != []
    with pytest.raises(Unshared):       # a declaration after another on its line: laid out whole
        format_pieces(text.replace("\n}\n", "\n} material extra {\n    output color(front: 1)\n}\n", 1), "doc.mat",
                      ChunkCache(), None, None, (0, n))


@pytest.mark.parametrize("odd", ["fn", "material"])
def test_a_declaration_not_at_a_lines_start_is_linted_whole(doc, odd):
    """An indented function is in the chunk of the material before it (the
    other shares would miss it), an indented material in a function's (each
    share would lower it): no share is parsed apart."""
    text = generated(60)
    if odd == "fn":
        text = text.replace("material m41 {", "  fn late(x) = x\nmaterial m41 {", 1)
        text = text.replace("    output color(front: tint(n, rgb(0 / 10", "    output color(front: late(n) * tint(n, rgb(0 / 10", 1)
    else:
        text = text.replace("fn odd(x) = x / 0", "fn odd(x) = x / 0\n  material early {}", 1)
    assert len(lint_worker.lint(text, doc)) > 10        # it lints
    with pytest.raises(Unshared):
        shares(text, doc, 2)


def test_a_material_name_defined_twice_or_not_found_is_linted_whole():
    assert shareable("material a {}\nmaterial b {}\n", "x.mat")
    assert not shareable("material a {}\nmaterial a {}\n", "x.mat")
    assert not shareable("material\n", "x.mat")
    assert not shareable("material a {}\nmaterial b {}\n", "x.vml")


@pytest.mark.slow
def test_a_big_documents_open_is_linted_in_shares_by_the_processes_as_one_lints_it(doc):
    text = generated(400)
    assert len(text) >= SPLIT_MIN_CHARS
    broken = text.replace("material m300 {\n", "material m300 {\n    z = (\n", 1)

    async def run():
        linters = Linters(size=2)
        await linters.warm()
        try:
            opened = await asyncio.wait_for(linters.lint(text, doc, None), 120)
            split = list(linters.split.get(doc, ()))
            laid = await asyncio.wait_for(linters.format(text, doc, None, None), 120)
            assert laid == lint_worker.laid_out(text, doc, ChunkCache(), None, None)
            unsplit = await asyncio.wait_for(linters.lint(broken, doc, None), 120)
            return opened, split, unsplit, dict(linters.split)
        finally:
            procs = [w.proc for w in linters.workers]
            linters.close()
            for proc in procs:      # ended before the loop is: no transport outlives it
                await proc.wait()
    opened, split, unsplit, after = asyncio.run(run())
    assert len(split) == 2
    assert opened == lint_worker.lint(text, doc)
    assert unsplit == lint_worker.lint(broken, doc) and after == {}     # linted whole from then on
