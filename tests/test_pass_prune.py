"""prune_dead(): what no output reaches goes; the rest keeps ids and order."""
from __future__ import annotations

import os
from pathlib import Path

from matc.ir.fragments import Binding, Blender, BlendType, Clamp, Color, Geometry, Material, Output, Span, View
from matc.ir.printer import format_material
from matc.passes import prune_dead
from matc.ir.graph import live, reachable, successors

FIXTURE = Path(__file__).parent / "fixtures" / "passes" / "prune.ir"


def test_keeps_what_outputs_reach_in_order():
    m = Material("m", {
        9: Color(1.0, 0.0, 0.0),       # dead
        4: View(),
        7: Clamp(data=4),
        2: Color(0.0, 0.0, 1.0),       # dead, and feeds a dead clamp
        3: Clamp(data=2),
        5: Output("color", 7, None),
        6: Output("audio"),           # an output with no links is still a root
    })
    out = prune_dead(m)
    assert list(out.fragments) == [4, 7, 5, 6]
    assert out.fragments[7] is m.fragments[7]


def test_back_links_count_and_nothing_to_prune_returns_the_same_material():
    m = Material("m", {1: View(), 2: Geometry("map_u"), 3: Output("color", None, 2), 4: Output("color", 1)})
    assert prune_dead(m) is m


def test_bindings_to_removed_fragments_go_with_them():
    m = Material("m", {1: View(), 2: Geometry(), 3: Output("color", 1)},
                 bindings=(Binding("v", 1, uses=1), Binding("g", 2)))
    assert [b.name for b in prune_dead(m).bindings] == ["v"]


def test_no_output_means_nothing_is_live():
    m = Material("m", {1: View(), 2: Clamp(data=1)})
    assert prune_dead(m).fragments == {}


def test_dangling_links_and_cycles_do_not_break_reachability():
    m = Material("m", {1: Clamp(data=2), 2: Clamp(data=1), 3: Clamp(data=77), 4: Output("color", 1, 3)})
    assert live(m) == {1, 2, 3, 4}
    assert reachable(successors(m), [2, 55]) == {1, 2}


def test_a_deep_chain_is_walked_without_recursion():
    n = 100_000
    frags = {0: View()}
    frags.update({i: Clamp(data=i - 1) for i in range(1, n)})
    frags[n] = Output("color", n - 1)
    frags[n + 1] = Clamp(data=5)            # dead
    out = prune_dead(Material("deep", frags))
    assert len(out.fragments) == n + 1 and n + 1 not in out.fragments


def test_fixture():
    s = Span("p.mat", 1, 1, 1, 2)
    m = Material("pruned", {
        1: Geometry("map_u", "map_v", "", span=s, name="uv"),
        2: Color(0.5, 0.5, 0.5),
        3: Blender(BlendType.MULTIPLY, 1, 2, name="unused"),
        4: Clamp(True, 1.0, 1.0, 1.0, data=1),
        5: Output("color", 4),
    })
    text = format_material(m) + "--- after prune\n" + format_material(prune_dead(m))
    if os.environ.get("MATC_UPDATE_FIXTURES"):
        FIXTURE.write_text(text)
    assert text == FIXTURE.read_text()
