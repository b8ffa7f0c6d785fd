"""The process that lints for the language server: ``python -m
matc.lsp.lint_worker`` reads one JSON line per document text on standard
input and answers one JSON line of its diagnostics (see main).

Linting in processes of their own is what lets the server lint two documents
at once and answer a hover or a shutdown meanwhile (the parser's state is per
process, and a lint holds no lock the server needs).  A process keeps what
it analysed of each document, so stale work is stopped by a message, at the
next declaration, not by killing the process (the server kills it only when
it does not stop soon).  It formats a document too (the "format" job), from
the parse its last lint of that text kept.
"""
from __future__ import annotations

import bisect
import dataclasses
import json
import os
import re
import sys

from matc.diagnostics import Diagnostic, Replacement
from matc.project.cache import diagnostic_data, diagnostic_of_data, span_data, span_of_data

_IMPORT = re.compile(r'^[ \t]*import[ \t]+("[^"\n]*")', re.M)


def encode(d: Diagnostic) -> dict:
    """A diagnostic as JSON data: the lint cache's form, and its fix."""
    out = diagnostic_data(d)
    if d.replacement is not None:
        out["r"] = [span_data(d.replacement.span), d.replacement.text]
    return out


def decode(v: dict) -> Diagnostic:
    d = diagnostic_of_data(v)
    if v.get("r"):
        d = dataclasses.replace(d, replacement=Replacement(span_of_data(v["r"][0]), v["r"][1]))
    return d


def lint(text: str, path: str) -> list:
    """matc lint's diagnostics of the text; one in an imported file is shown
    on the import that reads it (its message says where, a note points there)."""
    here, elsewhere = lint_parts(text, path)
    return here + elsewhere


def lint_parts(text: str, path: str) -> tuple[list, list]:
    """lint's diagnostics in two lists: those in the file, in matc lint's
    order, and those shown on its imports, in the order of where they are."""
    from matc import api
    from matc.system.inputs import Source
    res = api.lint(Source(text, path))
    here, elsewhere = [], []
    for d in res.diagnostics:       # one pass: a 100,000-finding file is linted in linear time
        (here if d.span is None or d.span.file == path else elsewhere).append(d)
    return here, _on_imports(elsewhere, text, path) if elsewhere else []


def _on_imports(diags, text: str, path: str) -> list:
    from matc.display import display_path
    from matc.diagnostics import Note
    from matc.project.fixes import line_starts
    from matc.frontend.loader import resolve_import
    from matc.project.config import import_path_for
    from matc.ir.fragments import Span
    starts = line_starts(text)
    imports = {}
    first = None
    for m in _IMPORT.finditer(text):
        line = bisect.bisect_right(starts, m.start(1)) - 1
        col = m.start(1) - starts[line] + 1
        target, _ = resolve_import(m.group(1)[1:-1], path, import_path_for(path))
        span = Span(path, line + 1, col, line + 1, col + len(m.group(1)))
        first = first or span
        imports.setdefault(os.path.realpath(target) if target else None, span)
    if first is None:
        return []
    out = []
    for d in diags:
        span = imports.get(os.path.realpath(d.span.file), first)
        out.append(dataclasses.replace(d, message=f"in {display_path(d.span.file)}:{d.span.line}:{d.span.col}: "
                                                  f"{d.message}", span=span, notes=(Note("here", d.span),)))
    return out


def laid_out(text: str, path: str, chunks, cache, lines, share=None) -> list:
    """[first line, last line, what matc fmt's layout of the whole text makes
    of those lines] of each declaration's piece, or of those with a line in
    ``lines`` (first, last: 1-based; None: all), matc.frontend.format_pieces;
    None where the text does not parse (matc fmt leaves it as it is).  The
    parse is the one the last lint of the text made (``chunks``, the
    session's), not made again: it was 40 % of a formatting request.
    ``share`` (k, n): the pieces of that share's declarations alone
    (matc.frontend.format_pieces), from the parse of its lints of the text."""
    from matc.diagnostics import MatcError
    from matc.frontend.format_pieces import format_pieces
    try:
        got = format_pieces(text, path, chunks, cache, tuple(lines) if lines else None,
                            tuple(share) if share else None)
    except MatcError:
        return None
    return [[p.first_line, p.last_line, new] for p, new in got]


#: The most shares a document is linted in (matc.lsp.linting._sharers; see _share_answer).
MAX_SHARES = 8
#: What a process lints once before its first job (see _warm_up).
_WARM_UP = ('fn tint(x, c) = x * c\nmaterial warm_up {\n    uv = geometry("map_u", "map_v", "")\n'
            '    n = noise(perlin, uv * 8)\n    b = tint(n, rgb(1 / 10, 0.5, 0.25))\n'
            '    output color(front: b * light(direct_and_ambient, falloff: 0.1))\n}\n')


def _warm_up() -> None:
    """Lint a small text before the first job: the front end's and the
    passes' modules are loaded and their tables made here, not in the first
    didOpen's lint (~0.12 CPU s of it), and collector.tune() then leaves
    them out of every collection.  What it finds is dropped; a failure here
    is the first job's to report."""
    import tempfile
    try:
        lint(_WARM_UP, os.path.join(tempfile.gettempdir(), "matc-lint-warm-up.mat"))
    except Exception:       # noqa: BLE001 - the same lint fails again, reported, in the job that needs it
        pass


def _answer(job: dict, session, pieces, texts, cancelled: bool) -> dict:
    """The reply to a lint or format job (see main), done in the session."""
    from matc.frontend.chunks import Unshared
    from matc.frontend.incremental import Cancelled
    job_id = job.get("id")
    try:
        with session.active():
            if cancelled:
                session.cancel()
            if "format" in job:
                return {"id": job_id, "pieces": laid_out(job["text"], job["path"], session.chunks, pieces,
                                                         job["format"], job.get("share"))}
            if "share" in job:
                return _share_answer(job, session, texts)
            # each finding's JSON text (matc.lsp.linting reads them back), kept by the finding
            return {"id": job_id, "diagnostics": texts.of(job["path"], lint(job["text"], job["path"]),
                                                          lambda d: json.dumps(encode(d)))}
    except Cancelled:
        return {"id": job_id, "cancelled": True}
    except Unshared:
        return {"id": job_id, "unshared": True}
    except Exception as e:          # said to the server, which logs it; the process goes on
        import traceback
        return {"id": job_id, "error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc()}


def _share_answer(job: dict, session, texts) -> dict:
    """The reply to a lint of one share of a text (matc.frontend.chunks.share_of):
    its findings as a lint job's, the first ``here`` of them in the file (see
    lint_parts); matc.lsp.linting merges the shares'."""
    k, n = job["share"]
    path = job["path"]
    session.share = (path, k, n)
    try:
        here, elsewhere = lint_parts(job["text"], path)
    finally:
        session.share = None
    return {"id": job["id"], "here": len(here),
            "diagnostics": texts.of(f"{path}\0{k}", here + elsewhere, lambda d: json.dumps(encode(d)))}


def _forget(path: str, session, pieces, texts) -> None:
    """Drop what is kept of a closed document (its shares' findings too)."""
    session.forget(path)
    pieces.forget(path)
    for key in (path, *(f"{path}\0{k}" for k in range(MAX_SHARES))):
        texts.forget(key)


def _next_job(jobs, passes, session):
    """The next job (None: no more); while none comes, what a later edit
    would ask of the session's materials told (Session.settle) and the
    collector's pass made (matc.system.collector.Deferred)."""
    import queue
    from matc.system.collector import IDLE_S
    session.settle(lambda: not jobs.empty())
    while passes.due:
        try:
            return jobs.get(timeout=IDLE_S)
        except queue.Empty:
            passes.idle()
    return jobs.get()


def main() -> None:
    """Jobs, one JSON line each: {"id", "text", "path"} is answered with
    {"id", "diagnostics": the JSON text of each one's encode} (or {"id",
    "error"}, or {"id", "cancelled": true} when {"cancel": id} came before
    it was done); {"id", "text", "path",
    "format": lines or null} with {"id", "pieces"} (see laid_out);
    {"id", "text", "path", "share": [k, n]} lints share k of n of the text
    (_share_answer; with "format", lays out that share's pieces), or answers
    {"id", "unshared": true} where the share cannot be done apart;
    {"forget": path} drops what is kept of a closed document and is not
    answered.  What is kept between jobs (matc.frontend.incremental.Session) makes a lint after an edit
    re-parse and re-lint only what the edit touched."""
    import queue
    import threading
    from matc.frontend.format_pieces import PieceCache
    from matc.frontend.incremental import Session
    from matc.lsp.publishing import Memo
    from matc.system import collector
    _warm_up()      # before tune(): what it loads is left out of collections
    collector.tune()
    passes = collector.Deferred().start()
    # replies on a handle of their own; anything printed by accident goes to standard error
    out = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    sys.stdout = sys.stderr
    session, jobs, cancelled, running = Session(), queue.Queue(), set(), [None]
    pieces = PieceCache()       # each document's declarations as laid out last (a "format" job)
    texts = Memo()              # each document's findings as JSON text, as last sent

    def read():     # a thread: a cancel must be seen while a lint runs
        try:
            for line in sys.stdin.buffer:
                try:
                    job = json.loads(line)
                except ValueError:      # a line cut short: the server ended while it wrote
                    break
                if "cancel" in job:
                    cancelled.add(job["cancel"])
                    if running[0] == job["cancel"]:
                        session.cancel()
                else:
                    jobs.put(job)
        finally:    # the server is gone: the lint running is for no one, and the process ends
            session.cancel()
            jobs.put(None)
    reading = threading.Thread(target=read, daemon=True, name="matc-lint-read")
    reading.start()
    while (job := _next_job(jobs, passes, session)) is not None:
        if "forget" in job:
            _forget(job["forget"], session, pieces, texts)
            continue
        running[0] = job_id = job.get("id")
        reply = _answer(job, session, pieces, texts, job_id in cancelled or not reading.is_alive())
        running[0] = None
        cancelled.discard(job_id)
        try:
            out.write(json.dumps(reply).encode() + b"\n")
            out.flush()
        except OSError:         # the server is gone
            break
        passes.done()


if __name__ == "__main__":
    main()
