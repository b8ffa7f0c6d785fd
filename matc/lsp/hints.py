"""Inlay hints: what only matc knows, beside the text.  Each binding of a
material gets the value range the range analysis proves for it
(matc.passes.ranges, for the default bake context), written as lint writes
ranges: ``: [0, 0.8]``, one per channel where they differ.  Each call of
a built-in lowered to ramps that approximate it (sin, cos, pow, sqrt) gets
the error the fit measured, as its N121 note says it: ``≈ ±0.000879``.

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


def error_hints(loadeds: list, lines, path: str, first: int, last: int) -> Iterable[T.InlayHint]:
    """After each call of this file in lines first..last that lowered to
    approximating ramps, its measured error (the largest where a function's
    body holds the call and several calls of the function were fitted)."""
    worst: dict = {}
    for m in (m for loaded in loadeds for m in getattr(loaded, "materials", ())):
        for a in m.approximations:
            s = a.span
            if s is None or s.file != path or not first <= s.end_line <= last:
                continue
            if s not in worst or a.error > worst[s].error:
                worst[s] = a
    for s, a in sorted(worst.items(), key=lambda kv: (kv[0].end_line, kv[0].end_col)):
        yield T.InlayHint(lines.position(s.end_line, s.end_col), f"≈ ±{a.error_text}", padding_left=True,
                          tooltip=f"{a.func}() is approximated by {a.ramps} ramp{'s' * (a.ramps != 1)}: at most "
                                  f"{a.error_text} from the exact function over its argument's range "
                                  f"(target {a.target:.6g}; matc lint's N121)")


def inlay_hints(text: str, lines, path: str, first: int, last: int,
                loaded_at: Callable[[int], object]) -> list[T.InlayHint]:
    """The hints in lines first..last, in text order; ``loaded_at(line)``: the
    lowering of the material at that line alone (the server's focused state)."""
    loadeds = [loaded_at(line) for line in material_lines(text, first, last)]
    out = [h for loaded in loadeds for h in range_hints(loaded, lines, first, last)]
    out += error_hints(loadeds, lines, path, first, last)
    out.sort(key=lambda h: (h.position.line, h.position.character))
    return out
