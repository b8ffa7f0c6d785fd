"""merge_identical(): identical fragments become the first of them."""
from __future__ import annotations

import math
import os
from pathlib import Path

from matc.ir.fragments import (Binding, Blender, BlendType, Clamp, Color, Geometry, Material, Output, Span, View)
from matc.ir.printer import format_material
from matc.passes import merge_identical
from matc.passes.merge import equivalence_classes

FIXTURE = Path(__file__).parent / "fixtures" / "passes" / "merge.ir"


def test_identical_subgraphs_collapse_bottom_up():
    m = Material("m", {
        1: Geometry("map_u"), 2: Clamp(True, 1.0, 1.0, 1.0, data=1),
        3: Geometry("map_u"), 4: Clamp(True, 1.0, 1.0, 1.0, data=3),     # the same two again
        5: Blender(BlendType.ADD, 2, 4), 6: Output("color", 5, 4),
    })
    out = merge_identical(m)
    assert list(out.fragments) == [1, 2, 5, 6]
    assert out.fragments[5] == Blender(BlendType.ADD, 2, 2)
    assert out.fragments[6].back == 2


def test_the_first_in_material_order_is_kept_even_when_it_comes_late_topologically():
    # 9 is a user of the second copy and comes first in the mapping
    m = Material("m", {9: Clamp(data=3), 1: View(name="first"), 3: View(name="second"),
                       7: Output("color", 9, 1)})
    out = merge_identical(m)
    assert list(out.fragments) == [9, 1, 7]
    assert out.fragments[9].data == 1 and out.fragments[1].name == "first"


def test_floats_compare_by_bits():
    m = Material("m", {1: Color(0.0, 0.0, 0.0), 2: Color(-0.0, 0.0, 0.0), 3: Color(math.nan, 0.0, 0.0),
                       4: Color(-math.nan, 0.0, 0.0), 5: Blender(BlendType.ADD, 1, 2),
                       6: Blender(BlendType.ADD, 3, 4), 7: Output("color", 5, 6)})
    out = merge_identical(m)
    assert list(out.fragments) == [1, 2, 3, 5, 6, 7]
    assert out.fragments[6] == Blender(BlendType.ADD, 3, 3)


def test_outputs_are_never_merged():
    # renderers use the last output of a label: merging the two 'color' outputs
    # into the first would make the 'color' output on 2 the last
    m = Material("m", {1: View(), 2: Geometry(), 3: Output("color", 1), 4: Output("color", 2),
                       5: Output("color", 1)})
    assert merge_identical(m) is m


def test_different_fields_or_inputs_stay_apart():
    m = Material("m", {1: View(), 2: Geometry("map_u"), 3: Clamp(True, data=1), 4: Clamp(False, data=1),
                       5: Clamp(True, data=2), 6: Output("color", 3, 4), 7: Output("color", 5)})
    assert merge_identical(m) is m


def test_bindings_follow_the_merge():
    m = Material("m", {1: View(), 2: View(), 3: Output("color", 1, 2)},
                 bindings=(Binding("a", 1, uses=1), Binding("b", 2, uses=1)))
    assert [b.fragment for b in merge_identical(m).bindings] == [1, 1]


def test_cycles_are_left_alone():
    m = Material("m", {1: Clamp(data=2), 2: Clamp(data=1), 3: Clamp(data=4), 4: Clamp(data=3),
                       5: View(), 6: View(), 7: Output("color", 1, 3), 8: Output("color", 5, 6)})
    rep = equivalence_classes(m)
    assert rep[3] == 3 and rep[1] == 1 and rep[6] == 5
    assert list(merge_identical(m).fragments) == [1, 2, 3, 4, 5, 7, 8]


def test_a_wide_graph_of_duplicates():
    n = 20_000
    frags = {}
    for i in range(n):
        frags[2 * i] = Geometry("map_u")
        frags[2 * i + 1] = Clamp(data=2 * i)
    frags[-1] = Blender(BlendType.ADD, 1, 2 * n - 1)
    frags[-2] = Output("color", -1)
    out = merge_identical(Material("wide", frags))
    assert list(out.fragments) == [0, 1, -1, -2]
    assert out.fragments[-1] == Blender(BlendType.ADD, 1, 1)


def test_fixture():
    s = Span("g.mat", 2, 1, 2, 4)
    m = Material("merged", {
        1: Geometry("map_u", "map_v", "", name="uv", span=s),
        2: Geometry("map_u", "map_v", ""),
        3: Color(0.5, 0.5, 0.5),
        4: Blender(BlendType.MULTIPLY, 1, 3, name="dim"),
        5: Blender(BlendType.MULTIPLY, 2, 3, name="dim_too"),
        6: Blender(BlendType.ADD, 4, 5),
        7: Output("color", 6, 5),
    })
    text = format_material(m) + "--- after merge\n" + format_material(merge_identical(m))
    if os.environ.get("MATC_UPDATE_FIXTURES"):
        FIXTURE.write_text(text)
    assert text == FIXTURE.read_text()
