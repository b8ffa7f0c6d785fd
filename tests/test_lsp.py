"""matc lsp end to end: a real client (pytest-lsp) starts `python -m matc lsp`
and talks to it over stdio."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

pytest_lsp = pytest.importorskip("pytest_lsp")
from lsprotocol import types as T  # noqa: E402
from pygls.uris import from_fs_path, to_fs_path  # noqa: E402
from pytest_lsp import ClientServerConfig, LanguageClient  # noqa: E402

import matc  # noqa: E402
from matc.frontend.format import format_source  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.asyncio(loop_scope="module")

LIB = "fn tint(x, c) = x * c\n"
MAIN = '''import "lib.mat"

# a comment
# and another
material m {
    uv = geometry("map_u", "map_v", "")
    n = noise(perlin, uv * 8)
    k = rgb(0.5, 0.25, 1) * 2
    lit = tint(n, light(direct_and_ambient, falloff: 0.1))
    output color(front: lit * k, back: lit)
}
'''


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("lsp")
    (d / "lib.mat").write_text(LIB)
    (d / "main.mat").write_text(MAIN)
    return d


@pytest_lsp.fixture(scope="module", params=["visual-studio-code", "neovim"], config=ClientServerConfig(
    server_command=[sys.executable, "-m", "matc", "lsp"],
    server_env={**os.environ, "PYTHONPATH": str(ROOT)}))
async def client(request, lsp_client: LanguageClient):
    _record_published(lsp_client)
    # what real editors say they support: pytest-lsp checks every answer against it
    caps = pytest_lsp.client_capabilities(request.param)
    got = await lsp_client.initialize_session(T.InitializeParams(capabilities=caps))
    # matc's positions are UTF-16, whatever the client would prefer (Neovim offers UTF-8 first)
    assert got.capabilities.position_encoding in (None, T.PositionEncodingKind.Utf16)
    assert got.capabilities.document_range_formatting_provider
    assert got.capabilities.document_on_type_formatting_provider.first_trigger_character == "}"
    yield
    await lsp_client.shutdown_session()


def uri(path: Path) -> str:
    return from_fs_path(str(path))


WAIT_S = 60


def _record_published(client: LanguageClient) -> None:
    """Keep every publishDiagnostics the client receives, in order, in
    ``client.published``.  pytest-lsp's wait_for_notification resolves one
    waiter per method and drops what arrives while none waits: two
    notifications read in one go lost the second, and a test waiting for it
    hung the suite."""
    client.published = []
    handle = client.protocol._handle_notification

    def recording(method, params):
        if method == T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS:
            client.published.append(params)
        handle(method, params)
    client.protocol._handle_notification = recording


async def next_published(client: LanguageClient):
    """The oldest publishDiagnostics not yet taken (a test failure after WAIT_S)."""
    import asyncio
    deadline = asyncio.get_running_loop().time() + WAIT_S
    while not client.published:
        assert asyncio.get_running_loop().time() < deadline, f"no diagnostics published in {WAIT_S} s"
        await asyncio.sleep(0.01)
    return client.published.pop(0)


async def diagnostics(client: LanguageClient, doc: str, version: int) -> list:
    """The diagnostics published for ``doc`` at ``version`` (what was published before them is passed over)."""
    while True:
        got = await next_published(client)
        if got.uri == doc and got.version == version:
            return got.diagnostics


async def open_doc(client, path: Path, text: str, version: int = 1) -> list:
    doc = uri(path)
    client.text_document_did_open(T.DidOpenTextDocumentParams(T.TextDocumentItem(doc, "matc", version, text)))
    return await diagnostics(client, doc, version)


def edit(client, doc: str, version: int, start, end, new: str):
    client.text_document_did_change(T.DidChangeTextDocumentParams(
        T.VersionedTextDocumentIdentifier(version=version, uri=doc),
        [T.TextDocumentContentChangePartial(range=T.Range(T.Position(*start), T.Position(*end)), text=new)]))


def at(line: int, char: int, doc: str):
    return dict(text_document=T.TextDocumentIdentifier(doc), position=T.Position(line, char))


def lint_codes(text: str, path: Path):
    return [(d.code, d.message, d.span.line - 1, d.span.col - 1)
            for d in matc.lint(matc.Source(text, str(path))).diagnostics]


@pytest.mark.slow
async def test_diagnostics_are_matc_lints_and_follow_edits(client, workdir):
    path = workdir / "edit.mat"
    text = MAIN.replace("lit * k", "lit * kk").replace("perlin", "perlni")
    got = await open_doc(client, path, text)
    assert [(d.code, d.message, d.range.start.line, d.range.start.character) for d in got] == \
        lint_codes(text, path)
    assert "E111" in {d.code for d in got}
    # Fix one word by an incremental edit: what is left is what lint says of the new text.
    line = text.split("\n").index("    n = noise(perlni, uv * 8)")
    edit(client, uri(path), 2, (line, 14), (line, 20), "perlin")
    got = await diagnostics(client, uri(path), 2)
    fixed = text.replace("perlni", "perlin")
    assert [(d.code, d.message, d.range.start.line, d.range.start.character) for d in got] == \
        lint_codes(fixed, path)
    (e104,) = [d for d in got if d.code == "E104"]       # warnings come alongside errors
    kk = fixed.split("\n")[9]
    assert e104.range == T.Range(T.Position(9, kk.index("kk")), T.Position(9, kk.index("kk") + 2))


async def test_syntax_errors_mid_edit_and_recovery(client, workdir):
    path = workdir / "typing.mat"
    got = await open_doc(client, path, "material m {\n    a = rgb(1, 0, 0\n    output color(front: a)\n}\n")
    assert got and got[0].code == "E100"
    # The server keeps answering requests on a file that does not parse.
    hov = await client.text_document_hover_async(T.HoverParams(**at(1, 9, uri(path))))
    assert hov is not None and "rgb" in hov.contents.value
    edit(client, uri(path), 2, (1, 19), (1, 19), ")")
    assert list(await diagnostics(client, uri(path), 2)) == []


async def test_formatting_is_matc_fmt(client, workdir):
    path = workdir / "fmt.mat"
    text = "material m{a=rgb(1,0,0)\noutput color(front:a)}\n"
    await open_doc(client, path, text)
    edits = await client.text_document_formatting_async(T.DocumentFormattingParams(
        T.TextDocumentIdentifier(uri(path)), T.FormattingOptions(4, True)))
    assert len(edits) == 1 and edits[0].new_text == format_source(text, str(path))
    assert edits[0].range.start == T.Position(0, 0)


def _applied(text: str, edits) -> str:
    """The text with the edits (sorted, apart, in lines of ASCII) made."""
    starts = [0] + [i + 1 for i, c in enumerate(text) if c == "\n"]

    def off(p):
        return starts[p.line] + p.character if p.line < len(starts) else len(text)
    for e in sorted(edits, key=lambda e: (e.range.start.line, e.range.start.character), reverse=True):
        text = text[:off(e.range.start)] + e.new_text + text[off(e.range.end):]
    return text


async def test_formatting_a_file_of_materials_and_comments_is_matc_fmt_edit_by_edit(client, workdir):
    path = workdir / "many.mat"
    text = ("# header\n\nfn tint(x, c) = x*c  # after tint\n\n# about m0\nmaterial m0 {\n    a = 1\n"
            "    output color(front: a)\n}\n" + "".join(
                f"\n# about m{i}\n\nmaterial m{i} {{\n    a = tint({i}, 2)  # on a\n\n\n    # above the output\n"
                f"    output color(front: a)\n}}\n" for i in range(1, 6)) + "# footer\n")
    text = text.replace("tint(3, 2)", "tint( 3,2 )")       # two pieces laid out differently, the rest as they are
    await open_doc(client, path, text)
    doc = T.TextDocumentIdentifier(uri(path))
    edits = await client.text_document_formatting_async(T.DocumentFormattingParams(doc, T.FormattingOptions(4, True)))
    whole = format_source(text, str(path))
    assert _applied(text, edits) == whole
    # one edit per declaration that changes (tint's x*c, each of m1..m5's blank lines), none for m0
    assert [(e.range.start.line, e.range.end.line) for e in edits] == [(0, 3)] + [(9 + 10 * i, 19 + 10 * i)
                                                                              for i in range(4)] + [(49, 60)]
    edit(client, uri(path), 2, (0, 0), (text.count("\n"), 0), whole)
    assert list(await client.text_document_formatting_async(
        T.DocumentFormattingParams(doc, T.FormattingOptions(4, True)))) == []


async def test_range_and_on_type_formatting_are_matc_fmt_of_the_range(client, workdir):
    path = workdir / "ranged.mat"
    text = ('import "lib.mat"\nimport "lib2.mat"\n\n# on tint\nfn tint(x) = x * 2\n\n\n'
            "material a{x=1\noutput color(front:x)}\n# on b\nmaterial b{y=tint(2)\n\n\n  output color(front:y)}\n"
            "\nmaterial c {\n    z = 3\n    output color(front: z)\n}\n# the end\n")
    await open_doc(client, path, text)
    doc = T.TextDocumentIdentifier(uri(path))
    whole = format_source(text, str(path))
    # the range of material b's second line: b (its comment above it too) is laid out, nothing else
    edits = await client.text_document_range_formatting_async(T.DocumentRangeFormattingParams(
        doc, T.Range(T.Position(11, 0), T.Position(11, 1)), T.FormattingOptions(4, True)))
    assert [(e.range.start.line, e.range.end.line) for e in edits] == [(9, 14)]
    b_first, b_last = whole.index("# on b"), whole.index("material c")
    assert edits[0].new_text == "\n" + whole[b_first:b_last].rstrip("\n") + "\n"
    # a range over every line is the whole format; a formatted material gets no edit
    edits = await client.text_document_range_formatting_async(T.DocumentRangeFormattingParams(
        doc, T.Range(T.Position(0, 0), T.Position(20, 0)), T.FormattingOptions(4, True)))
    assert _applied(text, edits) == whole
    assert [e.range.start.line for e in edits] == [5, 9]
    # '}' typed at the end of material a lays out material a
    edits = await client.text_document_on_type_formatting_async(T.DocumentOnTypeFormattingParams(
        doc, T.Position(8, 22), "}", T.FormattingOptions(4, True)))
    assert [(e.range.start.line, e.range.end.line) for e in edits] == [(5, 9)]
    assert _applied(text, edits).startswith(whole[:whole.index("# on b")].rstrip("\n") + "\n# on b\nmaterial b{")
    # text that does not parse: no answer, as for the whole document
    edit(client, uri(path), 2, (16, 8), (16, 9), "")
    assert await client.text_document_range_formatting_async(T.DocumentRangeFormattingParams(
        doc, T.Range(T.Position(16, 0), T.Position(16, 1)), T.FormattingOptions(4, True))) is None


async def test_hover(client, workdir):
    path = workdir / "main.mat"
    await open_doc(client, path, MAIN)
    doc = uri(path)
    lines = MAIN.split("\n")
    noise_line = next(i for i, s in enumerate(lines) if "noise(" in s)
    hov = await client.text_document_hover_async(T.HoverParams(**at(noise_line, 9, doc)))
    text = hov.contents.value
    assert "noise fragment" in text and "perlin_signed" in text and "`mapping`" in text
    falloff = lines.index("    lit = tint(n, light(direct_and_ambient, falloff: 0.1))")
    hov = await client.text_document_hover_async(T.HoverParams(**at(falloff, 46, doc)))
    assert "in [0, 1]" in hov.contents.value           # the range the validator enforces
    k_line = next(i for i, s in enumerate(lines) if s.startswith("    k ="))
    hov = await client.text_document_hover_async(T.HoverParams(**at(k_line, 4, doc)))
    assert "constant value: `rgb(1.0, 0.5, 2.0)`" in hov.contents.value
    hov = await client.text_document_hover_async(T.HoverParams(**at(noise_line, 4, doc)))
    assert "`map_u`" in hov.contents.value and "`map_v`" in hov.contents.value
    assert "proven range: `[0, 1]`" in hov.contents.value     # perlin's, what the range analysis proves
    # what it lowers to: noise and the uv * 8 product (its own), and uv's geometry (another binding's)
    assert "lowers to 4 fragments (3 of its own): blender, color, geometry, noise" in hov.contents.value
    hov = await client.text_document_hover_async(T.HoverParams(**at(falloff, 12, doc)))
    assert "fn tint(x, c)" in hov.contents.value and "lib.mat" in hov.contents.value
    out = lines.index("    output color(front: lit * k, back: lit)")
    hov = await client.text_document_hover_async(T.HoverParams(**at(out, 12, doc)))
    assert "output `color`" in hov.contents.value and "`back`" in hov.contents.value
    hov = await client.text_document_hover_async(T.HoverParams(**at(noise_line, 15, doc)))
    assert "noise value 0" in hov.contents.value            # an enum word


async def test_inlay_hints_give_each_binding_its_proven_range(client, workdir):
    path = workdir / "hints.mat"
    text = MAIN + "\nmaterial second {\n    half = rgb(0.5, 0.25, 1) * light(direct)\n    output color(front: half)\n}\n"
    await open_doc(client, path, text)
    lines = text.split("\n")
    got = await client.text_document_inlay_hint_async(T.InlayHintParams(
        T.TextDocumentIdentifier(uri(path)), T.Range(T.Position(0, 0), T.Position(len(lines), 0))))
    hints = {(h.position.line, h.position.character): h.label for h in got}
    n_line = next(i for i, s in enumerate(lines) if s.startswith("    n = noise("))
    half = next(i for i, s in enumerate(lines) if s.startswith("    half ="))
    assert hints[(n_line, 5)] == ": [0, 1]"
    assert hints[(half, 8)] == ": ([0, 0.4], [0, 0.2], [0, 0.8])"     # direct light is at most 0.8 by default
    # a range of lines: the hints there only
    got = await client.text_document_inlay_hint_async(T.InlayHintParams(
        T.TextDocumentIdentifier(uri(path)), T.Range(T.Position(half, 0), T.Position(half + 1, 0))))
    assert [(h.position.line, h.label) for h in got] == [(half, ": ([0, 0.4], [0, 0.2], [0, 0.8])")]


async def test_inlay_hints_give_each_approximation_its_measured_error(client, workdir):
    """A call lowered to ramps that approximate it gets the error the fit
    measured, as its N121 note says it; an exact one (floor) gets none."""
    path = workdir / "approx.mat"
    text = ("fn wave(x) = sin(x)\nmaterial a {\n    n = noise(perlin, view())\n"
            "    s = sin(n * 4) + floor(n * 3) + wave(n)\n    output color(front: pow(n, 2.2) * s)\n}\n")
    await open_doc(client, path, text)
    notes = [d for d in matc.lint(matc.Source(text, str(path))).diagnostics if d.code == "N121"]
    errors = {(d.span.end_line - 1, d.span.end_col - 1): d.message.split("max error ")[1].split(" ")[0]
              for d in notes}
    assert len(errors) == 3             # sin(n * 4), pow(n, 2.2) and wave's sin(x)
    got = await client.text_document_inlay_hint_async(T.InlayHintParams(
        T.TextDocumentIdentifier(uri(path)), T.Range(T.Position(0, 0), T.Position(7, 0))))
    shown = {(h.position.line, h.position.character): h.label for h in got if h.label.startswith("≈")}
    assert shown == {at: f"≈ ±{e}" for at, e in errors.items()}
    lines = text.split("\n")
    hov = await client.text_document_hover_async(T.HoverParams(**at(3, 4, uri(path))))
    assert f"`sin()` ≈ ±{errors[(3, lines[3].index('sin(n * 4)') + 10)]}" in hov.contents.value


async def test_semantic_tokens_say_what_each_word_is(client, workdir):
    from matc.lsp.tokens import MODIFIERS, TYPES
    path = workdir / "tokens.mat"
    text = ("fn f(x) = x * 2\n\nmaterial m { # 😀 é\n    a = f(light(direct, falloff: 0.1)) + #ff0000\n"
            "    output color(front: a)\n}\n")
    await open_doc(client, path, text)

    async def words(text):
        got = await client.text_document_semantic_tokens_full_async(T.SemanticTokensParams(
            T.TextDocumentIdentifier(uri(path))))
        out, line, start, lines = {}, 0, 0, text.split("\n")
        for k in range(0, len(got.data), 5):
            dl, ds, length, kind, mods = got.data[k:k + 5]
            line, start = line + dl, (start + ds if dl == 0 else ds)
            units = lines[line].encode("utf-16-le")
            word = units[2 * start:2 * (start + length)].decode("utf-16-le")
            out[(line, word)] = (TYPES[kind], {m for i, m in enumerate(MODIFIERS) if mods >> i & 1})
        return out
    got = await words(text)
    assert got[(0, "fn")] == ("keyword", set()) and got[(0, "f")] == ("function", {"declaration"})
    assert got[(2, "m")] == ("class", {"declaration"}) and got[(2, "# 😀 é")] == ("comment", set())
    assert got[(3, "light")] == ("function", {"defaultLibrary"}) and got[(3, "f")] == ("function", set())
    assert got[(3, "direct")] == ("enumMember", {"defaultLibrary"}) and got[(3, "falloff")] == ("property", set())
    assert got[(3, "#ff0000")] == ("number", set()) and got[(3, "a")] == ("variable", {"declaration"})
    assert got[(4, "front")] == ("property", set()) and got[(4, "a")] == ("variable", set())
    # after an edit above it, the words below are where they now are
    edit(client, uri(path), 2, (1, 0), (1, 0), "\n# 𝄞\n")
    moved = await words(text := text.replace("\n\n", "\n\n# 𝄞\n\n", 1))
    assert moved[(5, "light")] == ("function", {"defaultLibrary"}) and moved[(2, "# 𝄞")] == ("comment", set())


async def test_hover_at_an_error_shows_it_and_what_was_meant(client, workdir):
    path = workdir / "wrong.mat"
    lines = ["material w {", "    l = light(direct_and_ambient, fallof: 0.1)", "    output color(front: l * nope)", "}"]
    got = await open_doc(client, path, "\n".join(lines) + "\n")
    assert {d.code for d in got} >= {"E104"}
    hov = await client.text_document_hover_async(T.HoverParams(**at(1, lines[1].index("fallof") + 2, uri(path))))
    assert hov is not None and "fallof" in hov.contents.value and "meant:" in hov.contents.value
    assert "normal_falloff" in hov.contents.value.split("meant:")[1]
    hov = await client.text_document_hover_async(T.HoverParams(**at(2, lines[2].index("nope") + 1, uri(path))))
    assert hov is not None and "**E104**" in hov.contents.value and "'nope' is not defined" in hov.contents.value


async def test_a_hover_on_one_material_alone_says_what_it_says_on_the_whole_file(workdir):
    """The server answers a hover from the text with the other materials
    blanked out (matc.lsp.features.focus): the same answer at every place."""
    from matc.frontend.loader import load_source
    from matc.lsp import features as F
    from matc.lsp.index import build_index
    path = str(workdir / "main.mat")
    text = MAIN + "material other {\n    q = rgb(0.5, 0.5, 0.5)\n    output color(front: q)\n}\n"
    lines = F.Lines(text)
    full = (build_index(text, path), load_source(text, path))
    parts, seen = {}, 0
    for line, s in enumerate(text.split("\n"), 1):
        for col in range(1, len(s) + 1):
            offset = sum(len(x) + 1 for x in text.split("\n")[:line - 1]) + col - 1
            focused = F.focus(text, offset)
            if focused is None:
                continue
            assert focused.count("\n") == text.count("\n")
            if focused not in parts:
                parts[focused] = (build_index(focused, path), load_source(focused, path))
            part = parts[focused]
            want, got = (F.hover(ix, lines, line, col, ld) for ix, ld in (full, part))
            assert (want and want.contents.value) == (got and got.contents.value), (line, col)
            seen += want is not None
    assert seen > 100


async def test_random_edits_leave_the_server_with_the_clients_text(client, workdir):
    """Incremental edits at random UTF-16 positions, astral characters and
    new lines included: the server's formatting and diagnostics are matc
    fmt's and matc lint's of the client's text."""
    import random
    rng = random.Random(25)
    path, doc = workdir / "fuzz.mat", uri(workdir / "fuzz.mat")
    text = "# é😀 start\nmaterial z {\n    a = rgb(1, 0, 0)\n    # 𝄞 note\n    output color(front: a)\n}\n"
    await open_doc(client, path, text)

    def units(s: str) -> int:
        return len(s.encode("utf-16-le")) // 2

    version = 1
    for version in range(2, 46):
        if version % 10 == 0:           # now and then a whole-document change, which also adds or removes an error
            text = text.replace("front: a)", "front: a * nope)") if "nope" not in text else \
                text.replace("a * nope", "a")
            client.text_document_did_change(T.DidChangeTextDocumentParams(
                T.VersionedTextDocumentIdentifier(version=version, uri=doc),
                [T.TextDocumentContentChangeWholeDocument(text=text)]))
            continue
        lines = text.split("\n")
        n = rng.choice([k for k, s in enumerate(lines) if s.lstrip().startswith("#")])
        line = lines[n]
        lo = line.index("#") + 1
        i = rng.randint(lo, len(line))
        j = rng.randint(i, min(len(line), i + 3))
        new = rng.choice(["", "x", "😀", "é", "𝄞ab", " ", "\n# 😀", "\n    #"])
        edit(client, doc, version, (n, units(line[:i])), (n, units(line[:j])), new)
        lines[n] = line[:i] + new + line[j:]
        text = "\n".join(lines)
    got = await diagnostics(client, doc, version)
    assert [(d.code, d.message, d.range.start.line, d.range.start.character) for d in got] == \
        lint_codes(text, path)
    edits = await client.text_document_formatting_async(T.DocumentFormattingParams(
        T.TextDocumentIdentifier(doc), T.FormattingOptions(4, True)))
    assert (edits[0].new_text if edits else text) == format_source(text, str(path))


#: Edits of the random-edit fuzz below: MATC_LSP_FUZZ_EDITS=2000 for a longer run by hand.
FUZZ_EDITS = int(os.environ.get("MATC_LSP_FUZZ_EDITS", "36"))


async def test_random_edits_anywhere_give_matc_lints_of_the_clients_text(client, workdir):
    """Inserts and deletes at random UTF-16 positions of a file of several
    materials (code, not only comments: declarations break and mend, lines
    come and go, astral characters split nothing): every few edits the
    published diagnostics are matc lint's of the client's text, and so the
    server's kept declarations (matc.frontend.incremental) are never stale."""
    import random
    rng = random.Random(2025)
    path, doc = workdir / "fuzz_any.mat", uri(workdir / "fuzz_any.mat")
    text = "fn tint(x, c) = x * c\n\n" + "".join(
        f"material q{i} {{\n    # 😀 {i}\n    a = tint(light(direct), rgb(0.{i}, 0.5, 0.5))\n"
        f"    b = a * 3\n    output color(front: b)\n}}\n\n" for i in range(6))
    await open_doc(client, path, text)
    pieces = ["", "x", "😀", "𝄞", "\n", "\n\n", "}", "{", "(", ")", " ", "1", ",", "material m {", "nope",
              "\nfn g(y) = y\n", "# c", "a"]
    version = 1
    for version in range(2, FUZZ_EDITS + 2):
        i = rng.randint(0, len(text))          # a code point: 😀 is two UTF-16 units, never split
        j = min(len(text), i + rng.choice([0, 0, 1, 2, 5]))
        new = rng.choice(pieces)
        start, end = _position(text, i), _position(text, j)
        edit(client, doc, version, start, end, new)
        text = text[:i] + new + text[j:]
        if version % 6 == 0:
            got = await diagnostics(client, doc, version)
            assert [(d.code, d.message, d.range.start.line, d.range.start.character) for d in got] == \
                _lint_utf16(text, path), (version, text)


def _position(text: str, i: int) -> tuple[int, int]:
    """The (line, UTF-16 character) of the string index ``i``."""
    line = text.count("\n", 0, i)
    start = text.rfind("\n", 0, i) + 1
    return line, len(text[start:i].encode("utf-16-le")) // 2


def _lint_utf16(text: str, path: Path):
    lines = text.split("\n")
    return [(d.code, d.message, d.span.line - 1, len(lines[d.span.line - 1][:d.span.col - 1].encode("utf-16-le")) // 2)
            for d in matc.lint(matc.Source(text, str(path))).diagnostics][:1000]


async def test_only_the_newest_version_is_published(client, workdir):
    path = workdir / "fast.mat"
    doc = uri(path)
    seen = []
    await open_doc(client, path, "material f {\n    output color(front: a)\n}\n")
    for v, name in ((2, "b"), (3, "c"), (4, "light()")):    # typed faster than the debounce
        edit(client, doc, v, (1, 24), (1, 24 + (1 if v == 2 else len("b"))), name)
    while True:
        got = await next_published(client)
        if got.uri == doc:
            seen.append(got.version)
            if got.version == 4:
                break
    # versions only grow (a lint of an older text is never published after a newer one)
    assert seen == sorted(seen) and list(got.diagnostics) == []


async def test_definition_and_references(client, workdir):
    path = workdir / "main.mat"
    await open_doc(client, path, MAIN, version=3)
    doc = uri(path)
    lines = MAIN.split("\n")
    out = lines.index("    output color(front: lit * k, back: lit)")
    got = await client.text_document_definition_async(T.DefinitionParams(**at(out, 24, doc)))
    lit_line = next(i for i, s in enumerate(lines) if s.startswith("    lit ="))
    assert got[0].uri == doc and got[0].range.start == T.Position(lit_line, 4)
    # a function from another file
    got = await client.text_document_definition_async(T.DefinitionParams(**at(lit_line, 11, doc)))
    assert got[0].uri == uri(workdir / "lib.mat") and got[0].range.start == T.Position(0, 3)
    # an import: the file it reads
    got = await client.text_document_definition_async(T.DefinitionParams(**at(0, 9, doc)))
    assert got[0].uri == uri(workdir / "lib.mat")
    refs = await client.text_document_references_async(T.ReferenceParams(
        context=T.ReferenceContext(include_declaration=True), **at(out, 24, doc)))
    assert sorted((r.range.start.line, r.range.start.character) for r in refs) == \
        [(lit_line, 4), (out, 24), (out, lines[out].rindex("lit"))]


async def test_definition_into_the_stdlib(client, workdir):
    std = sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))
    fn_file, fn = next((p, line.split()[1].split("(")[0]) for p in std for line in p.read_text().split("\n")
                       if line.startswith("fn "))
    path = workdir / "std.mat"
    text = f'import "{fn_file.name}"\nmaterial s {{\n    output color(front: {fn}('
    text += "".join(", " * (i > 0) + "view()" for i in range(_arity(fn_file, fn))) + "))\n}\n"
    await open_doc(client, path, text)
    got = await client.text_document_definition_async(T.DefinitionParams(**at(2, 24, uri(path))))
    assert got and Path(got[0].uri).name == fn_file.name


async def test_a_documents_own_configuration_gives_its_import_path(client, workdir):
    # the server's directory has no matc.toml; the document's has, and its import-path holds shades.mat
    (workdir / "shared").mkdir(exist_ok=True)
    (workdir / "shared" / "shades.mat").write_text("fn shade(x) = x * 0.5\n")
    (workdir / "proj").mkdir(exist_ok=True)
    (workdir / "proj" / "matc.toml").write_text('import-path = ["../shared"]\nignore = ["W401"]\n')
    path = workdir / "proj" / "uses.mat"
    text = 'import "shades.mat"\nmaterial s {\n    x = 1\n    output color(front: shade(rgb(1, 1, 1)))\n}\n'
    got = await open_doc(client, path, text)
    assert [d.code for d in got] == []          # no E103, and W401 ignored as the file's configuration says
    got = await client.text_document_definition_async(T.DefinitionParams(**at(3, 24, uri(path))))
    assert got and Path(got[0].uri).name == "shades.mat"


def _arity(path: Path, fn: str) -> int:
    head = next(line for line in path.read_text().split("\n") if line.startswith(f"fn {fn}("))
    inside = head.split("(", 1)[1].split(")", 1)[0]
    return len([p for p in inside.split(",") if p.strip()])


async def test_rename_binding_and_function(client, workdir):
    path = workdir / "rename.mat"
    text = "fn f(x) = x * 2\nmaterial r {\n    a = rgb(1, 0, 0)\n    b = f(a) + a\n    output color(front: f(b))\n}\n"
    await open_doc(client, path, text)
    doc = uri(path)
    got = await client.text_document_rename_async(T.RenameParams(new_name="base", **at(2, 4, doc)))
    spots = sorted((e.range.start.line, e.range.start.character) for e in got.changes[doc])
    assert spots == [(2, 4), (3, 10), (3, 15)]
    got = await client.text_document_rename_async(T.RenameParams(new_name="twice", **at(4, 24, doc)))
    assert sorted((e.range.start.line, e.range.start.character) for e in got.changes[doc]) == \
        [(0, 3), (3, 8), (4, 24)]
    # a parameter renames inside its function, and where a call names it
    text = "fn f(x) = x * 2\nmaterial r {\n    output color(front: f(x: view()) + x)\n}\n"
    await open_doc(client, path, text, version=5)
    got = await client.text_document_rename_async(T.RenameParams(new_name="y", **at(0, 5, doc)))
    assert sorted((e.range.start.line, e.range.start.character) for e in got.changes[doc]) == \
        [(0, 5), (0, 10), (2, 26)]
    # a new name that is taken, or means something already, is refused (an error response, not a crash)
    text = "fn f(x, y) = x * y\nmaterial r {\n    a = rgb(1, 0, 0)\n    b = a * inf\n    output color(front: f(a, b))\n}\n"
    await open_doc(client, path, text, version=6)
    for new_name, where, why in (("b", (2, 4), "already bound in material 'r'"), ("inf", (2, 4), "a constant"),
                                 ("y", (0, 5), "already a parameter in function 'f'"), ("9a", (2, 4), "not a name"),
                                 ("material", (2, 4), "a word of the language"), ("light", (0, 3), "word")):
        with pytest.raises(Exception, match=why):
            await client.text_document_rename_async(T.RenameParams(new_name=new_name, **at(*where, doc)))
    got = await client.text_document_rename_async(T.RenameParams(new_name="c", **at(2, 4, doc)))
    assert len(got.changes[doc]) == 3           # and the server goes on


async def test_rename_a_function_across_the_files_that_use_it(client, tmp_path):
    """A function is renamed where it is defined (another file, read from disk)
    and in every open file that imports and uses it; a stdlib function is not
    the project's to rename."""
    (tmp_path / "glow.mat").write_text("fn glow(x) = x * 2\n")
    a_text = 'import "glow.mat"\nmaterial a {\n    output color(front: glow(view()) + glow(rgb(1, 0, 0)))\n}\n'
    b_text = 'import "glow.mat"\nimport "common.mat"\nmaterial b {\n    output color(front: glow(turbulence(view())))\n}\n'
    for name, text in (("a.mat", a_text), ("b.mat", b_text)):
        (tmp_path / name).write_text(text)
        await open_doc(client, tmp_path / name, text)
    a, b = uri(tmp_path / "a.mat"), uri(tmp_path / "b.mat")
    got = await client.text_document_rename_async(T.RenameParams(new_name="shine", **at(2, 24, a)))
    spots = {u: sorted((e.range.start.line, e.range.start.character) for e in es) for u, es in got.changes.items()}
    assert spots == {a: [(2, 24), (2, 39)], b: [(3, 24)], uri(tmp_path / "glow.mat"): [(0, 3)]}
    assert all(e.new_text == "shine" for es in got.changes.values() for e in es)
    turbulence = b_text.split("\n")[3].index("turbulence")
    assert await client.text_document_rename_async(T.RenameParams(new_name="t", **at(3, turbulence, b))) is None


async def test_references_and_rename_reach_every_file_of_the_workspace_that_imports_the_function(client, tmp_path):
    """Files of the workspace folders never opened are read from disk: those
    that import the function's file (directly or through another) are in its
    references and its rename; a file with a function of the same name of its
    own, and hidden folders, are not."""
    files = {"glow.mat": "fn glow(x) = x * 2\n",
             "a.mat": 'import "glow.mat"\nmaterial a {\n    output color(front: glow(view()))\n}\n',
             "c.mat": 'import "glow.mat"\nimport "common.mat"\nmaterial c {\n'
                          '    output color(front: turbulence(glow(view())))\n}\n',
             "mid.mat": 'import "glow.mat"\nfn twice(x) = glow(glow(x))\n',
             "d.mat": 'import "mid.mat"\nmaterial d {\n    output color(front: twice(view()) + glow(view()))\n}\n',
             "own.mat": 'fn glow(x) = x\nmaterial e {\n    output color(front: glow(view()))\n}\n',
             ".hidden/h.mat": 'import "../glow.mat"\nmaterial h {\n    output color(front: glow(view()))\n}\n'}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(text)
    folder = T.WorkspaceFolder(uri(tmp_path), "w")
    client.workspace_did_change_workspace_folders(T.DidChangeWorkspaceFoldersParams(
        T.WorkspaceFoldersChangeEvent(added=[folder], removed=[])))
    try:
        a = uri(tmp_path / "a.mat")
        await open_doc(client, tmp_path / "a.mat", files["a.mat"])
        refs = await client.text_document_references_async(T.ReferenceParams(
            context=T.ReferenceContext(include_declaration=True), **at(2, 24, a)))
        want = {"a.mat": [(2, 24)], "glow.mat": [(0, 3)], "c.mat": [(3, 35)], "mid.mat": [(1, 14), (1, 19)],
                "d.mat": [(2, 40)]}
        assert _by_file(refs, tmp_path, lambda r: r.range) == want
        refs = await client.text_document_references_async(T.ReferenceParams(
            context=T.ReferenceContext(include_declaration=False), **at(2, 24, a)))
        assert _by_file(refs, tmp_path, lambda r: r.range) == {k: v for k, v in want.items() if k != "glow.mat"}
        got = await client.text_document_rename_async(T.RenameParams(new_name="shine", **at(2, 24, a)))
        edits = [T.Location(u, e.range) for u, es in got.changes.items() for e in es]
        assert _by_file(edits, tmp_path, lambda r: r.range) == want
        # a name a file the rename edits already has (c.mat imports common.mat's turbulence): refused
        with pytest.raises(Exception, match="'turbulence' is already a function"):
            await client.text_document_rename_async(T.RenameParams(new_name="turbulence", **at(2, 24, a)))
    finally:
        client.workspace_did_change_workspace_folders(T.DidChangeWorkspaceFoldersParams(
            T.WorkspaceFoldersChangeEvent(added=[], removed=[folder])))


async def test_the_workspace_scan_is_bounded_and_parses_only_the_files_that_name_the_function(tmp_path,
                                                                                             monkeypatch):
    from matc.lsp import features as F, workspace
    from matc.lsp.index import build_index
    for k in range(4):
        (tmp_path / f"f{k}.mat").write_text("")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "h.mat").write_text("")
    assert [Path(p).name for p in F.project_files([str(tmp_path)], 3)] == ["f0.mat", "f1.mat", "f2.mat"]
    text = "fn glow(x) = x\nmaterial m {\n    output color(front: glow(view()))\n}\n"
    (tmp_path / "main.mat").write_text(text)
    index = build_index(text, str(tmp_path / "main.mat"))
    parsed = []
    monkeypatch.setattr(workspace, "build_index", lambda t, p: parsed.append(p) or build_index(t, p))
    texts = [(str(tmp_path / "main.mat"), text), (str(tmp_path / "other.mat"), "material o { a = view() }\n"),
             (str(tmp_path / "glowing.mat"), "material g { glowing = view() }\n"),
             (str(tmp_path / "uses.mat"), 'import "main.mat"\nmaterial u { output color(front: glow(view())) }\n')]
    got = list(workspace.uses_elsewhere(index.functions["glow"], index, texts))
    assert [(Path(p).name, [(s.line, s.col) for s in spans]) for p, _, _, spans in got] == [("uses.mat", [(2, 34)])]
    assert parsed == [str(tmp_path / "uses.mat")]   # the others do not name glow; this file is not read again


def _by_file(locations, root: Path, rng) -> dict:
    out: dict = {}
    for loc in locations:
        name = Path(to_fs_path(loc.uri)).relative_to(root).as_posix()
        out.setdefault(name, []).append((rng(loc).start.line, rng(loc).start.character))
    return {k: sorted(v) for k, v in out.items()}


async def test_completion(client, workdir):
    path = workdir / "complete.mat"
    text = 'material c {\n    n = noise(\n    g = geometry("ma\n    l = light(type: \n    x = \n}\n'
    await open_doc(client, path, text)
    doc = uri(path)

    async def labels(line, char):
        got = await client.text_document_completion_async(T.CompletionParams(**at(line, char, doc)))
        return [i.label for i in sorted(got.items, key=lambda i: i.sort_text)]

    got = await labels(1, 14)
    assert got[:8] == sorted(got[:8]) and set(got[:8]) == {"perlin", "perlin_zero_to_one", "perlin_signed",
                                                            "perlin_minus_one_to_one", "point", "point_zero_to_one",
                                                            "point_signed", "point_minus_one_to_one"}
    assert "type:" in got and "mapping:" in got
    assert set(await labels(2, 20)) == {"vertex", "map_u", "map_v", "color_r", "color_g", "color_b", "normal"}
    assert (await labels(3, 20))[:3] == ["ambient", "back", "back_ambient"]
    names = await labels(4, 8)
    assert {"noise", "rgb", "ramp", "n", "g", "l", "inf", "nan"} <= set(names)
    items = (await client.text_document_completion_async(T.CompletionParams(**at(4, 8, doc)))).items
    rgb = next(i for i in items if i.label == "rgb")
    assert rgb.detail == "rgb(red, green, blue)"
    std = [i for i in items if i.detail and " from " in i.detail]
    assert std and std[0].additional_text_edits[0].new_text.startswith('import "')


async def test_completion_leaves_out_the_arguments_given(client, workdir):
    """By position, by keyword and by an alias (falloff: is normal_falloff:), after the cursor too."""
    path = workdir / "given.mat"
    lines = ["material g {", "    a = light(direct_and_ambient, )", "    b = light(falloff: 0.1, )",
             "    r = ramp(a, mode: smooth, )", "    c = light(, falloff: rgb(1, 0, 0))", "    output color(front: a)", "}"]
    await open_doc(client, path, "\n".join(lines) + "\n")

    async def offered(line, char):
        got = await client.text_document_completion_async(T.CompletionParams(**at(line, char, uri(path))))
        return {i.label for i in got.items if i.label.endswith(":")}

    got = await offered(1, lines[1].index(", )") + 2)
    assert "type:" not in got and "normal_falloff:" in got
    got = await offered(2, lines[2].index(", )") + 2)
    assert "normal_falloff:" not in got and "type:" in got
    assert await offered(3, lines[3].index(", )") + 2) == {"channel:"}
    got = await offered(4, lines[4].index("(,") + 1)
    assert "normal_falloff:" not in got and "type:" in got


async def test_symbols_and_folding(client, workdir):
    path = workdir / "main.mat"
    await open_doc(client, path, MAIN, version=4)
    doc = uri(path)
    syms = await client.text_document_document_symbol_async(T.DocumentSymbolParams(T.TextDocumentIdentifier(doc)))
    assert [s.name for s in syms] == ["lib.mat", "m"]
    assert [c.name for c in syms[1].children] == ["uv", "n", "k", "lit", "color"]
    folds = await client.text_document_folding_range_async(T.FoldingRangeParams(T.TextDocumentIdentifier(doc)))
    assert (4, 10) in [(f.start_line, f.end_line) for f in folds]
    assert any(f.kind == T.FoldingRangeKind.Comment and (f.start_line, f.end_line) == (2, 3) for f in folds)


async def test_code_actions_fix_what_lint_fix_fixes(client, workdir):
    path = workdir / "fixme.mat"
    text = "material q {\n    unused = rgb(1, 0, 0)\n    l = light(direct_and_ambeint)\n    output color(front: l)\n}\n"
    got = await open_doc(client, path, text)
    assert {d.code for d in got} == {"E111", "W401"}     # the unused binding, alongside the error
    doc = uri(path)
    err = next(d for d in got if d.code == "E111")
    actions = await client.text_document_code_action_async(T.CodeActionParams(
        T.TextDocumentIdentifier(doc), err.range, T.CodeActionContext(diagnostics=[err])))
    quick = [a for a in actions if a.kind == T.CodeActionKind.QuickFix]
    assert [a.title for a in quick] == ["Replace 'direct_and_ambeint' with 'direct_and_ambient'"]
    (e,) = quick[0].edit.changes[doc]
    assert e.new_text == "direct_and_ambient" and e.range.start == T.Position(2, 14)
    # once the error is gone, the unused binding is all that is left, and its fix removes it
    edit(client, doc, 2, (2, 14), (2, 32), "direct_and_ambient")
    got = await diagnostics(client, doc, 2)
    assert [d.code for d in got] == ["W401"]
    actions = await client.text_document_code_action_async(T.CodeActionParams(
        T.TextDocumentIdentifier(doc), got[0].range, T.CodeActionContext(diagnostics=got)))
    (e,) = actions[0].edit.changes[doc]
    assert actions[0].title == "Remove unused binding 'unused'"
    assert (e.range.start, e.range.end, e.new_text) == (T.Position(1, 0), T.Position(2, 0), "")


async def test_a_failing_request_does_not_end_the_server(client, workdir):
    missing = uri(workdir / "never-opened" / "nothing.mat")
    # positions past the end, documents never opened: answered, not fatal
    await client.text_document_hover_async(T.HoverParams(**at(10 ** 6, 10 ** 6, missing)))
    await client.text_document_completion_async(T.CompletionParams(**at(10 ** 6, 3, missing)))
    assert await client.text_document_hover_async(T.HoverParams(**at(0, 0, missing))) is None
    assert await client.text_document_formatting_async(T.DocumentFormattingParams(
        T.TextDocumentIdentifier(missing), T.FormattingOptions(4, True))) is None
    assert not [m.message for m in client.log_messages if "Traceback" in m.message or "failed" in m.message]
    path = workdir / "alive.mat"
    got = await open_doc(client, path, "material a { output color(front: nowhere) }\n")
    assert [d.code for d in got] == ["E104"]


async def test_vml_documents_get_diagnostics(client, workdir):
    path = workdir / "bad.vml"
    got = await open_doc(client, path, "<vml><node id=\"n1\" type=\"material\"><fragment_color id=\"f1\">")
    assert "E600" in {d.code for d in got}


async def test_positions_count_utf16_code_units(client, workdir):
    path = workdir / "wide.mat"
    line = '    b = geometry("é😀", "", "") * a * nope'
    text = f"material w {{\n    a = view()\n{line}\n    output color(front: b)\n}}\n"
    got = await open_doc(client, path, text)
    # '😀' is one character for matc and two UTF-16 code units for the protocol
    assert [(d.code, d.range.start.character) for d in got] == [("E104", line.index("nope") + 1)]
    defn = await client.text_document_definition_async(T.DefinitionParams(**at(2, line.index(" a ") + 2, uri(path))))
    assert defn[0].range.start == T.Position(1, 4)


async def test_findings_in_an_import_show_on_the_import(client, workdir):
    (workdir / "broken_lib.mat").write_text("fn half(x) = x / \n")
    path = workdir / "uses_broken.mat"
    text = 'import "broken_lib.mat"\nmaterial u {\n    output color(front: light())\n}\n'
    got = await open_doc(client, path, text)
    assert got and all(d.range.start == T.Position(0, 7) for d in got)
    (e100,) = [d for d in got if d.code == "E100"]
    assert e100.message.startswith("in ") and "broken_lib.mat:2:1: unexpected" in e100.message
    assert e100.related_information[0].location.uri == uri(workdir / "broken_lib.mat")


async def test_two_lint_requests_do_not_see_each_other_s_state(tmp_path):
    """Each request of the language server's lint worker is a run of its own:
    no text or input file of one stays behind for the next (the worker lives
    as long as the editor)."""
    from contextvars import Context

    from matc.lsp.lint_worker import lint
    from matc.report import source_of
    from matc.system import run_state

    def requests():
        a = lint("material a { output color(front: nowhere) }\n", str(tmp_path / "a.mat"))
        assert run_state.current() is None and source_of(str(tmp_path / "a.mat")) is None
        b = lint("material b { output color(front: 1) }\n", str(tmp_path / "b.mat"))
        assert run_state.current() is None and source_of(str(tmp_path / "a.mat")) is None
        return a, b
    a, b = Context().run(requests)
    assert [d.code for d in a] == ["E104"] and b == []


@pytest.mark.slow
async def test_a_big_document_linted_in_shares_is_matc_lints_and_fmts_and_after_a_syntax_error_too(client, workdir):
    """Over matc.lsp.linting.SPLIT_MIN_CHARS: opened, formatted and edited in
    a share a lint process; then a syntax error, and it is linted whole."""
    from matc.lsp.linting import SPLIT_MIN_CHARS
    path = workdir / "big.mat"
    text = 'import "lib.mat"\n\n' + "".join(
        f"# on m{i}\nmaterial m{i} {{\n    a = tint(rgb({i % 10} / 10, 0.5, 1), 0.5)\n    u{i} = 1\n"
        f"    output color(front: a{f' * nope{i}' if i % 97 == 5 else ''})\n}}\n\n" for i in range(500))
    # one to lay out in each half
    text = text.replace("    u7 = 1", "    u7=1").replace("    u450 = 1", "u450  =   1").rstrip("\n") + "\n"
    assert len(text) >= SPLIT_MIN_CHARS
    doc = uri(path)

    def seen(got):
        return [(d.code, d.message, d.range.start.line, d.range.start.character) for d in got]
    assert seen(await open_doc(client, path, text)) == lint_codes(text, path)
    edits = await client.text_document_formatting_async(T.DocumentFormattingParams(
        T.TextDocumentIdentifier(doc), T.FormattingOptions(4, True)))
    assert _applied(text, edits) == format_source(text, str(path)) and len(edits) == 2
    line = text.split("\n").index("material m250 {")
    edit(client, doc, 2, (line + 1, 0), (line + 1, 0), "    extra = nope\n")
    text = text.replace("material m250 {\n", "material m250 {\n    extra = nope\n")
    assert seen(await diagnostics(client, doc, 2)) == lint_codes(text, path)
    line = text.split("\n").index("material m400 {")
    edit(client, doc, 3, (line + 1, 0), (line + 1, 0), "    broken = (\n")
    text = text.replace("material m400 {\n", "material m400 {\n    broken = (\n")
    got = seen(await diagnostics(client, doc, 3))
    assert got == lint_codes(text, path) and "E100" in {c for c, *_ in got}
    client.text_document_did_close(T.DidCloseTextDocumentParams(T.TextDocumentIdentifier(doc)))
