"""Ramps and the sums of ramps that floor, fract and mod lower to, over the
bake plane's coordinates: across each wrap their value steps by a constant
(floor(4u) by 4, fract(8u) by 0) or by something that varies along the edge;
the first is affine plus a periodic term, what a mod or a noise of a whole
period then tiles; the second cannot tile."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from matc.compiler import compile_paths
from matc.frontend.loader import load_source
from matc.passes.tiling import Affine, analyse_tiling
from matc.ir.context import BakeContext
from matc.engines.evaluate import evaluate, output_root

STDLIB = Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials"
UV = 'geometry("map_u", "map_v", "")'


def _material(body: str):
    r = load_source(f"material m {{\n    output color(front: {body})\n}}\n", "m.mat")
    assert not [d for d in r.diagnostics if d.code.startswith("E")], r.diagnostics
    return r.materials[0]


def _analysis(m, label="color"):
    return analyse_tiling(m, output_root(m, label, "front"), "front", BakeContext())


def _codes(body: str) -> list:
    return [d.code for d in _analysis(_material(body)).diagnostics]


def test_fract_of_a_whole_number_of_repeats_tiles():
    assert "W720" not in _codes(f'fract({UV} * 8)')
    assert "W720" not in _codes('step(0.5, fract(geometry("map_u", "", "") * 3))')
    # a whole repeat across both wraps: diagonal stripes meet themselves
    assert "W720" not in _codes('fract(geometry("map_u", "map_u", "map_u") + geometry("map_v", "map_v", "map_v"))')


def test_a_ramp_whose_edges_differ_does_not():
    assert "W720" in _codes('floor(geometry("map_u", "", "") * 8)')         # 0 at one edge, 8 at the other
    assert "W720" in _codes('fract(geometry("map_u", "", "") * 2.5)')        # half a repeat left over
    # across the u wrap it steps by 0, across the v wrap by fract(y + 0.5) - fract(y): not one number
    assert "W720" in _codes('fract(geometry("map_u", "map_u", "map_u") + geometry("map_v", "map_v", "map_v") * 0.5)')


def test_floor_steps_by_its_whole_span_and_the_ramp_that_bent_it_is_named():
    m = _material(f'floor({UV} * rgb(4, 8, 0))')
    a = _analysis(m)
    x, y, _ = a.shapes[output_root(m, "color", "front")]
    assert isinstance(x, Affine) and (x.cu, x.cv) == (4.0, 0.0) and x.warped
    assert isinstance(y, Affine) and (y.cu, y.cv) == (0.0, 8.0)
    assert [d.code for d in a.diagnostics] == ["W720"] and "non-linear function of 4u and of 8v" in \
        a.diagnostics[0].message and a.diagnostics[0].span.line == 2


@pytest.mark.parametrize("body", [
    f"mod(floor({UV} * rgb(4, 8, 1)) + 0.5, rgb(4, 8, 1))",                  # brick's number per brick
    f"noise(perlin, mod(floor({UV} * 12) + 0.5, 12) * 0.61 + 0.3)",          # tiles' tint per tile
    f"fract({UV} * 4 + matrix(floor({UV} * 8), [0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]))",  # courses
    f"noise(perlin, ({UV} * 4 + matrix(floor({UV} * 8), [0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1])) * 12)",
])
def test_the_stdlib_tile_patterns_tile_and_their_edges_meet(body):
    m = _material(body)
    a = _analysis(m)
    assert not [d for d in a.diagnostics if d.code in ("W720", "W721")], a.diagnostics
    assert _edges_meet(m, "color", BakeContext(noise_tiling=a.noise))


@pytest.mark.parametrize("name", ["brick", "tiles", "marble"])
def test_brick_tiles_and_marble_tile_with_no_warning_and_their_edges_meet(name):
    (m,) = compile_paths([str(STDLIB / f"{name}.mat")]).program.materials
    for label in ("color", "displacement"):
        a = _analysis(m, label)
        assert a.tiles and not a.diagnostics, [d.message for d in a.diagnostics]
        assert _edges_meet(m, label, BakeContext(noise_tiling=a.noise))
        if a.noise:         # the periods it chose are what makes them meet
            assert not _edges_meet(m, label, BakeContext())


def _edges_meet(m, label, ctx, n=129) -> bool:
    """The output at u = 1 is the output at u = 0 (for n values of v), and at
    v = 1 that at v = 0: the texture's next repeat starts where it began
    (float32 rounding apart)."""
    t = np.linspace(0.0, 1.0, n)
    for edge in ("u", "v"):
        vals = []
        for e in (0.0, 1.0):
            u, v = (np.full(n, e), t) if edge == "u" else (t, np.full(n, e))
            pts = {"u": u, "v": v, "position": (u, v, np.zeros(n)), "normal": (0.0, 0.0, 1.0),
                   "eye": (0.0, 0.0, 1.0), "view": (0.0, 0.0, 1.0)}
            vals.append(evaluate(m, label, "front", points=pts, context=ctx))
        if not np.allclose(vals[0], vals[1], rtol=0.0, atol=1e-4):
            return False
    return True
