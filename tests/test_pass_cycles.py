"""detect_cycles() beyond tests/fixtures/passes/cycles.txt (long rings, random graphs), and the
graph-order helpers beside it."""
from __future__ import annotations

import sys

import pytest
from hypothesis import given, settings, strategies as st

from matc.ir.fragments import Blender, BlendType, Clamp, Color, Material, Output
from matc.passes import detect_cycles
from matc.ir.graph import shape_of, strongly_connected, successors, topological_order

def add(a, b, **kw):
    return Blender(BlendType.ADD, a, b, **kw)


@pytest.mark.slow
def test_a_long_ring_does_not_recurse_and_is_named_by_its_ends():
    n = 30_000
    frags = {i: Clamp(data=(i + 1) % n) for i in range(n)}
    frags[n] = Output("color", 0)
    limit = sys.getrecursionlimit()
    (d,) = detect_cycles(Material("ring", frags))
    assert sys.getrecursionlimit() == limit
    assert d.message.startswith("cycle: clamp with id 0 -> clamp with id 1 -> ")
    assert d.message.endswith(f"clamp with id {n - 1} -> clamp with id 0")
    assert "more) ..." in d.message
    assert len(d.notes) == 65 and d.notes[-1].message == f"... and {n - 64} more fragments"


def test_topological_order_puts_inputs_first_and_skips_cycles():
    m = Material("m", {5: add(3, 4), 3: Color(0.0, 0.0, 0.0), 4: add(3, 3), 6: Clamp(data=7), 7: Clamp(data=6),
                       8: Clamp(data=6), 9: Output("color", 5)})
    order = topological_order(successors(m))
    assert order == [3, 4, 5, 9]


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 12).flatmap(lambda n: st.lists(
    st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n)))
@pytest.mark.slow
def test_components_agree_with_reachability(adj):
    succ = {i: list(dict.fromkeys(a)) for i, a in enumerate(adj)}
    comps = strongly_connected(succ)
    assert sorted(x for c in comps for x in c) == list(range(len(adj)))

    def reach(s):
        seen, stack = set(), [s]
        while stack:
            v = stack.pop()
            for w in succ[v]:
                if w not in seen:
                    seen.add(w)
                    stack.append(w)
        return seen
    r = {i: reach(i) for i in succ}
    where = {x: k for k, c in enumerate(comps) for x in c}
    for u in succ:
        for v in succ:
            same = u == v or (v in r[u] and u in r[v])
            assert (where[u] == where[v]) == same
    # Tarjan emits components in reverse topological order: links only go to earlier ones
    for u in succ:
        for v in succ[u]:
            assert where[v] <= where[u]
    # and detect_cycles reports exactly the components that hold a cycle
    frags = {i: Blender(BlendType.FADE, *(a + [None] * 3)[:3]) for i, a in enumerate(adj)}
    cyclic = [c for c in comps if len(c) > 1 or c[0] in succ[c[0]]]
    assert len(detect_cycles(Material("m", frags))) == len(cyclic)


def test_successors_drop_dangling_and_non_id_links():
    m = Material("m", {1: Blender(BlendType.ADD, 2, True, "x"), 2: Blender(BlendType.ADD, 99, 1)})
    assert successors(m) == {1: [2], 2: [1]}


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 10).flatmap(lambda n: st.lists(
    st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n)))
def test_the_shape_says_acyclic_exactly_where_nothing_is_reported(adj):
    # graph_findings hands detect_cycles the shape lint walks too: acyclic
    # (every fragment in the order) skips the components, and must be right
    frags = {i: Blender(BlendType.FADE, *(a + [None] * 3)[:3]) for i, a in enumerate(adj)}
    m = Material("m", frags)
    shape = shape_of(m)
    assert shape.succ == successors(m) and shape.order == topological_order(successors(m))
    alone = detect_cycles(m)
    assert shape.acyclic == (alone == [])
    assert detect_cycles(m, shape) == alone


def _earliest_ready_first(succ):
    """topological_order's specification, step by step: whenever several nodes
    are ready, the earliest in the graph's order; nodes on or behind a cycle left out."""
    nodes, done, order = list(succ), set(), []
    while True:
        ready = [n for n in nodes if n not in done and all(r in done for r in succ[n])]
        if not ready:
            return order
        done.add(ready[0])
        order.append(ready[0])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n),
    st.permutations(range(n)), st.booleans())))
def test_topological_order_is_the_earliest_ready_first(case):
    adj, perm, ordered = case
    # ordered: links to earlier nodes only, in key order (what lowering makes: the quick path);
    # else any graph, cycles too, its keys in any order
    succ = {i: sorted({r for r in a if r < i}) if ordered else list(dict.fromkeys(a)) for i, a in enumerate(adj)}
    if not ordered:
        succ = {perm[i]: [perm[r] for r in succ[i]] for i in range(len(adj))}
    assert topological_order(succ) == _earliest_ready_first(succ)
