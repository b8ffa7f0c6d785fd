"""``matc lint``, ``matc fmt`` and the front end as a Language Server over
stdio (pygls and lsprotocol).

Lints run in processes of their own (matc.lsp.linting): a newer version or
closing the document kills the stale one, two documents lint at once, and
the server answers meanwhile.  The requests' compiler work (hover, format,
...) runs on one worker thread: the parser keeps per-parse state at module
level, so two parses in this process must never overlap, and the event loop
stays free to read the next message.  Diagnostics are published DEBOUNCE_S
after the last edit, for the version they were computed from (at most
MAX_PUBLISHED of them); a newer edit meanwhile discards them.  A request that
fails answers null (and logs why), and the server goes on.
"""
from __future__ import annotations

import asyncio
import bisect
import functools
import json
import logging
import os
import sys
import traceback
from concurrent.futures import ThreadPoolExecutor
from typing import Optional

from lsprotocol import types as T
from pygls.lsp.server import LanguageServer
from pygls.uris import to_fs_path

from matc.version import __version__
from matc.diagnostics import Severity
from matc.project.fixes import fixes_for, line_starts
from matc.lsp import features as F
from matc.lsp import preview, tokens
from matc.lsp import formatting as formats
from matc.lsp.index import DOCUMENTS, build_index
from matc.lsp.linting import Linters
from matc.lsp.publishing import Published
from matc.lsp.transport import send_text
from matc.lsp.workspace import MAX_WORKSPACE_FILES
from matc.lsp.lint_worker import lint as lint_in_server
from matc.lsp import preview_worker
from matc.frontend import ast as A

#: Seconds between the last edit and the lint it starts: short, since a lint
#: after an edit re-lints only what the edit touched and a stale one stops at
#: its next declaration (matc.lsp.linting).
DEBOUNCE_S = 0.05
#: The most diagnostics published for one document (then one "and N more").
MAX_PUBLISHED = 1000
#: How many one-material states hovers keep (MatcServer.focused).
FOCUSED = 64
#: The open documents' semantic tokens, by declaration (used on the worker thread).
TOKENS = tokens.TokenCache()
_SEVERITY = {Severity.ERROR: T.DiagnosticSeverity.Error, Severity.WARNING: T.DiagnosticSeverity.Warning,
             Severity.NOTE: T.DiagnosticSeverity.Information}
log = logging.getLogger("matc.lsp")


def doc_path(uri: str) -> str:
    """The file a document is (its imports are found beside it); a document
    that is no file (untitled:) is named by its URI."""
    path = to_fs_path(uri) if uri.startswith("file:") else None
    return path or uri


def _over_the_limit(text: str, path: str) -> bool:
    """Whether matc refuses the text (E112, over matc.limits.MAX_TEXT_BYTES):
    the check matc lint makes, so that no request answers what lint refuses."""
    from matc.limits import MAX_TEXT_BYTES
    from matc.system.inputs import Source, read_text
    if len(text) * 4 <= MAX_TEXT_BYTES:     # UTF-8 takes at most 4 bytes a character
        return False
    return read_text(Source(text, path))[0] is None


class State:
    """What the server knows of one open document, for one version."""

    def __init__(self, version, text: str, path: str, whole: bool = True):
        self.version, self.text, self.path = version, text, path
        self.whole = whole                  # False: a material's text alone (MatcServer.focused)
        self.lines = F.Lines(text)
        self.diagnostics: list = []         # matc's, as last published
        self.diagnostics_of = None          # the version they are of
        self.refused = _over_the_limit(text, path)
        self._index = None
        self._loaded = None

    @functools.cached_property
    def uri(self) -> str:
        """The URI of the document's file, as a diagnostic's notes name it (matc.lsp.features.location)."""
        return F.uri_of(self.path)

    @property
    def index(self):
        if self._index is None:
            self._index = build_index(self.text, self.path, self.kept)
        return self._index

    @property
    def kept(self) -> bool:
        """Whether its declarations' parses are kept (an open document's whole text)."""
        return self.whole and self.version is not None

    @property
    def loaded(self):
        if self._loaded is None:
            from matc.frontend.loader import load_source
            from matc.system.deep import run_deep
            self._loaded = run_deep(load_source, self.text, self.path)
        return self._loaded

    def is_source(self) -> bool:
        """Whether the document is matc source (not VML, JSON or bytes, which get diagnostics only)."""
        from matc.system.inputs import kind_by_extension
        return kind_by_extension(self.path) in (None, "mat")


class MatcServer(LanguageServer):
    def __init__(self):
        super().__init__("matc", __version__, text_document_sync_kind=T.TextDocumentSyncKind.Incremental)
        self.worker = ThreadPoolExecutor(1, thread_name_prefix="matc-lsp")
        self.linters = Linters()
        self.pending: dict[str, asyncio.Task] = {}
        self.states: dict[str, State] = {}
        self.focus_cache: dict[tuple, State] = {}   # by (path, text), oldest first
        self.previews = preview.Baker()
        self.sent = Published()

    def state(self, uri: str) -> Optional[State]:
        """The state of the document's current text (made on the worker
        thread); a document never opened is read from its file as matc reads
        any input (None when it cannot be)."""
        if uri in self.open_uris():
            doc = self.workspace.get_text_document(uri)
            version, text = doc.version, doc.source
        elif uri.startswith("file:"):
            from matc.system.inputs import read_text
            version, (text, _) = None, read_text(doc_path(uri))
            if text is None:
                return None
        else:
            return None
        got = self.states.get(uri)
        if got is None or got.version != version or got.text != text:
            got = State(version, text, doc_path(uri))
            if uri in self.states:
                old = self.states[uri]
                got.diagnostics, got.diagnostics_of = old.diagnostics, old.diagnostics_of
            if version is not None:     # a file never opened is read again each time (it may change)
                self.states[uri] = got
        return got

    def focused(self, st: State, line: int) -> State:
        """A state of the text with only the material at ``line`` left
        (matc.lsp.features.focus), for a hover: the last FOCUSED are kept, by
        path and text, so a hover in a material an edit did not touch parses nothing."""
        starts = line_starts(st.text)
        text = F.focus(st.text, starts[min(line, len(starts)) - 1])
        if text is None:
            return st
        key = (st.path, text)           # the path says where its imports are
        got = self.focus_cache.pop(key, None) or State(st.version, text, st.path, whole=False)
        got.diagnostics, got.diagnostics_of, got.version = st.diagnostics, st.diagnostics_of, st.version
        self.focus_cache[key] = got
        while len(self.focus_cache) > FOCUSED:
            self.focus_cache.pop(next(iter(self.focus_cache)))
        return got

    async def on_worker(self, fn, *args):
        return await asyncio.get_running_loop().run_in_executor(self.worker, functools.partial(fn, *args))

    def schedule_lint(self, uri: str, delay: float):
        old = self.pending.pop(uri, None)
        if old is not None:
            old.cancel()
        self.pending[uri] = asyncio.get_running_loop().create_task(self.lint_later(uri, delay))

    async def lint_later(self, uri: str, delay: float):
        try:
            await asyncio.sleep(delay)
            doc = self.workspace.get_text_document(uri)
            version, text = doc.version, doc.source
            # the state the diagnostics are published in, made meanwhile (the
            # worker thread's turn came ~3 ms after a lint on a loaded machine)
            fresh = asyncio.ensure_future(self.on_worker(self._fresh_state, uri))
            diags = await self.linters.lint(text, doc_path(uri), lambda t, p: self.on_worker(lint_in_server, t, p),
                                            functools.partial(self._ahead, fresh, version))
            doc = self.workspace.get_text_document(uri)
            if doc.version != version or uri not in self.open_uris():
                return
            st = await fresh
            if st is None or st.version != version:     # closed or edited meanwhile
                return
            st.diagnostics, st.diagnostics_of = diags, version
            self.publish(uri, st, diags, version)
        except asyncio.CancelledError:
            pass
        except Exception:       # a lint that fails must not end the server
            log_failure(self, "diagnostics")

    def _fresh_state(self, uri: str) -> Optional[State]:
        """A new state of the open document (None once it is closed), made
        anew (an import beside it may have changed) but with the findings
        last published: hovers and code actions made while this lint runs
        still see them."""
        if uri not in self.open_uris():
            return None
        old = self.states.pop(uri, None)
        st = self.state(uri)
        if st is not None and old is not None:
            st.diagnostics, st.diagnostics_of = old.diagnostics, old.diagnostics_of
        return st

    def _ahead(self, fresh, version, diags: list):
        """The JSON forms of a share's findings made while the other shares
        lint (publish uses them: ~3 ms of a 5,000-line file's open)."""
        if not fresh.done() or fresh.cancelled() or fresh.exception() is not None:
            return
        st = fresh.result()
        if st is not None and st.version == version:
            conv = self.protocol._converter
            self.sent.forms_ahead(st.path, diags[:MAX_PUBLISHED], st.lines, lambda d: lsp_json(d, st, conv))

    def publish(self, uri: str, st: State, diags: list, version):
        """publishDiagnostics of ``diags``, made of each one's JSON text
        (kept in self.sent: a lint after an edit changes few) and framed
        here: converting and unstructuring 280 findings anew was ~13 ms,
        and dumping them at each publication ~4 ms more."""
        conv = self.protocol._converter
        shown = self.sent.forms(st.path, diags[:MAX_PUBLISHED], st.lines, lambda d: lsp_json(d, st, conv))
        shown += [json.dumps(conv.unstructure(d, T.Diagnostic)) for d in published(diags, st, more_only=True)]
        send_text(self.protocol, f'{{"jsonrpc": "2.0", "method": "{T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS}", '
                                 f'"params": {{"uri": {json.dumps(uri)}, "diagnostics": [{", ".join(shown)}], '
                                 f'"version": {json.dumps(version)}}}}}')

    def open_uris(self):
        return self.workspace.text_documents.keys()


def published(diags: list, st: State, more_only: bool = False) -> list:
    """The diagnostics sent for a document: the first MAX_PUBLISHED in matc
    lint's order and, past them, one that says how many more there are
    (``more_only``: that one alone, where there is one)."""
    shown = [] if more_only else [to_lsp(d, st) for d in diags[:MAX_PUBLISHED]]
    if len(diags) > MAX_PUBLISHED:
        rest = len(diags) - MAX_PUBLISHED
        first = diags[MAX_PUBLISHED]
        rng = st.lines.range(first.span) if first.span else T.Range(T.Position(0, 0), T.Position(0, 0))
        shown.append(T.Diagnostic(rng, f"and {rest} more finding{'s' * (rest != 1)} (matc lint shows them all)",
                                  severity=T.DiagnosticSeverity.Information, source="matc"))
    return shown


def to_lsp(d, st: State) -> T.Diagnostic:
    rng = st.lines.range(d.span) if d.span else T.Range(T.Position(0, 0), T.Position(0, 0))
    related = [T.DiagnosticRelatedInformation(F.location(n.span, st.path, st.lines), n.message)
               for n in d.notes if n.span is not None]
    return T.Diagnostic(rng, d.message, severity=_SEVERITY[d.level], code=d.code, source="matc",
                        related_information=related or None)


def lsp_json(d, st: State, conv) -> str:
    """The diagnostic's JSON text as publishDiagnostics carries it (``conv``:
    the protocol's converter): where each note is in the document, written
    here, key for key what the converter makes of to_lsp's (a third of the
    time: 278 findings took ~16 ms at a document's open); else through it."""
    if d.span is None or any(n.span is not None and n.span.file != st.path for n in d.notes):
        return json.dumps(conv.unstructure(to_lsp(d, st), T.Diagnostic))
    out = {"range": _range_data(st.lines, d.span), "message": d.message, "severity": _SEVERITY[d.level].value,
           "code": d.code, "source": "matc"}
    related = [{"location": {"uri": st.uri, "range": _range_data(st.lines, n.span)}, "message": n.message}
               for n in d.notes if n.span is not None]
    if related:
        out["relatedInformation"] = related
    return json.dumps(out)


def _range_data(lines: F.Lines, span) -> dict:
    (a, i), (b, j) = lines.place(span.line, span.col), lines.place(span.end_line, span.end_col)
    return {"start": {"line": a, "character": i}, "end": {"line": b, "character": j}}


def log_failure(ls: LanguageServer, what: str):
    """The traceback on standard error; the editor gets one line."""
    log.error("%s failed: %s", what, traceback.format_exc())
    e = sys.exc_info()[1]
    try:
        ls.window_log_message(T.LogMessageParams(T.MessageType.Error, f"matc lsp: {what} failed: "
                                                                      f"{type(e).__name__}: {e}"))
    except Exception:
        pass


server = MatcServer()


def guarded(what: str):
    """A request handler that answers None instead of failing."""
    def wrap(fn):
        @functools.wraps(fn)
        async def run(ls: MatcServer, params):
            try:
                return await fn(ls, params)
            except ValueError as e:         # the client asked for something impossible (a bad new name)
                from pygls.exceptions import JsonRpcInvalidParams
                raise JsonRpcInvalidParams(str(e)) from None
            except Exception:
                log_failure(ls, what)
                return None
        return run
    return wrap


@server.feature(T.INITIALIZED)
async def initialized(ls: MatcServer, params: T.InitializedParams):
    await ls.linters.warm()


@server.feature(T.TEXT_DOCUMENT_DID_OPEN)
async def did_open(ls: MatcServer, params: T.DidOpenTextDocumentParams):
    ls.schedule_lint(params.text_document.uri, 0)


@server.feature(T.TEXT_DOCUMENT_DID_CHANGE)
async def did_change(ls: MatcServer, params: T.DidChangeTextDocumentParams):
    ls.schedule_lint(params.text_document.uri, DEBOUNCE_S)


@server.feature(T.TEXT_DOCUMENT_DID_SAVE)
async def did_save(ls: MatcServer, params: T.DidSaveTextDocumentParams):
    ls.schedule_lint(params.text_document.uri, 0)    # an import beside it may have changed too


@server.feature(T.TEXT_DOCUMENT_DID_CLOSE)
async def did_close(ls: MatcServer, params: T.DidCloseTextDocumentParams):
    uri = params.text_document.uri
    task = ls.pending.pop(uri, None)
    if task is not None:
        task.cancel()
    ls.states.pop(uri, None)
    ls.sent.forget(doc_path(uri))
    ls.linters.forget(doc_path(uri))
    for cache in (DOCUMENTS, formats.PIECES, TOKENS):
        ls.worker.submit(cache.forget, doc_path(uri))     # on the thread that uses them
    ls.text_document_publish_diagnostics(T.PublishDiagnosticsParams(uri, []))


def _source_state(ls: MatcServer, uri: str):
    """The state requests work on: None (they answer null) for a document
    that cannot be read, is over matc's size limit, or is no matc source."""
    st = ls.state(uri)
    return st if st is not None and not st.refused and st.is_source() else None


def _at(st: State, pos: T.Position):
    return st.lines.column(pos)


@server.feature(T.TEXT_DOCUMENT_HOVER)
@guarded("hover")
async def hover(ls: MatcServer, params: T.HoverParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        if st is None:
            return None
        line, col = _at(st, params.position)
        st = ls.focused(st, line)
        occ = st.index.at(line, col)
        loaded = st.loaded if occ is not None and occ.symbol is not None and occ.symbol.kind == "binding" else None
        # findings of an older text are at positions of that text: left out
        diags = st.diagnostics if st.diagnostics_of == st.version else ()
        got = F.hover(st.index, st.lines, line, col, loaded, diags)
        if occ is not None and occ.symbol is not None and occ.symbol.kind == "material":
            got = preview.with_image(got, st.path, occ.symbol.name, st.text)     # st: the material's text alone
        return got
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_CODE_LENS, T.CodeLensOptions(resolve_provider=False))
@guarded("codeLens")
async def code_lens(ls: MatcServer, params: T.CodeLensParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and preview.code_lenses(st.index, st.lines, params.text_document.uri)
    return await ls.on_worker(work)


@server.command(preview.COMMAND)
async def bake_preview(ls: MatcServer, *args):
    """matc.bakePreview(uri, material): the material's preview, baked into
    the cache (matc.lsp.preview); {"uri", "path"} of the PNG, or null and a
    message that says why there is none."""
    if len(args) != 2 or not all(isinstance(a, str) for a in args):
        from pygls.exceptions import JsonRpcInvalidParams
        raise JsonRpcInvalidParams(f"{preview.COMMAND} takes a document's URI and a material's name")
    uri, name = args

    def material_text():
        st = _source_state(ls, uri)
        items = st.index.module.items if st is not None and st.index.module else ()
        decl = next((i for i in items if isinstance(i, A.MaterialDecl) and i.name == name), None)
        return decl and (st.path, ls.focused(st, decl.name_span.line).text)
    try:
        found = await ls.on_worker(material_text)
        if found is None:
            out, problem = None, f"{uri} has no material '{name}'"
        else:
            out, problem = await ls.previews.bake(found[1], found[0], name,
                                                  lambda job: ls.on_worker(preview_worker.bake, job))
    except Exception as e:          # whatever it was, the user is told and the server goes on
        log_failure(ls, "bakePreview")
        out, problem = None, f"{type(e).__name__}: {e}"
    if out is None:
        ls.window_show_message(T.ShowMessageParams(T.MessageType.Error, f"matc: no preview of '{name}': {problem}"))
        return None
    ls.window_show_message(T.ShowMessageParams(T.MessageType.Info, f"matc: preview of '{name}' written to {out}"))
    return {"uri": F.uri_of(str(out)), "path": str(out)}


@server.feature(T.TEXT_DOCUMENT_DEFINITION)
@guarded("definition")
async def definition(ls: MatcServer, params: T.DefinitionParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.definition(st.index, st.lines, *_at(st, params.position))
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_REFERENCES)
@guarded("references")
async def references(ls: MatcServer, params: T.ReferenceParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.references(st.index, st.lines, *_at(st, params.position),
                                   params.context.include_declaration, lambda: _workspace_texts(ls))
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_PREPARE_RENAME)
@guarded("prepareRename")
async def prepare_rename(ls: MatcServer, params: T.PrepareRenameParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        if st is None:
            return None
        line, col = _at(st, params.position)
        sym = F.rename_target(st.index, line, col)
        return st.lines.range(st.index.at(line, col).span) if sym else None
    return await ls.on_worker(work)


def _workspace_texts(ls: MatcServer):
    """(path, text) of the open .mat documents (as edited), then of the other
    .mat files under the workspace folders, read from disk."""
    open_paths = []
    for uri in list(ls.open_uris()):
        path = doc_path(uri)
        if path and path.endswith(".mat"):
            open_paths.append(path)
            yield path, ls.workspace.get_text_document(uri).source
    roots = [doc_path(f.uri) for f in ls.workspace.folders.values()] or \
        ([ls.workspace.root_path] if ls.workspace.root_path else [])
    opened = {os.path.realpath(p) for p in open_paths}
    yield from F.from_disk(p for p in F.project_files([r for r in roots if r], MAX_WORKSPACE_FILES)
                            if os.path.realpath(p) not in opened)


@server.feature(T.TEXT_DOCUMENT_RENAME)
@guarded("rename")
async def rename(ls: MatcServer, params: T.RenameParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.rename(st.index, st.lines, params.text_document.uri, *_at(st, params.position),
                               params.new_name, lambda: _workspace_texts(ls))
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_COMPLETION, T.CompletionOptions(trigger_characters=["(", ",", ":", '"', " "]))
@guarded("completion")
async def completion(ls: MatcServer, params: T.CompletionParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        if st is None:
            return None
        line, col = _at(st, params.position)
        offset = line_starts(st.text)[line - 1] + col - 1 if line - 1 < len(st.lines.lines) else len(st.text)
        return T.CompletionList(is_incomplete=False, items=F.completion(st.index, st.text, offset, line, col))
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
@guarded("documentSymbol")
async def document_symbol(ls: MatcServer, params: T.DocumentSymbolParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.document_symbols(st.index, st.lines)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_DOCUMENT_COLOR)
@guarded("documentColor")
async def document_color(ls: MatcServer, params: T.DocumentColorParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.document_colors(st.text)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_COLOR_PRESENTATION)
@guarded("colorPresentation")
async def color_presentation(ls: MatcServer, params: T.ColorPresentationParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.color_presentations(st.text, params.range, params.color)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_FOLDING_RANGE)
@guarded("foldingRange")
async def folding_range(ls: MatcServer, params: T.FoldingRangeParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        return st and F.folding_ranges(st.index)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_INLAY_HINT, T.InlayHintOptions(resolve_provider=False))
@guarded("inlayHint")
async def inlay_hint(ls: MatcServer, params: T.InlayHintParams):
    def work():
        from matc.lsp.hints import inlay_hints
        st = _source_state(ls, params.text_document.uri)
        if st is None:
            return None
        first, last = params.range.start.line + 1, params.range.end.line + 1
        return inlay_hints(st.text, st.lines, st.path, first, last, lambda line: ls.focused(st, line).loaded)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_SEMANTIC_TOKENS_FULL, tokens.LEGEND)
@guarded("semanticTokens")
async def semantic_tokens(ls: MatcServer, params: T.SemanticTokensParams):
    def work():
        st = _source_state(ls, params.text_document.uri)
        if st is None:
            return None
        return (TOKENS if st.kept else tokens.TokenCache()).tokens(st.path, st.text)
    return await ls.on_worker(work)


@server.feature(T.TEXT_DOCUMENT_FORMATTING)
@guarded("formatting")
async def formatting(ls: MatcServer, params: T.DocumentFormattingParams):
    return await _format(ls, params.text_document.uri, None)


@server.feature(T.TEXT_DOCUMENT_RANGE_FORMATTING)
@guarded("rangeFormatting")
async def range_formatting(ls: MatcServer, params: T.DocumentRangeFormattingParams):
    return await _format(ls, params.text_document.uri, formats.lines_of(params.range.start.line, params.range.end.line))


@server.feature(T.TEXT_DOCUMENT_ON_TYPE_FORMATTING,
                T.DocumentOnTypeFormattingOptions(first_trigger_character=formats.ON_TYPE))
@guarded("onTypeFormatting")
async def on_type_formatting(ls: MatcServer, params: T.DocumentOnTypeFormattingParams):
    return await _format(ls, params.text_document.uri, formats.lines_of(params.position.line, params.position.line))


async def _format(ls: MatcServer, uri: str, lines):
    """The edits of the lines (all: None) of the document, laid out by the
    lint process that has its parse (an open one), or on the worker thread."""
    st = await ls.on_worker(_source_state, ls, uri)
    if st is None:
        return None
    if not st.kept:
        return await ls.on_worker(lambda: formats.edits(st, formats.in_server(st, lines)))
    got = await ls.linters.format(st.text, st.path, lines, lambda *_: ls.on_worker(formats.in_server, st, lines))
    return formats.edits(st, got)


def _whole(st: State) -> T.Range:
    last = st.lines.lines[-1]
    return T.Range(T.Position(0, 0), st.lines.position(len(st.lines.lines), len(last) + 1))


def _edit_range(st: State, starts, a: int, b: int) -> T.Range:
    def pos(off):
        i = bisect.bisect_right(starts, off) - 1
        return st.lines.position(i + 1, off - starts[i] + 1)
    return T.Range(pos(a), pos(b))


def _overlaps(r: T.Range, s: T.Range) -> bool:
    return (r.start.line, r.start.character) <= (s.end.line, s.end.character) and \
        (s.start.line, s.start.character) <= (r.end.line, r.end.character)


@server.feature(T.TEXT_DOCUMENT_CODE_ACTION, T.CodeActionOptions(
    code_action_kinds=[T.CodeActionKind.QuickFix, T.CodeActionKind.SourceFixAll]))
@guarded("codeAction")
async def code_action(ls: MatcServer, params: T.CodeActionParams):
    def work():
        uri = params.text_document.uri
        st = _source_state(ls, uri)
        if st is None:
            return None
        fixes = fixes_for(st.diagnostics, st.text, st.path, st.index.module)
        starts = line_starts(st.text)
        actions = []
        for fx in fixes:
            lsp_diag = to_lsp(fx.diagnostic, st)
            if not _overlaps(lsp_diag.range, params.range):
                continue
            edits = [T.TextEdit(_edit_range(st, starts, e.start, e.end), e.new) for e in fx.edits]
            actions.append(T.CodeAction(fx.title, kind=T.CodeActionKind.QuickFix, diagnostics=[lsp_diag],
                                        is_preferred=True, edit=T.WorkspaceEdit(changes={uri: edits})))
        if fixes:
            from matc.project.fixes import apply_edits
            new = apply_edits(st.text, [e for fx in fixes for e in fx.edits])
            actions.append(T.CodeAction("Fix all matc findings", kind=T.CodeActionKind.SourceFixAll,
                                        edit=T.WorkspaceEdit(changes={uri: [T.TextEdit(_whole(st), new)]})))
        only = params.context.only
        if only:
            actions = [a for a in actions if any(a.kind == k or a.kind.startswith(k + ".") for k in only)]
        return actions
    return await ls.on_worker(work)


def serve() -> None:
    """Answer the client on standard input and output until it says exit.
    The protocol gets its own handle on standard output (the server closes
    it at exit) and sys.stdout goes to standard error meanwhile, so that
    nothing printed by accident corrupts a message.  Messages are read by
    matc.lsp.framing (pygls's reader goes silent at the first bad frame).
    The process ends with os._exit: a lint still running on the worker, or
    the reader blocked on standard input, must not keep it alive."""
    from pygls.io_ import StdoutWriter
    from matc.lsp.framing import FrameReader
    from matc.lsp.transport import pump
    from matc.system import collector
    collector.tune()                # the server's modules are loaded by now
    out = os.fdopen(os.dup(sys.__stdout__.fileno()), "wb", buffering=0)
    saved, sys.stdout = sys.stdout, sys.stderr
    code = 1
    try:
        server.protocol.set_writer(StdoutWriter(out))
        # not asyncio.run: its clean-up waits for the tasks it cancels and the
        # executors' threads, and nothing needs cleaning before os._exit
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        code = loop.run_until_complete(pump(server, FrameReader(sys.stdin.buffer)))
    except BrokenPipeError:
        log.error("the client closed its end of the connection")
    finally:
        sys.stdout = saved
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
    os._exit(code)
