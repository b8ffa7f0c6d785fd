"""Rendering diagnostics at the edge: text (gcc style with a caret), JSON,
SARIF 2.1.0 and GitHub workflow commands.

Everything that came from an input (messages, notes, file names, source
lines) passes through :func:`matc.display.display`, so no format carries a raw
control character.  Output is bounded whatever the input: a source line shows
as an excerpt of at most ``MAX_EXCERPT_CHARS``, and at most
``MAX_DIAGNOSTICS_PER_CODE`` diagnostics of one code are shown per file, the
rest counted in one note.  Source lines come only from texts a loader
remembered (:func:`remember_source`) in the run in progress
(matc.system.run_state), or that a library result kept (``.sources``, passed
to :func:`format_text`); this module never reads a file."""
from __future__ import annotations

import json
import os
from bisect import bisect_left
from pathlib import Path
from typing import Iterable, Mapping, Optional
from urllib.parse import quote

from matc.version import __version__
from matc.diagnostics import CODES, INPUT, READ, TROUBLE, Diagnostic, Note, Severity, Span
from matc.display import display, json_safe
from matc.limits import MAX_DIAGNOSTICS_PER_CODE, MAX_EXCERPT_CHARS, MAX_MESSAGE_CHARS, MAX_NOTES_SHOWN
from matc.system.run_state import RunState, current


def remember_source(path: str, text: str) -> None:
    """Keep the text of a file (or of stdin) for the rest of the run, so carets
    can be drawn under it; outside a run, nothing is kept.  Only text sources
    are remembered: a binary stream has no lines to show."""
    state = current()
    if state is not None and state.sources.get(path) is not text:     # each import of common.mat: kept
        state.sources[path] = text
        state.line_index.pop(path, None)


def source_of(path: str) -> Optional[str]:
    """The text of ``path`` remembered in this run, or None."""
    state = current()
    return state.sources.get(path) if state is not None else None


_BLOCK = 1 << 16


def _newline_index(state: RunState, path: str, text: str) -> list[int]:
    """How many newlines come before each block of _BLOCK characters: a
    16 MiB source needs 256 counts, made at C speed, not a list of lines."""
    index = state.line_index.get(path)
    if index is None:
        index = [0]
        for a in range(0, len(text), _BLOCK):
            index.append(index[-1] + text.count("\n", a, a + _BLOCK))
        state.line_index[path] = index
    return index


def _line_bounds(state: Optional[RunState], path: str, n: int) -> Optional[tuple[str, int, int]]:
    """(text, start, end) of line ``n`` of a remembered source, without its
    line end; never a copy of the line, which may be megabytes long."""
    text = state.sources.get(path) if state is not None else None
    if text is None:
        return None
    index = _newline_index(state, path, text)
    if not 0 < n <= index[-1] + 1:
        return None
    before = n - 1                       # newlines before the line
    k = max(bisect_left(index, before) - 1, 0)
    start = k * _BLOCK
    for _ in range(before - index[k]):   # at most one block's newlines
        start = text.index("\n", start) + 1
    end = text.find("\n", start)
    end = len(text) if end < 0 else end
    if end > start and text[end - 1] == "\r":
        end -= 1
    return text, start, end


def _shown(s: str) -> str:
    return display(s, limit=None, keep_tab=True)


def _width(ch: str) -> int:
    return len(_shown(ch))


def _window(src: str, col0: int, whole: bool) -> tuple[int, int]:
    """Columns [a, b) of ``src`` to show: all of it when it is the whole line
    and fits, else a window of at most MAX_EXCERPT_CHARS shown characters
    that starts a quarter of that before ``col0``."""
    if whole and len(src) <= MAX_EXCERPT_CHARS and len(_shown(src)) <= MAX_EXCERPT_CHARS:
        return 0, len(src)
    budget = MAX_EXCERPT_CHARS - 2             # room for the two "…"
    a, used = col0, 0
    while a > 0 and used + _width(src[a - 1]) <= budget // 4:
        a -= 1
        used += _width(src[a])
    b = col0
    while b < len(src) and used + _width(src[b]) <= budget:
        used += _width(src[b])
        b += 1
    return a, b


def _caret(state: Optional[RunState], span: Span) -> list[str]:
    """The excerpt of the span's line around the span, and a caret under it."""
    bounds = _line_bounds(state, span.file, span.line)
    if bounds is None:
        return []
    text, start, end = bounds
    length = end - start
    col = min(max(span.col, 1), length + 1) - 1
    stop = span.end_col - 1 if span.end_line == span.line and span.end_col and span.end_col > span.col else col + 1
    # Only the part of the line a window can reach is sliced out.
    lo, hi = max(0, col - MAX_EXCERPT_CHARS), min(length, col + MAX_EXCERPT_CHARS)
    src, col, stop = text[start + lo:start + hi], col - lo, stop - lo
    a, b = _window(src, col, lo == 0 and hi == length)
    head, tail = ("…" if lo + a > 0 else ""), ("…" if lo + b < length else "")
    stop = max(min(stop, b), col + 1)
    # Tabs keep their width so the caret lines up under the same character.
    pad = " " * len(head) + "".join("\t" if ch == "\t" else " " * _width(ch) for ch in src[a:col])
    under = max(len(_shown(src[col:stop])), 1)
    return [f"    {head}{_shown(src[a:b])}{tail}", f"    {pad}^{'~' * (under - 1)}"]


def _message(s: str) -> str:
    return display(s, limit=MAX_MESSAGE_CHARS)


def _file(s: str) -> str:
    return display(s, limit=None)


def _where(span: Optional[Span], default: str) -> str:
    return f"{_file(span.file)}:{span.line}:{span.col}" if span else default


class _Capped:
    """The diagnostics a report shows (at most MAX_DIAGNOSTICS_PER_CODE of
    one code per file) and, per (file, code), how many it leaves out."""

    def __init__(self, diags: Iterable[Diagnostic]):
        self.all = list(diags)
        self.shown: list[Diagnostic] = []
        self.left_out: dict[tuple[Optional[str], str], int] = {}
        seen: dict[tuple[Optional[str], str], int] = {}
        for d in self.all:
            key = (d.span.file if d.span else None, d.code)
            seen[key] = seen.get(key, 0) + 1
            if seen[key] <= MAX_DIAGNOSTICS_PER_CODE:
                self.shown.append(d)
            else:
                self.left_out[key] = self.left_out.get(key, 0) + 1

    def notes(self) -> list[tuple[Optional[str], str, str]]:
        """(file, code, message) for each left-out group."""
        return [(f, code, f"{n} more {code} diagnostic{'s' if n != 1 else ''}"
                          f"{' in ' + _file(f) if f is not None else ''} not shown "
                          f"(at most {MAX_DIAGNOSTICS_PER_CODE} of one code per file)")
                for (f, code), n in self.left_out.items()]


def _notes(d: Diagnostic) -> list[Note]:
    """The notes of ``d`` shown, the last one saying how many were left out."""
    notes = list(d.notes[:MAX_NOTES_SHOWN])
    if len(d.notes) > MAX_NOTES_SHOWN:
        notes.append(Note(f"{len(d.notes) - MAX_NOTES_SHOWN} more notes not shown"))
    return notes


def _texts(sources: Optional[Mapping[str, str]]) -> Optional[RunState]:
    """Where carets find their lines: ``sources`` (a library result's
    ``.sources``), else the run in progress."""
    return current() if sources is None else RunState(sources=dict(sources))


def format_text(diags: Iterable[Diagnostic], default_file: str = "matc", color: bool = False,
                sources: Optional[Mapping[str, str]] = None) -> str:
    """gcc-style lines, each with an excerpt and a caret where its file's text
    is known (``sources``: path -> text, such as a library result's ``.sources``;
    by default the texts the run in progress read)."""
    state = _texts(sources)
    capped = _Capped(diags)
    out = []
    for d in capped.shown:
        lvl = str(d.level)
        if color:
            c = {"error": "31", "warning": "35", "note": "36"}[lvl]
            lvl = f"\x1b[1;{c}m{lvl}\x1b[0m"
        out.append(f"{_where(d.span, default_file)}: {lvl}: {_message(d.message)} [{d.code}]")
        if d.span:
            out += _caret(state, d.span)
        for n in _notes(d):
            out.append(f"{_where(n.span, default_file)}: note: {_message(n.message)}")
            if n.span and n.span != d.span:
                out += _caret(state, n.span)
    for f, code, msg in capped.notes():
        out.append(f"{_file(f) if f is not None else default_file}: note: {msg} [{code}]")
    return "\n".join(out) + ("\n" if out else "")


def _span_json(s: Optional[Span]):
    if s is None:
        return None
    return {"file": _file(s.file), "line": s.line, "column": s.col, "end_line": s.end_line,
            "end_column": s.end_col}


def format_json(diags: Iterable[Diagnostic]) -> str:
    capped = _Capped(diags)
    items = []
    for d in capped.shown:
        items.append({"code": d.code, "rule": d.rule.name, "severity": str(d.level),
                      "message": _message(d.message), "location": _span_json(d.span),
                      "notes": [{"message": _message(n.message), "location": _span_json(n.span)}
                                for n in _notes(d)]})
    # The counts are of every diagnostic, shown or not: CI can gate on them.
    counts = {str(s): sum(1 for d in capped.all if d.level == s) for s in Severity}
    not_shown = [{"file": _file(f) if f is not None else None, "code": code, "count": n}
                 for (f, code), n in capped.left_out.items()]
    return json_safe(json.dumps({"format": "matc-diagnostics", "version": 1, "diagnostics": items,
                                 "counts": counts, "not_shown": not_shown}, indent=2, sort_keys=False)) + "\n"


_SARIF_LEVEL = {Severity.ERROR: "error", Severity.WARNING: "warning", Severity.NOTE: "note"}
_SARIF_SCHEMA = "https://docs.oasis-open.org/sarif/sarif/v2.1.0/errata01/os/schemas/sarif-schema-2.1.0.json"
#: The base of every relative artifact URI: the directory matc ran in (GitHub
#: resolves it against the checkout, other viewers take originalUriBaseIds).
SRCROOT = "%SRCROOT%"
#: Standard input has no file: its locations are "stdin" under this base id,
#: which originalUriBaseIds describes instead of resolving.
STDIN_BASE = "STDIN"
#: No web page documents matc: its man pages do (``man:`` URIs, as systemd's
#: Documentation= uses them; ``man -l man/...`` in a checkout).
_MANUAL = "man:matc(1)"
_RULE_MANUAL = "man:matc-language(7)"
_EXIT_STATUS_TEXT = {
    INPUT: "As an error it makes the run exit 1 (the input is at fault).",
    TROUBLE: "It makes the run exit 2 (matc could not do the job).",
    READ: "It makes the run exit 2 when a file cannot be read, 1 when bytes in it are not UTF-8.",
}


def _uri_path(path: str, safe: str) -> str:
    """``path`` percent-encoded as a URI path; a name that is not UTF-8
    (surrogate escapes) is encoded as its bytes."""
    return quote(os.fsencode(path), safe=safe)


def _place(file: str) -> Optional[tuple[str, bool]]:
    """Where a file is, as CI tools name it: (its path with / separators,
    normalised, relative to the working directory when it is under it, and
    whether it is), or None for standard input."""
    from matc.system.inputs import source_name     # it imports this module
    if file == source_name("-"):
        return None
    cwd = _cwd()
    if cwd is None:
        path = Path(os.path.normpath(file))
        return path.as_posix(), not path.is_absolute()
    path = Path(os.path.normpath(cwd / file))     # an absolute file stays as it is
    try:
        return path.relative_to(cwd).as_posix(), True
    except ValueError:
        return path.as_posix(), False


def _cwd() -> Optional[Path]:
    try:
        return Path.cwd()
    except OSError:          # the working directory was removed
        return None


def sarif_artifact_location(file: str) -> dict:
    """A file as SARIF names it: a percent-encoded URI relative to %SRCROOT%
    (the working directory) when the file is under it, else an absolute
    ``file:`` URI; standard input as "stdin" under the STDIN base id."""
    place = _place(file)
    if place is None:
        return {"uri": "stdin", "uriBaseId": STDIN_BASE}
    path, relative = place
    if relative:
        return {"uri": _uri_path(path, safe="/"), "uriBaseId": SRCROOT}
    return {"uri": _file_uri(Path(path))}


def _file_uri(path: Path) -> str:
    """An absolute ``file:`` URI (``file:///C:/...`` for a drive path)."""
    posix = path.as_posix()
    return ("file://" if posix.startswith("/") else "file:///") + _uri_path(posix, safe="/:")


def _sarif_location(s: Span, message: Optional[str] = None):
    region = {"startLine": s.line, "startColumn": s.col}
    if s.end_line:
        region["endLine"] = s.end_line
        region["endColumn"] = s.end_col
    loc = {"physicalLocation": {"artifactLocation": sarif_artifact_location(s.file), "region": region}}
    if message:
        loc["message"] = {"text": _message(message)}
    return loc


def _sarif_rule(c) -> dict:
    """A rule as GitHub code scanning shows it: its name as the title, the
    summary as the description, and help that adds the exit status and says
    where the rule is documented."""
    level = str(c.severity)
    where, read = "matc-language(7), section DIAGNOSTICS", "man -l man/matc-language.7"
    exit_text = _EXIT_STATUS_TEXT[c.exit_class]
    return {"id": c.code, "name": c.name,
            "shortDescription": {"text": c.name.replace("-", " ").capitalize()},
            "fullDescription": {"text": c.summary},
            "help": {"text": f"{c.code} {c.name} ({level}): {c.summary} {exit_text} "
                             f"Documented in {where} ({read} in a matc checkout).",
                     "markdown": f"**{c.code} {c.name}** ({level}): {c.summary} {exit_text}\n\n"
                                 f"Documented in {where} (`{read}` in a matc checkout)."},
            "helpUri": _RULE_MANUAL, "defaultConfiguration": {"level": _SARIF_LEVEL[c.severity]}}


def format_sarif(diags: Iterable[Diagnostic]) -> str:
    """SARIF 2.1.0, one run, as GitHub code scanning takes it.  Every code is a
    rule whose id never changes; the run describes the rules it refers to (so
    a report grows with its findings, not with matc's catalogue of codes).  A
    finding with a place is a result; one without (a file that cannot be
    read, an output that cannot be written) is a tool execution notification
    of the run's invocation, as is what the per-code cap left out."""
    capped = _Capped(diags)
    codes = sorted({d.code for d in capped.shown} | {code for _, code, _ in capped.notes()})
    index = {c: i for i, c in enumerate(codes)}
    results, notifications = [], []
    for d in capped.shown:
        if d.span is None:
            notifications.append({"level": _SARIF_LEVEL[d.level], "message": {"text": _message(d.message)},
                                  "associatedRule": {"id": d.code, "index": index[d.code]}})
            continue
        r = {"ruleId": d.code, "ruleIndex": index[d.code], "level": _SARIF_LEVEL[d.level],
             "message": {"text": _message(d.message)}, "locations": [_sarif_location(d.span)]}
        rel = [_sarif_location(n.span, n.message) for n in _notes(d) if n.span]
        for i, loc in enumerate(rel):
            loc["id"] = i
        if rel:
            r["relatedLocations"] = rel
        results.append(r)
    # What was left out is said once per code, as a notification, not as a result.
    notifications += [{"level": "note", "message": {"text": msg}, "associatedRule": {"id": code, "index": index[code]}}
                      for _, code, msg in capped.notes()]
    failed = any(d.exit_class == TROUBLE for d in capped.all)
    bases = {SRCROOT: {"description": {"text": "The directory matc ran in."}}}
    cwd = _cwd()
    if cwd is not None:
        root = _file_uri(cwd)
        bases[SRCROOT]["uri"] = root if root.endswith("/") else root + "/"
    if any(loc["physicalLocation"]["artifactLocation"].get("uriBaseId") == STDIN_BASE
           for r in results for loc in r["locations"] + r.get("relatedLocations", [])):
        bases[STDIN_BASE] = {"description": {"text": "Standard input: matc read this text from a pipe, not a file."}}
    invocation = {"executionSuccessful": not failed}
    if notifications:
        invocation["toolExecutionNotifications"] = notifications
    run = {"tool": {"driver": {"name": "matc", "version": __version__, "semanticVersion": __version__,
                               "informationUri": _MANUAL, "rules": [_sarif_rule(CODES[c]) for c in codes]}},
           "invocations": [invocation], "originalUriBaseIds": bases,
           "columnKind": "unicodeCodePoints", "results": results}
    doc = {"$schema": _SARIF_SCHEMA, "version": "2.1.0", "runs": [run]}
    return json_safe(json.dumps(doc, indent=2)) + "\n"


def _gh_escape(s: str, prop: bool = False) -> str:
    """Workflow-command escaping, after display() has escaped every control
    character (so no newline can end the command early)."""
    s = s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")
    if prop:
        s = s.replace(":", "%3A").replace(",", "%2C")
    return s


def format_github(diags: Iterable[Diagnostic]) -> str:
    """GitHub Actions workflow commands, one a line: a file as its path from
    the working directory (the checkout), normalised, as GitHub matches it."""
    capped = _Capped(diags)
    out = []
    for d in capped.shown:
        kind = {Severity.ERROR: "error", Severity.WARNING: "warning", Severity.NOTE: "notice"}[d.level]
        props = []
        place = _place(d.span.file) if d.span else None     # standard input annotates no file
        if place:
            props += [f"file={_gh_escape(_file(place[0]), True)}", f"line={d.span.line}", f"col={d.span.col}"]
            if d.span.end_line:
                props += [f"endLine={d.span.end_line}", f"endColumn={d.span.end_col}"]
        props.append(f"title={_gh_escape(d.code + ' ' + d.rule.name, True)}")
        out.append(f"::{kind} {','.join(props)}::{_gh_escape(_message(d.message))}")
    for f, code, msg in capped.notes():
        place = _place(f) if f is not None else None
        props = ([f"file={_gh_escape(_file(place[0]), True)}"] if place else []) + \
            [f"title={_gh_escape(code + ' not shown', True)}"]
        out.append(f"::notice {','.join(props)}::{_gh_escape(msg)}")
    return "\n".join(out) + ("\n" if out else "")


FORMATS = {"text": format_text, "json": format_json, "sarif": format_sarif, "github": format_github}
