"""matc.lsp.publishing: the JSON forms kept between versions are those a
conversion of the new text makes, also where an edit moved a finding's line
or changed the UTF-16 width of the text before it."""
from __future__ import annotations

import matc
from pygls.protocol import default_converter

from matc.lsp.publishing import Published
from matc.lsp.server import State, lsp_json

PATH = "/tmp/publishing.mat"
TEXT = ('material a {\n    # 😀\n    b = geometry("ab", "", "") * nope\n    output color(front: b)\n}\n\n'
        "material c {\n    d = rgb(1, 0, 0)\n    x = 2\n    output color(front: d * also_nope)\n}\n")


def _fresh(text: str) -> tuple[list, list]:
    """The text's diagnostics, and their JSON forms converted anew."""
    diags = matc.lint(matc.Source(text, PATH)).diagnostics
    st, conv = State(1, text, PATH), default_converter()
    return diags, [lsp_json(d, st, conv) for d in diags]


def _kept(sent: Published, text: str) -> list:
    diags, _ = _fresh(text)
    st, conv = State(1, text, PATH), default_converter()
    return sent.forms(PATH, diags, st.lines, lambda d: lsp_json(d, st, conv))


def test_kept_forms_follow_edits_that_move_lines_and_columns():
    sent = Published()
    # a line above added; the finding's column the same but the UTF-16 width before it not; a line removed
    edits = [TEXT, "\n\n" + TEXT, TEXT.replace('"ab"', '"😀x"'), TEXT.replace("    x = 2\n", ""), TEXT]
    for text in edits:
        got = _kept(sent, text)
        assert got == _fresh(text)[1], text
    assert len(got) >= 3        # errors in both materials and a W400: something to keep


def test_an_unchanged_finding_is_not_converted_again():
    sent, calls = Published(), []
    _kept(sent, TEXT)
    diags, want = _fresh(TEXT + "\n")
    st, conv = State(1, TEXT + "\n", PATH), default_converter()
    got = sent.forms(PATH, diags, st.lines, lambda d: calls.append(d) or lsp_json(d, st, conv))
    assert got == want and calls == []


def test_a_memo_makes_only_what_the_last_call_did_not_have():
    from matc.lsp.publishing import Memo
    memo, made = Memo(), []
    assert memo.of("p", ["a", "b"], lambda x: made.append(x) or x.upper()) == ["A", "B"]
    assert memo.of("p", ["b", "c", "b"], lambda x: made.append(x) or x.upper()) == ["B", "C", "B"]
    assert memo.of("p", ["a"], lambda x: made.append(x) or x.upper()) == ["A"]    # "a" was not in the last call
    assert made == ["a", "b", "c", "a"]
    memo.forget("p")
    assert memo.of("p", ["c"], lambda x: made.append(x) or x.upper()) == ["C"] and made[-1] == "c"


def test_what_a_memo_made_ahead_is_used_by_its_next_call_alone():
    from matc.lsp.publishing import Memo
    memo, made = Memo(), []
    memo.of("p", ["a"], lambda x: made.append(x) or x.upper())
    memo.ahead("p", ["a", "b", "c"], lambda x: made.append(x) or x.upper())    # "a" is the last call's
    assert made == ["a", "b", "c"]
    assert memo.of("p", ["c", "a", "d"], lambda x: made.append(x) or x.upper()) == ["C", "A", "D"]
    assert made == ["a", "b", "c", "d"]
    # "b", made ahead but not used by that call, is not kept; nor is what was made ahead of a forgotten path
    assert memo.of("p", ["b"], lambda x: made.append(x) or x.upper()) == ["B"] and made[-1] == "b"
    memo.ahead("p", ["e"], lambda x: made.append(x) or x.upper())
    memo.forget("p")
    assert memo.of("p", ["e"], lambda x: made.append(x) or x.upper()) == ["E"] and made[-2:] == ["e", "e"]


def test_forms_made_ahead_are_the_forms_of_the_published_text():
    sent = Published()
    diags, want = _fresh(TEXT)
    st, conv = State(1, TEXT, PATH), default_converter()
    sent.forms_ahead(PATH, diags[:2], st.lines, lambda d: lsp_json(d, st, conv))
    calls = []
    got = sent.forms(PATH, diags, st.lines, lambda d: calls.append(d) or lsp_json(d, st, conv))
    assert got == want and calls == diags[2:]


def test_a_findings_json_written_directly_is_the_converters_form_of_it(tmp_path):
    """lsp_json writes a finding whose notes are all in the document itself;
    it is what the protocol's converter makes of to_lsp's, key for key."""
    import json

    from lsprotocol import types as T

    from matc.lsp.lint_worker import lint
    from matc.lsp.server import to_lsp
    (tmp_path / "lib.mat").write_text("fn half(x) = x / 0\nfn broken(x) = x +\n")
    text = 'import "lib.mat"\n' + TEXT + "material e {\n    t = half(2) * 😀\n    output color(front: rgb(3, 0, 0))\n}\n"
    path = str(tmp_path / "doc.mat")
    diags = lint(text, path)
    st, conv = State(1, text, path), default_converter()
    written = [d for d in diags if all(n.span is None or n.span.file == path for n in d.notes)]
    assert any(d.notes for d in written) and len(written) < len(diags)   # notes here, and one in lib.mat
    assert [lsp_json(d, st, conv) for d in diags] == \
        [json.dumps(conv.unstructure(to_lsp(d, st), T.Diagnostic)) for d in diags]


def test_a_lints_fresh_state_keeps_the_findings_last_published_until_its_own_come():
    """The state a lint publishes in is made at the lint's start (on the
    worker thread, meanwhile): hovers and code actions in that time, a save's
    re-lint of the same version say, still see the findings last published."""
    from lsprotocol import types as T
    from matc.lsp.server import MatcServer
    ls = MatcServer()
    # pygls's initialize makes the workspace before it yields to matc's own handler
    next(ls.protocol.lsp_initialize(T.InitializeParams(capabilities=T.ClientCapabilities())), None)
    uri = "file://" + PATH
    ls.workspace.put_text_document(T.TextDocumentItem(uri, "matc", 3, TEXT))
    old = ls.state(uri)
    old.diagnostics, old.diagnostics_of = ["a finding"], 3
    st = ls._fresh_state(uri)
    assert st is not old and st.text == TEXT and ls.state(uri) is st      # made anew: an import may have changed
    assert (st.diagnostics, st.diagnostics_of) == (["a finding"], 3)
    ls.workspace.remove_text_document(uri)
    assert ls._fresh_state(uri) is None
