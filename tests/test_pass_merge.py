"""merge_identical() beyond what tests/fixtures/passes/merge.txt shows: NaN
signs (the printout writes every NaN as nan), width."""
from __future__ import annotations

import math

import pytest

from matc.ir.fragments import Blender, BlendType, Clamp, Color, Geometry, Material, Output
from matc.passes import merge_identical


def test_nans_of_either_sign_are_one_value():
    m = Material("m", {3: Color(math.nan, 0.0, 0.0), 4: Color(-math.nan, 0.0, 0.0),
                       6: Blender(BlendType.ADD, 3, 4), 7: Output("color", 6)})
    out = merge_identical(m)
    assert list(out.fragments) == [3, 6, 7]
    assert out.fragments[6] == Blender(BlendType.ADD, 3, 3)


@pytest.mark.slow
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
