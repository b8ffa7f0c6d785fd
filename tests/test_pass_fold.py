"""fold_constants() beyond what tests/fixtures/passes/fold.txt shows: depth."""
from __future__ import annotations

import pytest

from matc.ir.fragments import Blender, BlendType, Color, Material, Output
from matc.passes import run_pipeline


@pytest.mark.slow
def test_a_deep_constant_chain():
    n = 20_000
    frags = {0: Color(0.0, 0.0, 0.0), 1: Color(1.0, 1.0, 1.0)}
    prev = 0
    for i in range(2, n):
        frags[i] = Blender(BlendType.ADD, prev, 1)
        prev = i
    frags[n] = Output("color", prev)
    out, _ = run_pipeline(Material("deep", frags))
    assert out.fragments[out.fragments[n].front].rgb == (float(n - 2),) * 3
    assert len(out.fragments) == 2
