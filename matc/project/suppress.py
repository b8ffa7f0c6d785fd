"""Inline suppression: ``# matc: ignore[W402]`` or ``# matc: ignore[W402, W401]``
in a comment hides those codes' diagnostics that start on the comment's line.

A suppression names its codes: a bare ``# matc: ignore`` hides nothing
(hiding every present and future finding of a line is how real mistakes get
past review).  Only warnings and notes can be hidden, as in the
configuration (matc.project.config).  A code that hides nothing on its line, an
unknown code, an error code and a bare suppression are each reported as
W990; not in a file with errors, where the lint rules may not have run.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from matc.diagnostics import CODES, Diagnostic, diag, has_errors
from matc.ir.fragments import Span

# The language's own tokens that may hold '#': strings, then hex colours
# (matc/data/grammar/matc.lark: HEXCOLOR beats COMMENT), then comments.
_TOKENS = re.compile(r'"(?:[^"\\\n]|\\["\\])*"|#[0-9a-fA-F]{6}(?![0-9a-zA-Z_])|#[^\n]*')
_DIRECTIVE = re.compile(r"#\s*matc:\s*ignore\b(\[[^\]\n]*\]?)?")
MARKER = "matc:"


@dataclass(frozen=True)
class Suppression:
    """One ``matc: ignore`` comment: its line, the codes it names and where
    each is written (for W990)."""
    line: int
    codes: tuple[tuple[str, Span], ...]
    span: Span


def find_suppressions(text: str, path: str) -> list[Suppression]:
    """Every suppression comment of a matc source text."""
    if MARKER not in text:
        return []
    found = []
    line, line_start = 1, 0
    for tok in _TOKENS.finditer(text):
        if not tok.group().startswith("#") or MARKER not in tok.group():
            continue
        line += text.count("\n", line_start, tok.start())
        line_start = text.rfind("\n", 0, tok.start()) + 1
        m = _DIRECTIVE.search(tok.group())
        if m is None:
            continue
        col = tok.start() + m.start() - line_start + 1
        span = Span(path, line, col, line, col + len(m.group()))
        codes = []
        if m.group(1):
            inner_at = tok.start() + m.start(1) + 1 - line_start + 1
            for part in re.finditer(r"[^,\]\s]+", m.group(1)[1:]):
                c = inner_at + part.start()
                codes.append((part.group(), Span(path, line, c, line, c + len(part.group()))))
        found.append(Suppression(line, tuple(codes), span))
    return found


def apply_suppressions(diags: list[Diagnostic], text: str, path: str) -> list[Diagnostic]:
    """``diags`` (of the source ``text`` named ``path``) without those its
    comments hide, with a W990 for each suppression that hides nothing."""
    sups = find_suppressions(text, path)
    if not sups:
        return diags
    by_line: dict[int, set[str]] = {}
    for s in sups:
        by_line.setdefault(s.line, set()).update(c for c, _ in s.codes if c[:1] in "WN")
    used: set[tuple[int, str]] = set()
    kept = []
    for d in diags:
        s = d.span
        if s is not None and s.file == path and d.code in by_line.get(s.line, ()):
            used.add((s.line, d.code))
        else:
            kept.append(d)
    if has_errors(diags):
        return kept
    for s in sups:
        if not s.codes:
            kept.append(diag("W990", "a suppression must name the codes it hides, as in "
                                     "'# matc: ignore[W402]'; this one hides nothing", s.span))
        for code, where in s.codes:
            if code not in CODES:
                kept.append(diag("W990", f"'{code}' is not a diagnostic code; nothing is suppressed", where))
            elif code[0] not in "WN":
                kept.append(diag("W990", f"{code} is an error, which cannot be suppressed "
                                         "(the material would still not compile)", where))
            elif (s.line, code) not in used:
                kept.append(diag("W990", f"nothing on this line is {code}; the suppression is unused", where))
    return kept
