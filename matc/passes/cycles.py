"""The cycle check: E300, the one place matc reports a cycle.

The graph walks are matc.ir.graph's; this pass only words what they find.
"""
from __future__ import annotations

from typing import Optional

from matc.diagnostics import Diagnostic, Note, diag
from matc.ir.fragments import Material
from matc.ir.graph import Shape, has_cycle, shortest_cycle, strongly_connected, successors
from matc.ir.printer import describe

# A cycle longer than this is named by its ends only, and gets this many notes at
# most: a message that names 100k fragments helps nobody.
_NAME_AT_MOST = 24
_NOTES_AT_MOST = 64


def cycle_diagnostic(names: list[str], span, notes=(), also: str = "") -> Diagnostic:
    """E300, as every cycle is reported: the names along the cycle in link
    order (the first not repeated at the end), then ``also`` (what else is
    caught in it)."""
    if len(names) == 1:
        message = f"cycle: {names[0]} -> {names[0]} (it links to itself)"
    else:
        message = f"cycle: {_name_path(names + [names[0]])}"
    return diag("E300", message + also, span, list(notes))


def _name_path(names: list[str]) -> str:
    if len(names) > _NAME_AT_MOST:
        half = _NAME_AT_MOST // 2
        names = names[:half] + [f"... ({len(names) - 2 * half} more) ..."] + names[-half:]
    return " -> ".join(names)


def detect_cycles(material: Material, shape: Optional[Shape] = None) -> list[Diagnostic]:
    """E300 for each strongly connected component with a cycle (self-links included),
    once per component, in material order of the component's first fragment.

    The message follows the links ("a -> b -> a" means a links to b and b to a)
    along a shortest cycle through the component's first fragment; other members
    of a tangled component are listed after it.  ``shape``: the material's
    (matc.ir.graph.shape_of), where the caller has it."""
    if shape is not None and shape.acyclic:
        return []
    frags = material.fragments
    succ = successors(material) if shape is None else shape.succ
    pos = {fid: i for i, fid in enumerate(frags)}
    found = []
    for comp in strongly_connected(succ):
        if not has_cycle(comp, succ):
            continue
        start = min(comp, key=pos.__getitem__)
        cycle = shortest_cycle(start, set(comp), succ)
        on_cycle = set(cycle)
        others = sorted((fid for fid in comp if fid not in on_cycle), key=pos.__getitem__)
        also = ""
        if others:
            shown = ", ".join(describe(fid, frags[fid], material.ids_written) for fid in others[:8])
            more = f" and {len(others) - 8} more" if len(others) > 8 else ""
            also = f"; also caught in it: {shown}{more}"
        notes = []
        for fid in (cycle + others)[:_NOTES_AT_MOST]:
            notes.append(Note(f"{describe(fid, frags[fid], material.ids_written)} is on the cycle", frags[fid].span))
        rest = len(cycle) + len(others) - _NOTES_AT_MOST
        if rest > 0:
            notes.append(Note(f"... and {rest} more fragments"))
        names = [describe(fid, frags[fid], material.ids_written) for fid in cycle]
        found.append((pos[start], cycle_diagnostic(names, frags[start].span, notes, also)))
    found.sort(key=lambda t: t[0])
    return [d for _, d in found]
