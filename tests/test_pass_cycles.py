"""detect_cycles() and the graph-order helpers beside it."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from hypothesis import given, settings, strategies as st

from matc.ir.fragments import Blender, BlendType, Clamp, Color, Material, Output, Span
from matc.passes import detect_cycles
from matc.ir.graph import strongly_connected, successors, topological_order

FIXTURE = Path(__file__).parent / "fixtures" / "passes" / "cycles.txt"


def span(line):
    return Span("c.mat", line, 1, line, 5)


def add(a, b, **kw):
    return Blender(BlendType.ADD, a, b, **kw)


def test_acyclic_graph_has_no_cycle():
    m = Material("m", {1: Color(0.0, 0.0, 0.0), 2: add(1, 1), 3: add(2, 1), 4: Output("color", 3, 2)})
    assert detect_cycles(m) == []


def test_three_cycle_named_in_link_order_with_notes():
    m = Material("m", {
        1: Color(0.0, 0.0, 0.0),
        2: add(1, 4, name="a", span=span(2)),
        3: Clamp(data=2, name="b", span=span(3)),
        4: add(3, 1, name="c", span=span(4)),
        5: Output("color", 4),
    })
    (d,) = detect_cycles(m)
    assert d.code == "E300"
    assert d.message == "cycle: blender 'a' -> blender 'c' -> clamp 'b' -> blender 'a'"
    assert d.span == span(2)
    assert [n.span for n in d.notes] == [span(2), span(4), span(3)]
    assert all("is on the cycle" in n.message for n in d.notes)


def test_self_link():
    m = Material("m", {7: Clamp(data=7, span=span(1)), 8: Output("color", 7)})
    (d,) = detect_cycles(m)
    assert d.message == "cycle: clamp %7 -> clamp %7 (it links to itself)"
    assert len(d.notes) == 1


def test_each_component_reported_once_and_tangles_list_the_rest():
    m = Material("m", {
        1: add(2, 3), 2: add(1, 1), 3: add(1, 1),      # one component, two cycles through 1
        4: Clamp(data=5), 5: Clamp(data=4),            # a second, separate cycle
        6: Clamp(data=6),                              # and a self-link
        9: Output("color", 1),
    })
    ds = detect_cycles(m)
    assert len(ds) == 3
    assert ds[0].message.startswith("cycle: blender %1 -> blender %2 -> blender %1; also caught in it: blender %3")
    assert len(ds[0].notes) == 3
    assert ds[1].message == "cycle: clamp %4 -> clamp %5 -> clamp %4"
    assert "clamp %6 -> clamp %6" in ds[2].message


def test_dangling_links_are_not_cycles():
    m = Material("m", {1: Clamp(data=44), 2: Output("color", 1)})
    assert detect_cycles(m) == []


def test_a_long_ring_does_not_recurse_and_is_named_by_its_ends():
    n = 30_000
    frags = {i: Clamp(data=(i + 1) % n) for i in range(n)}
    frags[n] = Output("color", 0)
    limit = sys.getrecursionlimit()
    (d,) = detect_cycles(Material("ring", frags))
    assert sys.getrecursionlimit() == limit
    assert d.message.startswith("cycle: clamp %0 -> clamp %1 -> ")
    assert d.message.endswith(f"clamp %{n - 1} -> clamp %0")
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


def test_fixture():
    m = Material("looped", {
        1: Color(0.5, 0.5, 0.5, span=span(2)),
        2: Blender(BlendType.MULTIPLY, 1, 3, name="glow", span=span(3)),
        3: Clamp(True, 1.0, 1.0, 1.0, data=2, name="capped", span=span(4)),
        4: Output("color", 3, span=span(5)),
    })
    text = ""
    for d in detect_cycles(m):
        text += f"{d.code} {d.span}: {d.message}\n"
        text += "".join(f"  note {n.span}: {n.message}\n" for n in d.notes)
    if os.environ.get("MATC_UPDATE_FIXTURES"):
        FIXTURE.write_text(text)
    assert text == FIXTURE.read_text()


def test_successors_drop_dangling_and_non_id_links():
    m = Material("m", {1: Blender(BlendType.ADD, 2, True, "x"), 2: Blender(BlendType.ADD, 99, 1)})
    assert successors(m) == {1: [2], 2: [1]}
