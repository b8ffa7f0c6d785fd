"""The fragment graph's shape: successors, topological order, strongly connected
components, reachability, and structural comparison (``same_graph``).

Every pass, back-end and reader that walks a graph uses these; none keeps its
own sort.  A graph here is a successor map ``{id: [ids it links to]}`` (from
:func:`successors`, which reads the links as ``matc.ir.fragments.links``
defines them); its key order is the tie-break order, so results are
deterministic.  Everything walks with explicit stacks and queues, never with
Python recursion: a chain of 100,000 fragments is as safe as a chain of three.

Nothing here makes diagnostics: where a cycle is an error, the cycle pass
(matc.passes.cycles) says so, once.
"""
from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass
from typing import Callable, Hashable, Iterable, Mapping, Optional, Sequence

from matc.ir.fragments import Fragment, Material, Output, fragment_key, link_fields, links

Succ = Mapping[Hashable, Sequence[Hashable]]


class CycleError(ValueError):
    """:func:`dependencies_first` met a fragment that (indirectly) reads itself."""

    def __init__(self, fragment):
        super().__init__(f"fragment {fragment} depends on itself")
        self.fragment = fragment


def successors(material: Material) -> dict[int, list[int]]:
    """For every fragment, the existing fragments it links to, in field order
    (dangling links and values that are not ids dropped)."""
    frags = material.fragments
    return {fid: [r for r in links(f) if r in frags] for fid, f in frags.items()}


@dataclass(frozen=True)
class Shape:
    """A material's successor map and its topological order, made once for
    the walks of one graph that each need them (the cycle check, the range
    analysis, the lint rules: graph_findings), not once by each."""
    succ: dict
    order: list

    @property
    def acyclic(self) -> bool:
        """No fragment is on a cycle (topological_order leaves out every one on
        a cycle, a self-link's included, and what depends on one)."""
        return len(self.order) == len(self.succ)


def shape_of(material: Material) -> Shape:
    succ = successors(material)
    return Shape(succ, topological_order(succ))


def users(succ: Succ) -> dict:
    """For every node, the nodes that link to it (once per link), in graph order."""
    out: dict = {n: [] for n in succ}
    for n, outs in succ.items():
        for r in outs:
            out[r].append(n)
    return out


def topological_order(succ: Succ, *, break_cycles: bool = False) -> list:
    """The nodes with every node after all the nodes it links to; whenever several
    are ready, the earliest in the graph's order goes first (a graph already in
    dependency order keeps its order).

    Nodes on a cycle, or depending on one, are left out, unless ``break_cycles``:
    then a blocked graph goes on from its earliest remaining node, so that every
    graph has a deterministic order (for writers of invalid graphs)."""
    nodes = list(succ)
    index = {n: i for i, n in enumerate(nodes)}
    # Already in dependency order (what lowering makes): then the earliest
    # ready node is always the next one, and the order is the graph's own
    if all(index[r] < i for i, outs in enumerate(succ.values()) for r in outs):
        return nodes
    pending = {}
    by = users(succ)
    for n, outs in succ.items():
        pending[n] = len(set(outs))
    ready = [index[n] for n in nodes if pending[n] == 0]
    heapq.heapify(ready)
    order: list = []
    done: set = set()
    rest = iter(nodes)
    while len(order) < len(nodes):
        if not ready:
            if not break_cycles:
                break
            ready.append(next(index[n] for n in rest if n not in done))
        n = nodes[heapq.heappop(ready)]
        if n in done:
            continue
        done.add(n)
        order.append(n)
        for u in dict.fromkeys(by[n]):
            pending[u] -= 1
            if pending[u] == 0 and u not in done:
                heapq.heappush(ready, index[u])
    return order


def strongly_connected(succ: Succ) -> list[list]:
    """Tarjan's algorithm, iterative.  Components come out in reverse topological
    order (a component links only to itself and to earlier ones); each lists its
    members in the order they leave Tarjan's stack."""
    index: dict = {}
    low: dict = {}
    on_stack: set = set()
    stack: list = []
    comps: list[list] = []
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


def has_cycle(comp: Sequence, succ: Succ) -> bool:
    """Whether a strongly connected component holds a cycle (a self-link counts)."""
    return len(comp) > 1 or comp[0] in succ[comp[0]]


def cyclic(succ: Succ) -> set:
    """The nodes on a cycle."""
    return {n for comp in strongly_connected(succ) if has_cycle(comp, succ) for n in comp}


def shortest_cycle(start, members: set, succ: Succ) -> list:
    """A shortest cycle through ``start`` inside its component ``members`` (BFS),
    in link order, ``start`` first and not repeated at the end."""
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
    return [start]  # pragma: no cover - a component has a cycle through each member


def reachable(succ: Succ, roots: Iterable) -> set:
    """The nodes reachable from ``roots`` (the roots included)."""
    seen = set()
    stack = [r for r in roots if r in succ]
    seen.update(stack)
    while stack:
        for w in succ[stack.pop()]:
            if w not in seen:
                seen.add(w)
                stack.append(w)
    return seen


def live(material: Material, succ: Optional[Succ] = None) -> set[int]:
    """The fragments some output reaches (the outputs included); ``succ``:
    the material's successors(), where the caller has them."""
    return reachable(successors(material) if succ is None else succ,
                     (fid for fid, f in material.fragments.items() if f.__class__ is Output))


def dependencies_first(roots: Iterable, reads: Callable[[Hashable], Iterable]) -> list:
    """What ``roots`` need, each node after everything it reads (depth first,
    in the order ``reads`` lists the inputs); ``reads(n)`` gives the nodes ``n``
    reads (which may depend on more than its links: an alternative's chosen path).
    Raises :class:`CycleError` where a node reads itself."""
    order: list = []
    state: dict = {}        # 1 on the stack, 2 done
    for root in roots:
        stack = [(root, False)]
        while stack:
            n, expanded = stack.pop()
            if expanded:
                state[n] = 2
                order.append(n)
                continue
            if state.get(n) == 2:
                continue
            state[n] = 1
            stack.append((n, True))
            for r in reversed(list(reads(n))):
                s = state.get(r)
                if s == 1:
                    raise CycleError(r)
                if s != 2:
                    stack.append((r, False))
    return order


# --------------------------------------------------------------------------- same_graph


def _signature(f) -> tuple:
    """fragment_key with the links left out (those are compared structurally)."""
    if not isinstance(f, Fragment):
        return ("?", repr(f))
    return fragment_key(f, with_links=False)


#: A link naming no fragment of its graph; nodes are numbered from 0.
_DANGLING = -1


def same_graph(a: Material, b: Material) -> bool:
    """Whether two materials hold the same fragments linked the same way, up to
    renumbering: an isomorphism that keeps every fragment's fields (floats by bit
    pattern, as fragment_key) and every link, field by field.  Links that name
    no fragment of their graph count as one kind of "dangling" value.

    Near-linear: both graphs get canonical colours (what a fragment computes,
    bottom-up, then who reads it, top-down), a fragment is paired with an
    unpaired one of its colour, readers first, and each pairing forces its
    inputs' pairings.  Only if that fails (graphs that colours cannot tell
    apart, such as some cycles) does an exact backtracking search decide."""
    fa, fb = a.fragments, b.fragments
    if len(fa) != len(fb):
        return False
    if _same_in_order(fa, fb):
        return True
    # Both graphs' fragments as one list of nodes, a's first: node k is a's
    # k-th fragment, node len(fa) + k b's (ints hash in a fraction of the time
    # ("a", id) pairs did, and 100,000-fragment graphs are looked up millions of times).
    na = len(fa)
    frag = [*fa.values(), *fb.values()]
    node_a = {i: k for k, i in enumerate(fa)}
    node_b = {i: na + k for k, i in enumerate(fb)}
    tgt = [_targets(f, node_a if k < na else node_b) for k, f in enumerate(frag)]
    succ = {n: [t for t in ts if t is not None and t != _DANGLING] for n, ts in enumerate(tgt)}
    comps = strongly_connected(succ)
    intern: dict = {}
    down = _down_colors(comps, succ, frag, tgt, intern)
    # Both passes' colours are kept by every isomorphism: graphs that differ in
    # what their fragments compute are told apart by the first (no readers, no up pass).
    if not _same_counts(list(down.items()), na):
        return False
    color = _up_colors(comps, tgt, down, intern)
    if not _same_counts(enumerate(color), na):
        return False
    mapping = _paired(comps, color, tgt, na)
    if mapping is not None and _is_isomorphism(mapping, color, tgt):
        return True
    return _search(na, color, tgt)


def _targets(f, node: dict) -> list:
    """The nodes ``f``'s link fields name, field by field: None where unset,
    _DANGLING where the id is no fragment of its graph."""
    out = []
    for name in link_fields(f):
        r = getattr(f, name)
        out.append(None if r is None else node.get(r, _DANGLING))
    return out


def _same_in_order(fa: dict, fb: dict) -> bool:
    """Whether pairing the fragments by id order (k-th smallest with k-th
    smallest) is already an isomorphism: what a graph compiled twice, or
    decompiled and compiled back, usually is.  Linear, so such a comparison
    never pays for colours; False only means "not this pairing"."""
    pairs = dict(zip(sorted(fa), sorted(fb)))
    renumbered = any(i != j for i, j in pairs.items())
    for i, f in fa.items():
        g = fb[pairs[i]]
        if f is g and not renumbered:
            continue                # one object, one key (a copy of a graph with a fragment or two replaced)
        if type(f) is not type(g):
            return False
        if not isinstance(f, Fragment):
            if repr(f) != repr(g):
                return False
        elif not renumbered:
            if fragment_key(f) != fragment_key(g):
                return False
        elif fragment_key(f, with_links=False) != fragment_key(g, with_links=False) or \
                not _links_paired(f, g, pairs):
            return False
    return True


def _links_paired(f: Fragment, g: Fragment, pairs: dict) -> bool:
    """Whether each link of ``f``, renumbered by ``pairs``, is ``g``'s (both
    unset alike); a dangling link of ``f`` is left to the general comparison."""
    for name in link_fields(f):
        r = getattr(f, name)
        if r is None:
            continue                # g's is unset too: fragment_key without links says so
        to = pairs.get(r)
        if to is None or to != getattr(g, name):
            return False
    return True


def _same_counts(colored, na: int) -> bool:
    """Whether a's nodes (those under ``na``) and b's hold each colour of
    ``colored`` ((node, colour) pairs) equally often."""
    count: dict = {}
    for n, c in colored:
        k = (n < na, c)
        count[k] = count.get(k, 0) + 1
    return not any(count.get((False, c), 0) != v for (in_a, c), v in count.items() if in_a)


def _down_colors(comps, succ, frag, tgt, intern: dict) -> dict:
    """Colours that every isomorphism keeps, node by node, down: a fragment's
    fields and its inputs' colours, link by link; one strongly connected
    component at a time, inputs first, so an acyclic graph is coloured in one
    pass however deep it is, and only the members of a cycle are refined round
    by round among themselves.  ``intern`` numbers the colours (shared with
    :func:`_up_colors`)."""
    down: dict = {}
    signatures: dict = {}       # id -> _signature, for a fragment object both graphs hold (``frag`` keeps it alive)

    def signature(f):
        got = signatures.get(id(f))
        if got is None:
            got = signatures[id(f)] = _signature(f)
        return got

    def key(n, local):
        return tuple(t if t is None or t == _DANGLING else down[t] if t in down else local[t]
                     for t in tgt[n])

    for comp in comps:
        n = comp[0]
        if len(comp) == 1 and n not in succ[n]:         # not has_cycle: no cycle through n
            down[n] = intern.setdefault(("dag", signature(frag[n]), key(n, None)), len(intern))
            continue
        local = {n: intern.setdefault(("s", signature(frag[n])), len(intern)) for n in comp}
        for _ in range(len(comp)):
            new = {n: intern.setdefault(("r", local[n], key(n, local)), len(intern)) for n in comp}
            stable = len(set(new.values())) == len(set(local.values()))
            local = new
            if stable:
                break
        down.update(local)
    return down


def _up_colors(comps, tgt, down: dict, intern: dict) -> list:
    """The colours up, node by node: the down colour and the colours of the
    fragment's readers (by field), readers first."""
    readers = _readers(tgt)
    up: list = [None] * len(tgt)
    for comp in reversed(comps):
        inside = set(comp) if len(comp) > 1 else comp
        for n in comp:
            # Readers in n's own component are not coloured yet: their down colour.
            seen = sorted((("d", down[u]) if u in inside else ("u", up[u]), k) for u, k in readers[n])
            up[n] = intern.setdefault(("up", down[n], tuple(seen)), len(intern))
    return up


def _readers(tgt) -> list:
    """For each node, the (reader, link position) pairs that name it."""
    readers: list = [[] for _ in tgt]
    for n, ts in enumerate(tgt):
        for k, t in enumerate(ts):
            if t is not None and t != _DANGLING:
                readers[t].append((n, k))
    return readers


def _paired(comps, color, tgt, na: int):
    """A pairing of a's fragments (the nodes under ``na``) with b's of the same
    colour, readers first, each pairing forcing its inputs'; None where a
    forced pairing contradicts one made."""
    free: dict = {}
    for comp in comps:
        for n in comp:
            if n >= na:
                free.setdefault(color[n], deque()).append(n)
    mapping: dict = {}
    used: set = set()
    for comp in reversed(comps):
        for x in comp:
            if x >= na or x in mapping:
                continue
            pool = free.get(color[x], ())
            while pool and pool[0] in used:
                pool.popleft()
            if not pool:
                return None
            work = [(x, pool.popleft())]
            while work:
                x1, y1 = work.pop()
                if x1 in mapping:
                    if mapping[x1] != y1:
                        return None
                    continue
                if y1 in used or color[x1] != color[y1]:
                    return None
                mapping[x1] = y1
                used.add(y1)
                for tx, ty in zip(tgt[x1], tgt[y1]):
                    if tx is not None and tx != _DANGLING:
                        if ty is None or ty == _DANGLING:
                            return None
                        work.append((tx, ty))
    return mapping


def _is_isomorphism(mapping: dict, color: list, tgt: list) -> bool:
    if len(set(mapping.values())) != len(mapping):
        return False
    for x, y in mapping.items():
        if color[x] != color[y] or len(tgt[x]) != len(tgt[y]):
            return False
        for tx, ty in zip(tgt[x], tgt[y]):
            if tx is None or tx == _DANGLING:
                if tx != ty:
                    return False
            elif mapping.get(tx) != ty:
                return False
    return True


def _search(na: int, color, tgt) -> bool:
    """The exact test: backtracking over same-coloured candidates (iterative);
    the nodes under ``na`` are a's."""
    readers = _readers(tgt)
    by_color: dict = {}
    for n in range(na, len(tgt)):
        by_color.setdefault(color[n], []).append(n)
    order = list(range(na))
    mapping: dict = {}
    used: set = set()

    def consistent(x, y) -> bool:
        for tx, ty in zip(tgt[x], tgt[y]):
            if (tx is None) != (ty is None) or (tx == _DANGLING) != (ty == _DANGLING):
                return False
            if tx is not None and tx != _DANGLING and tx in mapping and mapping[tx] != ty:
                return False
            if tx == x and ty != y:
                return False
        for (u, k) in readers[x]:
            if u in mapping and tgt[mapping[u]][k] != y:
                return False
        return True

    stack: list = []
    i = 0
    while i < len(order):
        x = order[i]
        if len(stack) <= i:
            stack.append(iter(by_color.get(color[x], [])))
        for y in stack[i]:
            if y not in used and consistent(x, y):
                mapping[x] = y
                used.add(y)
                i += 1
                break
        else:
            stack.pop()
            i -= 1
            if i < 0:
                return False
            used.discard(mapping.pop(order[i]))
    return True
