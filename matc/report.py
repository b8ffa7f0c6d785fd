"""Rendering diagnostics at the edge: text (gcc style with a caret), JSON,
SARIF 2.1.0 and GitHub workflow commands."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Optional

from . import __version__
from .diagnostics import CODES, Diagnostic, Severity
from .ir import Span

_SOURCES: dict[str, str] = {}


def remember_source(path: str, text: str) -> None:
    """Keep the text of a file (or of stdin) so carets can be drawn under it."""
    _SOURCES[path] = text


def _line(path: str, n: int) -> Optional[str]:
    text = _SOURCES.get(path)
    if text is None:
        try:
            text = Path(path).read_text(encoding="utf-8", errors="replace")
        except OSError:
            return None
        _SOURCES[path] = text
    lines = text.split("\n")
    return lines[n - 1].rstrip("\r") if 0 < n <= len(lines) else None


def _caret(span: Span) -> list[str]:
    src = _line(span.file, span.line)
    if src is None:
        return []
    col = max(span.col, 1)
    end = span.end_col if span.end_line == span.line and span.end_col and span.end_col > col else col + 1
    end = min(end, max(len(src) + 1, col + 1))
    # Tabs keep their width so the caret lines up under the same character.
    pad = "".join("\t" if ch == "\t" else " " for ch in src[:col - 1])
    return [f"    {src}", f"    {pad}^{'~' * (end - col - 1)}"]


def _where(span: Optional[Span], default: str) -> str:
    return f"{span.file}:{span.line}:{span.col}" if span else default


def format_text(diags: Iterable[Diagnostic], default_file: str = "matc", color: bool = False) -> str:
    out = []
    for d in diags:
        lvl = str(d.level)
        if color:
            c = {"error": "31", "warning": "35", "note": "36"}[lvl]
            lvl = f"\x1b[1;{c}m{lvl}\x1b[0m"
        out.append(f"{_where(d.span, default_file)}: {lvl}: {d.message} [{d.code}]")
        if d.span:
            out += _caret(d.span)
        for n in d.notes:
            out.append(f"{_where(n.span, default_file)}: note: {n.message}")
            if n.span and n.span != d.span:
                out += _caret(n.span)
    return "\n".join(out) + ("\n" if out else "")


def _span_json(s: Optional[Span]):
    if s is None:
        return None
    return {"file": s.file, "line": s.line, "column": s.col, "end_line": s.end_line, "end_column": s.end_col}


def format_json(diags: list[Diagnostic]) -> str:
    items = []
    for d in diags:
        items.append({"code": d.code, "rule": d.rule.name, "severity": str(d.level), "message": d.message,
                      "location": _span_json(d.span),
                      "notes": [{"message": n.message, "location": _span_json(n.span)} for n in d.notes]})
    counts = {str(s): sum(1 for d in diags if d.level == s) for s in Severity}
    return json.dumps({"format": "matc-diagnostics", "version": 1, "diagnostics": items,
                       "counts": counts}, indent=2, sort_keys=False) + "\n"


_SARIF_LEVEL = {Severity.ERROR: "error", Severity.WARNING: "warning", Severity.NOTE: "note"}


def _sarif_location(s: Span, message: Optional[str] = None):
    region = {"startLine": s.line, "startColumn": s.col}
    if s.end_line:
        region["endLine"] = s.end_line
        region["endColumn"] = s.end_col
    loc = {"physicalLocation": {"artifactLocation": {"uri": Path(s.file).as_posix()}, "region": region}}
    if message:
        loc["message"] = {"text": message}
    return loc


def format_sarif(diags: list[Diagnostic]) -> str:
    """SARIF 2.1.0, one run.  Every code is a rule whose id never changes."""
    codes = sorted(CODES)
    index = {c: i for i, c in enumerate(codes)}
    rules = [{"id": c, "name": CODES[c].name,
              "shortDescription": {"text": CODES[c].summary},
              "helpUri": "man:matc-language(7)",
              "defaultConfiguration": {"level": _SARIF_LEVEL[CODES[c].severity]}} for c in codes]
    results = []
    for d in diags:
        r = {"ruleId": d.code, "ruleIndex": index[d.code], "level": _SARIF_LEVEL[d.level],
             "message": {"text": d.message}}
        if d.span:
            r["locations"] = [_sarif_location(d.span)]
        rel = [_sarif_location(n.span, n.message) for n in d.notes if n.span]
        for i, loc in enumerate(rel):
            loc["id"] = i
        if rel:
            r["relatedLocations"] = rel
        results.append(r)
    doc = {"$schema": "https://json.schemastore.org/sarif-2.1.0.json", "version": "2.1.0",
           "runs": [{"tool": {"driver": {"name": "matc", "version": __version__,
                                         "informationUri": "https://example.invalid/matc",
                                         "rules": rules}},
                     "columnKind": "unicodeCodePoints", "results": results}]}
    return json.dumps(doc, indent=2) + "\n"


def _gh_escape(s: str, prop: bool = False) -> str:
    s = s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")
    if prop:
        s = s.replace(":", "%3A").replace(",", "%2C")
    return s


def format_github(diags: list[Diagnostic]) -> str:
    out = []
    for d in diags:
        kind = {Severity.ERROR: "error", Severity.WARNING: "warning", Severity.NOTE: "notice"}[d.level]
        props = []
        if d.span:
            props += [f"file={_gh_escape(d.span.file, True)}", f"line={d.span.line}", f"col={d.span.col}"]
            if d.span.end_line:
                props += [f"endLine={d.span.end_line}", f"endColumn={d.span.end_col}"]
        props.append(f"title={_gh_escape(d.code + ' ' + d.rule.name, True)}")
        out.append(f"::{kind} {','.join(props)}::{_gh_escape(d.message)}")
    return "\n".join(out) + ("\n" if out else "")


FORMATS = {"text": format_text, "json": format_json, "sarif": format_sarif, "github": format_github}
