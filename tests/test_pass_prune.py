"""prune_dead() beyond what tests/fixtures/passes/prune.txt shows: object
identity, the reachability helpers, depth."""
from __future__ import annotations

import pytest

from matc.ir.fragments import Clamp, Color, Material, Output, View
from matc.passes import prune_dead
from matc.ir.graph import live, reachable, successors


def test_what_stays_is_the_very_fragment():
    m = Material("m", {9: Color(1.0, 0.0, 0.0), 4: View(), 7: Clamp(data=4), 5: Output("color", 7, None)})
    assert prune_dead(m).fragments[7] is m.fragments[7]


def test_dangling_links_and_cycles_do_not_break_reachability():
    m = Material("m", {1: Clamp(data=2), 2: Clamp(data=1), 3: Clamp(data=77), 4: Output("color", 1, 3)})
    assert live(m) == {1, 2, 3, 4}
    assert reachable(successors(m), [2, 55]) == {1, 2}


@pytest.mark.slow
def test_a_deep_chain_is_walked_without_recursion():
    n = 100_000
    frags = {0: View()}
    frags.update({i: Clamp(data=i - 1) for i in range(1, n)})
    frags[n] = Output("color", n - 1)
    frags[n + 1] = Clamp(data=5)            # dead
    out = prune_dead(Material("deep", frags))
    assert len(out.fragments) == n + 1 and n + 1 not in out.fragments
