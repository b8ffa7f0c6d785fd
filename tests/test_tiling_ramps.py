"""A ramp over one axis's coordinate meets itself across the wrap when its
colours at the two edges agree (what fract and mod lower to)."""
from __future__ import annotations

from matc.frontend.loader import load_source
from matc.passes.tiling import analyse_tiling
from matc.runtime.context import BakeContext
from matc.runtime.evaluate import output_root


def _codes(body: str) -> list:
    r = load_source(f"material m {{\n    output color(front: {body})\n}}\n", "m.mat")
    assert not [d for d in r.diagnostics if d.code.startswith("E")], r.diagnostics
    m = r.materials[0]
    return [d.code for d in analyse_tiling(m, output_root(m, "color", "front"), "front", BakeContext()).diagnostics]


def test_fract_of_a_whole_number_of_repeats_tiles():
    assert "W720" not in _codes('fract(geometry("map_u", "map_v", "") * 8)')
    assert "W720" not in _codes('step(0.5, fract(geometry("map_u", "", "") * 3))')


def test_a_ramp_whose_edges_differ_does_not():
    assert "W720" in _codes('floor(geometry("map_u", "", "") * 8)')         # 0 at one edge, 8 at the other
    assert "W720" in _codes('fract(geometry("map_u", "", "") * 2.5)')        # half a repeat left over
    assert "W720" in _codes('fract(geometry("map_u", "map_u", "map_u") + geometry("map_v", "map_v", "map_v"))')
