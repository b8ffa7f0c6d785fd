"""matc.ir.graph: links, orders, components, reachability and same_graph."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matc.ir import fragments as ir
from matc.ir.graph import (CycleError, cyclic, dependencies_first, live, reachable, same_graph,
                           strongly_connected, successors, topological_order, users)
from matc.passes.cycles import detect_cycles

DEEP = 100_000


def chain(n: int) -> ir.Material:
    """A colour, n clamps each reading the one before, an output: n + 2 deep."""
    frags: dict = {0: ir.Color(0.5, 0.5, 0.5)}
    for i in range(1, n + 1):
        frags[i] = ir.Clamp(True, 1.0, 1.0, 1.0, data=i - 1)
    frags[n + 1] = ir.Output("color", n)
    return ir.Material("deep", frags)


# --------------------------------------------------------------------------- links


def test_links_are_the_link_fields_values_that_are_ids():
    b = ir.Blender(ir.BlendType.FADE, 3, None, 3)
    assert ir.link_fields(b) == ("data_a", "data_b", "control")
    assert ir.links(b) == [3, 3]
    assert ir.links(ir.Blender(ir.BlendType.ADD, True, "x", 2.5)) == []     # not ids: the validator's
    assert ir.link_fields(ir.Color(0, 0, 0)) == () and ir.link_fields("not a fragment") == ()
    assert ir.relink(b, {3: 7}) == ir.Blender(ir.BlendType.FADE, 7, None, 7)
    same = ir.Color(1, 1, 1)
    assert ir.relink(same, {1: 2}) is same


def test_successors_and_users_drop_dangling_links():
    m = ir.Material("m", {1: ir.Blender(ir.BlendType.ADD, 2, 99), 2: ir.View(), 3: ir.Output("color", 1)})
    succ = successors(m)
    assert succ == {1: [2], 2: [], 3: [1]}
    assert users(succ) == {1: [3], 2: [1], 3: []}


# --------------------------------------------------------------------------- orders


def test_topological_order_ties_follow_graph_order():
    succ = {30: [20, 10], 20: [10, 11], 10: [], 11: [], 12: []}
    assert topological_order(succ) == [10, 11, 20, 30, 12]


def test_topological_order_leaves_cycles_out_unless_broken():
    succ = {1: [2], 2: [1], 3: [1], 4: []}
    assert topological_order(succ) == [4]
    assert topological_order(succ, break_cycles=True) == [4, 1, 2, 3]   # broken at its earliest


@pytest.mark.slow
def test_a_chain_of_100000_walks_without_recursion():
    m = chain(DEEP)
    succ = successors(m)
    order = topological_order(succ)
    assert order == list(range(DEEP + 2))
    assert len(strongly_connected(succ)) == DEEP + 2 and cyclic(succ) == set()
    assert live(m) == set(m.fragments)
    assert dependencies_first([DEEP + 1], succ.__getitem__) == list(range(DEEP + 2))
    assert detect_cycles(m) == []


@pytest.mark.slow
def test_a_cycle_of_100000_is_one_component():
    m = chain(DEEP)
    frags = dict(m.fragments)
    frags[0] = ir.Clamp(True, 1.0, 1.0, 1.0, data=DEEP)         # close the chain
    looped = ir.Material("loop", frags)
    succ = successors(looped)
    assert cyclic(succ) == set(range(DEEP + 1))
    assert topological_order(succ) == []                     # the output depends on the cycle
    (d,) = detect_cycles(looped)
    assert d.code == "E300"
    with pytest.raises(CycleError):
        dependencies_first([DEEP + 1], succ.__getitem__)


def test_components_come_out_inputs_first():
    succ = {"a": ["b"], "b": ["c"], "c": ["b", "d"], "d": [], "e": ["e"]}
    comps = strongly_connected(succ)
    where = {n: i for i, c in enumerate(comps) for n in c}
    assert sorted(map(sorted, comps)) == [["a"], ["b", "c"], ["d"], ["e"]]
    assert where["d"] < where["b"] < where["a"]
    assert cyclic(succ) == {"b", "c", "e"}


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 10).flatmap(lambda n: st.lists(
    st.lists(st.integers(0, n - 1), max_size=3), min_size=n, max_size=n)))
def test_topological_order_respects_every_link(adj):
    succ = {i: a for i, a in enumerate(adj)}
    order = topological_order(succ)
    pos = {n: i for i, n in enumerate(order)}
    behind_cycle = {n for n in succ if reachable(succ, [n]) & cyclic(succ)}
    assert set(order) == set(succ) - behind_cycle
    for n in order:
        assert all(pos[r] < pos[n] for r in succ[n])
    broken = topological_order(succ, break_cycles=True)
    assert sorted(broken) == sorted(succ)


def test_reachable_and_live():
    m = ir.Material("m", {1: ir.View(), 2: ir.Clamp(data=1), 3: ir.Color(0, 0, 0), 4: ir.Output("color", 2)})
    assert live(m) == {1, 2, 4}
    assert reachable(successors(m), [2, 55]) == {1, 2}


def test_dependencies_first_follows_what_reads_gives():
    succ = {1: [2, 3], 2: [3], 3: [], 4: [1]}
    assert dependencies_first([4], succ.__getitem__) == [3, 2, 1, 4]
    assert dependencies_first([2, 4], lambda n: succ[n][:1]) == [3, 2, 1, 4]


# --------------------------------------------------------------------------- same_graph


def _renumbered(m: ir.Material, shift: int, reverse: bool = True) -> ir.Material:
    ids = list(m.fragments)
    mapping = {i: i + shift for i in ids}
    items = [(mapping[i], ir.relink(f, mapping)) for i, f in m.fragments.items()]
    return ir.Material(m.name, dict(reversed(items) if reverse else items))


@pytest.mark.slow
def test_same_graph_up_to_ids_on_a_deep_chain():
    m = chain(DEEP)
    assert same_graph(m, _renumbered(m, 7))
    frags = dict(m.fragments)
    frags[DEEP // 2] = ir.Clamp(False, 1.0, 1.0, 1.0, data=DEEP // 2 - 1)
    assert not same_graph(m, ir.Material("x", frags))


@pytest.mark.slow
def test_same_graph_with_many_identical_fragments():
    # 20,000 identical colour -> clamp -> output chains, and as many identical dead colours
    n = 20_000
    frags: dict = {}
    for k in range(n):
        frags[3 * k] = ir.Color(0.25, 0.25, 0.25)
        frags[3 * k + 1] = ir.Clamp(True, 1.0, 1.0, 1.0, data=3 * k)
        frags[3 * k + 2] = ir.Output("color", 3 * k + 1)
    for k in range(n):
        frags[3 * n + k] = ir.Color(0.25, 0.25, 0.25)
    m = ir.Material("many", frags)
    assert same_graph(m, _renumbered(m, 1_000_000))
    # one clamp reading a dead colour instead of its own: same counts, another graph
    other = dict(frags)
    other[1] = ir.Clamp(True, 1.0, 1.0, 1.0, data=3 * n)
    other[3 * n] = ir.Color(0.25, 0.25, 0.25)
    assert same_graph(m, ir.Material("many", other))      # still isomorphic: colour 0 is now the dead one
    shared = dict(frags)
    shared[4] = ir.Clamp(True, 1.0, 1.0, 1.0, data=0)      # two clamps share colour 0, colour 3 is dead
    assert not same_graph(m, ir.Material("many", shared))


def test_same_graph_sharing_is_not_duplication():
    c = ir.Color(1.0, 1.0, 1.0)
    shared = ir.Material("m", {1: c, 2: c, 3: ir.Blender(ir.BlendType.ADD, 1, 1),
                               4: ir.Blender(ir.BlendType.ADD, 2, 2), 5: ir.Output("color", 3, 4)})
    crossed = ir.Material("m", {1: c, 2: c, 3: ir.Blender(ir.BlendType.ADD, 1, 2),
                                4: ir.Blender(ir.BlendType.ADD, 1, 2), 5: ir.Output("color", 3, 4)})
    assert not same_graph(shared, crossed) and same_graph(crossed, _renumbered(crossed, 3))


def test_same_graph_on_cycles_and_dangling_links():
    def ring(n, start=0):
        return {start + i: ir.Clamp(True, 0.0, 0.0, 0.0, data=start + (i + 1) % n) for i in range(n)}
    two_threes = ir.Material("m", ring(3) | ring(3, 10))
    a_six = ir.Material("m", ring(6))
    assert same_graph(two_threes, _renumbered(two_threes, 5))
    assert not same_graph(two_threes, a_six)
    d1 = ir.Material("m", {1: ir.Output("color", 99)})
    d2 = ir.Material("m", {5: ir.Output("color", 42)})
    assert same_graph(d1, d2) and not same_graph(d1, ir.Material("m", {5: ir.Output("color", 5)}))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 8).flatmap(lambda n: st.tuples(
    st.lists(st.tuples(st.integers(0, 1), st.integers(-1, n - 1), st.integers(-1, n - 1)),
             min_size=n, max_size=n),
    st.permutations(range(n)))))
def test_same_graph_agrees_with_a_renumbering(case):
    spec, perm = case

    def frag(kind, a, b):
        a, b = (None if a < 0 else a), (None if b < 0 else b)
        return ir.Blender(ir.BlendType.ADD, a, b) if kind else ir.Alternative(a, b)
    m = ir.Material("m", {i: frag(*s) for i, s in enumerate(spec)})
    mapping = {i: 100 + p for i, p in enumerate(perm)}
    renumbered = ir.Material("m", dict(sorted(((mapping[i], ir.relink(f, mapping))
                                                for i, f in m.fragments.items()))))
    assert same_graph(m, renumbered)
    # flipping one fragment's kind makes another graph (counts of each kind change)
    k, a, b = spec[0]
    flipped = dict(m.fragments)
    flipped[0] = frag(1 - k, a, b)
    assert not same_graph(m, ir.Material("m", flipped))


def test_replaced_is_dataclasses_replace_for_every_fragment_of_the_stdlib():
    import dataclasses
    from pathlib import Path
    from matc.frontend.loader import load_source
    root = Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials"
    seen = set()
    for path in sorted(root.glob("*.mat")):
        for m in load_source(path.read_text(), str(path)).materials:
            for f in m.fragments.values():
                seen.add(type(f))
                for changes in ({"span": None}, {"name": "x"}, {"span": None, "name": None}):
                    got, want = ir.replaced(f, **changes), dataclasses.replace(f, **changes)
                    assert type(got) is type(want) and list(got.__dict__.items()) == list(want.__dict__.items())
                    assert got == want and hash(got) == hash(want) and got is not f
    assert len(seen) >= 8       # the stdlib reaches most fragment types


def test_each_fragments_init_is_the_frozen_dataclasss():
    """fragments._fast_init's __init__ takes the parameters the frozen
    dataclass's takes (names, kinds, defaults) and fills the same fields in
    the same order, for every fragment class; its instances stay frozen."""
    import dataclasses
    import inspect
    classes = [c for c in vars(ir).values() if isinstance(c, type) and issubclass(c, ir.Fragment)]
    assert len(classes) >= 16
    for cls in classes:
        # a subclass with no fields of its own gets the dataclass's generated __init__
        ref = dataclasses.dataclass(frozen=True, eq=False, repr=False, match_args=False)(type("Ref", (cls,), {}))
        assert ref.__init__ is not cls.__init__
        mine, theirs = inspect.signature(cls.__init__), inspect.signature(ref.__init__)
        assert [(p.name, p.kind, p.default) for p in mine.parameters.values()] == \
            [(p.name, p.kind, p.default) for p in theirs.parameters.values()], cls
        args = {p: k for k, p in enumerate(list(mine.parameters)[1:])}      # a value of its own for each
        got, want = cls(**args), ref(**args)
        assert list(vars(got).items()) == list(vars(want).items()), cls
        with pytest.raises(dataclasses.FrozenInstanceError):
            got.span = None
