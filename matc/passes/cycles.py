"""The graph's shape: links, topological order, and the cycle check (E300).

Everything here walks the graph with explicit stacks and queues, never with
Python recursion, so a chain of 100k fragments is as safe as a chain of three.
"""
from __future__ import annotations

import dataclasses
from collections import deque

from matc.diagnostics import Diagnostic, Note, diag
from matc.ir.fragments import Fragment, Material, ref_fields
from matc.ir.printer import describe

# A cycle longer than this is named by its ends only, and gets this many notes at
# most: a message that names 100k fragments helps nobody.
_NAME_AT_MOST = 24
_NOTES_AT_MOST = 64


def is_id(value) -> bool:
    """Whether a link field's value can name a fragment (ints, but not bools)."""
    return isinstance(value, int) and not isinstance(value, bool)


_LINK_FIELDS: dict[type, tuple[str, ...]] = {}


def link_fields(frag) -> tuple[str, ...]:
    """The names of ``frag``'s link fields (cached per class: the passes ask once
    per fragment, 100k times on a big graph)."""
    cls = type(frag)
    names = _LINK_FIELDS.get(cls)
    if names is None:
        names = ref_fields(cls) if isinstance(frag, Fragment) else ()
        _LINK_FIELDS[cls] = names
    return names


def links(frag) -> list[int]:
    """The ids ``frag`` links to, in field order (repeats kept), skipping ``None``
    and values that cannot be ids; the validator reports those."""
    out = []
    for name in link_fields(frag):
        r = getattr(frag, name)
        if r is not None and (type(r) is int or is_id(r)):
            out.append(r)
    return out


def relink(frag, mapping: dict):
    """``ir.remap_refs`` for the passes' hot loops: the same fragment object when
    no link is in ``mapping``."""
    changes = None
    for name in link_fields(frag):
        r = getattr(frag, name)
        if r is not None and (type(r) is int or is_id(r)) and r in mapping:
            if changes is None:
                changes = {}
            changes[name] = mapping[r]
    return dataclasses.replace(frag, **changes) if changes else frag


def successors(material: Material) -> dict[int, list[int]]:
    """For every fragment, the existing fragments it links to (dangling links dropped)."""
    frags = material.fragments
    return {fid: [r for r in links(f) if r in frags] for fid, f in frags.items()}


def topological_order(material: Material, succ: dict | None = None) -> list[int]:
    """Fragment ids with every fragment after all the fragments it links to.

    Kahn's algorithm, seeded in material order, so the result is deterministic.
    Fragments on a cycle, or depending on one, are left out: callers treat them
    as opaque (and the pipeline never transforms a cyclic graph anyway)."""
    if succ is None:
        succ = successors(material)
    pending = {}
    users: dict[int, list[int]] = {}
    for fid, outs in succ.items():
        pending[fid] = len(outs)
        for r in outs:
            users.setdefault(r, []).append(fid)
    ready = deque(fid for fid, n in pending.items() if n == 0)
    order = []
    while ready:
        fid = ready.popleft()
        order.append(fid)
        for u in users.get(fid, ()):
            pending[u] -= 1
            if pending[u] == 0:
                ready.append(u)
    return order


def strongly_connected(succ: dict[int, list[int]]) -> list[list[int]]:
    """Tarjan's algorithm, iterative. Components come out in reverse topological
    order; each lists its members in discovery order."""
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[int] = []
    comps: list[list[int]] = []
    counter = 0
    for root in succ:
        if root in index:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(succ[root]))]
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on_stack and index[w] < low[v]:
                    low[v] = index[w]
            else:
                work.pop()
                if work:
                    u = work[-1][0]
                    if low[v] < low[u]:
                        low[u] = low[v]
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    comps.append(comp)
    return comps


def _cycle_through(start: int, members: set[int], succ) -> list[int]:
    """A shortest cycle through ``start`` inside its component (BFS), as the list
    of fragments in link order, ``start`` first and not repeated at the end."""
    if start in succ[start] and len(members) == 1:
        return [start]
    parent = {start: None}
    queue = deque([start])
    while queue:
        u = queue.popleft()
        if u != start and start in succ[u]:
            path = [u]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            return path[::-1]
        for w in succ[u]:
            if w in members and w not in parent:
                parent[w] = u
                queue.append(w)
    return [start]  # pragma: no cover - a component always has a cycle through each member


def _name_path(names: list[str]) -> str:
    if len(names) > _NAME_AT_MOST:
        half = _NAME_AT_MOST // 2
        names = names[:half] + [f"... ({len(names) - 2 * half} more) ..."] + names[-half:]
    return " -> ".join(names)


def detect_cycles(material: Material) -> list[Diagnostic]:
    """E300 for each strongly connected component with a cycle (self-links included),
    once per component, in material order of the component's first fragment.

    The message follows the links ("a -> b -> a" means a links to b and b to a)
    along a shortest cycle through the component's first fragment; other members
    of a tangled component are listed after it."""
    frags = material.fragments
    succ = successors(material)
    pos = {fid: i for i, fid in enumerate(frags)}
    found = []
    for comp in strongly_connected(succ):
        if len(comp) == 1 and comp[0] not in succ[comp[0]]:
            continue
        members = set(comp)
        start = min(comp, key=pos.__getitem__)
        cycle = _cycle_through(start, members, succ)
        names = [describe(fid, frags[fid], material.ids_written) for fid in cycle]
        if len(cycle) == 1:
            message = f"cycle: {names[0]} -> {names[0]} (it links to itself)"
        else:
            message = f"cycle: {_name_path(names + [names[0]])}"
        on_cycle = set(cycle)
        others = sorted((fid for fid in comp if fid not in on_cycle), key=pos.__getitem__)
        if others:
            shown = ", ".join(describe(fid, frags[fid], material.ids_written) for fid in others[:8])
            more = f" and {len(others) - 8} more" if len(others) > 8 else ""
            message += f"; also caught in it: {shown}{more}"
        notes = []
        for fid in (cycle + others)[:_NOTES_AT_MOST]:
            notes.append(Note(f"{describe(fid, frags[fid], material.ids_written)} is on the cycle", frags[fid].span))
        rest = len(cycle) + len(others) - _NOTES_AT_MOST
        if rest > 0:
            notes.append(Note(f"... and {rest} more fragments"))
        found.append((pos[start], diag("E300", message, frags[start].span, notes)))
    found.sort(key=lambda t: t[0])
    return [d for _, d in found]
