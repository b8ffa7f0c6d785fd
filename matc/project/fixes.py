"""Fixes that apply themselves: the edits a diagnostic asks for.

Two kinds of finding carry a fix:

* a "did you mean 'x'?" (E104 names, E106 functions, E107 keywords, E111 enum
  values, W402 layer names, W405 output labels): the diagnostic carries its
  fix (matc.diagnostics.Replacement: the exact span of the misspelt word,
  and the word that replaces it), made where the word was read.  Nothing is
  read out of the message, so a fix never replaces another word that the
  message, or the span around it, happens to hold.
* W401, an unused binding: the binding is removed (with its line when it has
  the line to itself, a comment after it included).  An unused binding
  makes no fragment any output uses, so the compiled graph is unchanged.

``matc lint --fix`` and the language server's code actions both use
:func:`fixes_for`; ``fix_source`` applies them until none is left (removing
one unused binding can leave another unused).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Optional

from matc.diagnostics import Diagnostic
from matc.frontend import ast as A

_COMMENT = re.compile(r"#(?![0-9a-fA-F]{6}(?![0-9a-zA-Z_]))")
#: Rounds of fixing before fix_source gives up (each round can only remove text
#: or replace a word, so this is never reached on real files).
MAX_ROUNDS = 10


@dataclass(frozen=True)
class Edit:
    """Replace text[start:end] (character offsets) by ``new``."""
    start: int
    end: int
    new: str


@dataclass(frozen=True)
class Fix:
    """What fixing one diagnostic changes."""
    title: str
    diagnostic: Diagnostic
    edits: tuple


def line_starts(text: str) -> list[int]:
    """The offset at which each line begins (index 0: line 1)."""
    starts = [0]
    find = text.find
    i = find("\n")
    while i >= 0:
        starts.append(i + 1)
        i = find("\n", i + 1)
    return starts


def offset(starts: list[int], text: str, line: int, col: int) -> int:
    """The offset of 1-based ``line``, ``col``, clamped to the text."""
    if line < 1:
        return 0
    if line > len(starts):
        return len(text)
    return min(starts[line - 1] + max(col, 1) - 1, len(text))


def _bindings(module: Optional[A.Module]):
    if module is None:
        return
    for item in module.items:
        if isinstance(item, A.MaterialDecl):
            for m in item.members:
                if isinstance(m, A.Binding):
                    yield m


def _rename_fix(d: Diagnostic, text: str, starts: list[int]) -> Optional[Fix]:
    r = d.replacement
    if r is None or r.span.file != d.span.file:
        return None
    a = offset(starts, text, r.span.line, r.span.col)
    b = offset(starts, text, r.span.end_line, r.span.end_col)
    if a >= b or text[a:b] == r.text:
        return None
    return Fix(f"Replace '{text[a:b]}' with '{r.text}'", d, (Edit(a, b, r.text),))


def _removal_fix(d: Diagnostic, text: str, starts: list[int], module) -> Optional[Fix]:
    if d.span is None:
        return None
    binding = next((b for b in _bindings(module) if b.name_span == d.span), None)
    if binding is None:
        return None
    s = binding.span
    a = offset(starts, text, s.line, s.col)
    b = offset(starts, text, s.end_line, s.end_col)
    line_a = starts[s.line - 1]
    line_b = starts[s.end_line] if s.end_line < len(starts) else len(text)
    before, after = text[line_a:a], text[b:line_b].strip()
    if not before.strip() and (not after or _COMMENT.match(after)):
        a, b = line_a, line_b           # the binding has its lines to itself (and its comment): remove them
    else:
        while b < len(text) and text[b] in " \t":
            b += 1
    return Fix(f"Remove unused binding '{binding.name}'", d, (Edit(a, b, ""),))


def fixes_for(diags, text: str, path: str, module: Optional[A.Module] = None) -> list[Fix]:
    """The fixes of the diagnostics in ``diags`` that point into ``path``
    (whose text is ``text`` and parsed syntax tree ``module``, parsed here
    when not given)."""
    if module is None and any(d.code == "W401" for d in diags):
        from matc.frontend.parser import parse
        module, _ = parse(text, path)
    starts = line_starts(text)
    out = []
    for d in diags:
        if d.span is None or d.span.file != path:
            continue
        fix = _removal_fix(d, text, starts, module) if d.code == "W401" else _rename_fix(d, text, starts)
        if fix is not None:
            out.append(fix)
    return out


def apply_edits(text: str, edits) -> str:
    """``text`` with ``edits`` made; an edit overlapping an earlier one is left
    out (the next round of fix_source finds it again if it still applies)."""
    kept, end = [], -1
    for e in sorted(edits, key=lambda e: (e.start, e.end)):
        if e.start < end or (e.start == end and kept and kept[-1].start == kept[-1].end == e.start):
            continue
        kept.append(e)
        end = e.end
    for e in reversed(kept):
        text = text[:e.start] + e.new + text[e.end:]
    return text


def fix_source(text: str, path: str, lint: Callable[[str], list]) -> tuple[str, list[Fix]]:
    """``text`` with every fix applied, round after round (``lint(text)`` gives
    the diagnostics of a text); returns the new text and the fixes made."""
    from matc.diagnostics import has_errors
    made: list[Fix] = []
    for _ in range(MAX_ROUNDS):
        diags = lint(text)
        fixes = fixes_for(diags, text, path)
        if has_errors(diags):
            # While names are misspelt, a binding can look unused only because
            # its user is misspelt ('tnt' for 'tint'): removals wait a round.
            fixes = [f for f in fixes if f.diagnostic.code != "W401"]
        if not fixes:
            break
        new = apply_edits(text, [e for f in fixes for e in f.edits])
        if new == text:
            break
        made += fixes
        text = new
    return text, made
