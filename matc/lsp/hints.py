"""Inlay hints: what only matc knows, beside the text.  Each binding of a
material gets the value range the range analysis proves for it
(matc.passes.ranges, for the default bake context), written as lint writes
ranges: ``: [0, 0.8]``, one per channel where they differ.

A material means the same with the other materials of its file left out
(matc.lsp.features.focus), so the hints of the materials in view are made
from those one-material texts, each kept by the server like a hover's.
"""
from __future__ import annotations

import re
from typing import Callable, Iterable

from lsprotocol import types as T

#: The most materials whose hints one request makes (a client that asks for
#: the whole of a 5,000-line file gets those of its first materials in the range).
MAX_MATERIALS = 64
_MATERIAL = re.compile(r"^material\b", re.M)


def material_lines(text: str, first: int, last: int) -> list[int]:
    """The lines (1-based) of the materials that start in lines first..last,
    and of the one that starts before first (it may reach into them)."""
    out, line, at = [], 1, 0
    for m in _MATERIAL.finditer(text):
        line += text.count("\n", at, m.start())
        at = m.start()
        if line > last:
            break
        if line < first:
            out = [line]
        else:
            out.append(line)
    return out[:MAX_MATERIALS]


def range_hints(loaded, lines, first: int, last: int) -> Iterable[T.InlayHint]:
    """The hints of the bindings of ``loaded`` (one material's text, lowered) in lines first..last."""
    from matc.passes.ranges import value_ranges
    for m in getattr(loaded, "materials", ()):
        ranges = None
        for b in m.bindings:
            if b.span is None or not first <= b.span.line <= last or not isinstance(b.fragment, int):
                continue
            if ranges is None:
                ranges = value_ranges(m.fragments)
            r = ranges.get(b.fragment)
            if r is None or not r.bounded:
                continue
            yield T.InlayHint(lines.position(b.span.end_line, b.span.end_col), f": {r}", kind=T.InlayHintKind.Type,
                              tooltip=f"'{b.name}' lies in {r} (per channel: red, green, blue) in every bake "
                                      "(the range matc proves; matc lint's W410 and N-codes use it)")


def inlay_hints(text: str, lines, first: int, last: int, loaded_at: Callable[[int], object]) -> list[T.InlayHint]:
    """The hints in lines first..last; ``loaded_at(line)``: the lowering of
    the material at that line alone (the server's focused state)."""
    out: list[T.InlayHint] = []
    for line in material_lines(text, first, last):
        out += range_hints(loaded_at(line), lines, first, last)
    return out
