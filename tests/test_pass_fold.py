"""fold_constants(): constants, exact identities, clamp chains."""
from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import pytest

from matc.ir import fragments as ir
from matc.ir.fragments import (Alternative, Binding, Blender, BlendType, Clamp, Color, Geometry, Material, Matrix,
                     Noise, Output, Ramp, RampPoint, RampType, Span, View)
from matc.ir.printer import format_material
from matc.passes import fold_constants, prune_dead, run_pipeline
from matc.passes.fold import fold_constants_counted

FIXTURE = Path(__file__).parent / "fixtures" / "passes" / "fold.ir"
INF, NAN = math.inf, math.nan
S = Span("f.mat", 5, 2, 5, 9)


def bits(v):
    return tuple(-1 if x != x else struct.unpack("<q", struct.pack("<d", x))[0] for x in v)


def folded(frags):
    """The pipeline's result for ``frags`` + an output showing the last one; the
    output's front fragment."""
    frags = dict(frags)
    last = list(frags)[-1]
    frags[999] = Output("color", last)
    out, diags = run_pipeline(Material("m", frags))
    assert diags == []
    return out, out.fragments[out.fragments[999].front]


def test_a_constant_subgraph_becomes_one_color_keeping_the_span():
    out, front = folded({1: Color(0.25, 0.5, 1.0), 2: Color(2.0, 2.0, 2.0),
                         3: Blender(BlendType.MULTIPLY, 1, 2), 4: Clamp(True, 1.0, 1.0, 1.0, data=3, span=S,
                                                                         name="capped")})
    assert isinstance(front, Color) and front.rgb == (0.5, 1.0, 1.0)
    assert front.span == S and front.name == "capped"
    assert len(out.fragments) == 2


@pytest.mark.parametrize("a, b, op, want", [
    ((0.0,) * 3, (0.0,) * 3, BlendType.DIVIDE, (NAN,) * 3),
    ((INF,) * 3, (INF,) * 3, BlendType.SUBTRACT, (NAN,) * 3),
    ((1.0, -1.0, 0.0), (0.0, 0.0, -0.0), BlendType.DIVIDE, (INF, -INF, NAN)),
    ((-0.0,) * 3, (0.0,) * 3, BlendType.ADD, (0.0,) * 3),
    ((1e308,) * 3, (10.0,) * 3, BlendType.MULTIPLY, (INF,) * 3),
    ((5e-324,) * 3, (0.5,) * 3, BlendType.MULTIPLY, (0.0,) * 3),
])
def test_nan_and_inf_fold_to_what_the_runtime_computes(a, b, op, want):
    _, front = folded({1: Color(*a), 2: Color(*b), 3: Blender(op, 1, 2)})
    assert bits(front.rgb) == bits(want)


def test_fade_folds_exactly_at_its_ends_even_past_inf():
    # control 1 gives A untouched even though B is inf (inf * 0 would be NaN)
    _, front = folded({1: Color(0.5, 0.5, 0.5), 2: Color(INF, INF, INF), 3: Color(1.0, 1.0, 1.0),
                       4: Blender(BlendType.FADE, 1, 2, 3)})
    assert front.rgb == (0.5, 0.5, 0.5)


def test_non_fade_blend_ignores_a_surface_control():
    _, front = folded({1: Color(1.0, 2.0, 3.0), 2: View(), 3: Blender(BlendType.ADD, 1, 1, 2)})
    assert front.rgb == (2.0, 4.0, 6.0)


def test_ramp_and_matrix_of_constants():
    pts = (RampPoint(0.0, 0.0, 0.0, 0.0), RampPoint(1.0, 1.0, 2.0, 4.0))
    _, front = folded({1: Color(0.5, 0.0, 0.0), 2: Ramp(RampType.LINEAR, ir.RampChannel.RED, 1, pts)})
    assert front.rgb == (0.5, 1.0, 2.0)
    m = (0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    _, front = folded({1: Color(1.0, 2.0, 3.0), 2: Matrix(m, 1)})
    assert front.rgb == (2.0, 1.0, 6.0)


def test_a_zero_matrix_is_constant_whatever_it_reads():
    _, front = folded({1: Geometry("map_u"), 2: Matrix((0.0,) * 16, 1)})
    assert bits(front.rgb) == bits((0.0, 0.0, 0.0))


def test_surface_fragments_noise_and_alternatives_are_never_constant():
    for tail in (Noise(mapping=1), Alternative(1, None), ir.Texture(3, mapping=1)):
        _, front = folded({1: Color(0.5, 0.5, 0.5), 2: tail})
        assert type(front) is type(tail)


IDENT = [
    (BlendType.MULTIPLY, "x", (1.0,) * 3), (BlendType.MULTIPLY, (1.0,) * 3, "x"),
    (BlendType.DIVIDE, "x", (1.0,) * 3), (BlendType.SUBTRACT, "x", (0.0,) * 3),
    (BlendType.ADD, "x", (-0.0,) * 3), (BlendType.ADD, (-0.0,) * 3, "x"),
]
NOT_IDENT = [
    (BlendType.ADD, "x", (0.0,) * 3),          # -0.0 + 0.0 = +0.0
    (BlendType.ADD, (0.0,) * 3, "x"),
    (BlendType.SUBTRACT, "x", (-0.0,) * 3),    # -0.0 - -0.0 = +0.0
    (BlendType.DIVIDE, (1.0,) * 3, "x"),
    (BlendType.MULTIPLY, "x", (0.0,) * 3),     # NaN, inf
    (BlendType.MULTIPLY, "x", (1.0, 1.0, -1.0)),
    (BlendType.ADD, "x", (-0.0, -0.0, 0.0)),
]


def _blend(op, a, b):
    frags = {1: Geometry("map_u", "map_v")}
    ids = []
    for k, side in enumerate((a, b)):
        if side == "x":
            ids.append(1)
        else:
            frags[10 + k] = Color(*side)
            ids.append(10 + k)
    frags[3] = Blender(op, *ids)
    return frags


@pytest.mark.parametrize("op, a, b", IDENT)
def test_exact_identities_bypass_the_blender(op, a, b):
    out, front = folded(_blend(op, a, b))
    assert isinstance(front, Geometry)
    assert list(out.fragments) == [1, 999]


@pytest.mark.parametrize("op, a, b", NOT_IDENT)
def test_near_identities_are_left_alone(op, a, b):
    _, front = folded(_blend(op, a, b))
    assert isinstance(front, Blender)


@pytest.mark.parametrize("control, side", [((1.0,) * 3, "a"), ((0.0,) * 3, "b"), ((-0.0,) * 3, "b"),
                                           ((1.0, 0.0, 1.0), None), ((0.5,) * 3, None)])
def test_fade_with_a_constant_control(control, side):
    frags = {1: Geometry("map_u"), 2: View(), 3: Color(*control), 4: Blender(BlendType.FADE, 1, 2, 3)}
    _, front = folded(frags)
    want = {"a": Geometry, "b": View, None: Blender}[side]
    assert isinstance(front, want)


@pytest.mark.parametrize("is_min, limit, bypass", [
    (True, (INF,) * 3, True), (False, (-INF,) * 3, True), (True, (-INF,) * 3, False),
    (True, (INF, INF, 1e308), False), (False, (INF,) * 3, False), (True, (NAN,) * 3, False),
])
def test_clamp_identities(is_min, limit, bypass):
    _, front = folded({1: View(), 2: Clamp(is_min, *limit, data=1)})
    assert isinstance(front, View if bypass else Clamp)


def test_matrix_identity_including_negative_zeros_and_the_fourth_column():
    m = list(ir.IDENTITY16)
    m[1], m[3], m[15], m[12] = -0.0, NAN, 7.0, INF      # -0.0 terms are skipped; column/row 4 unused
    _, front = folded({1: View(), 2: Matrix(tuple(m), 1)})
    assert isinstance(front, View)
    m[5] = 1.0000000000000002
    _, front = folded({1: View(), 2: Matrix(tuple(m), 1)})
    assert isinstance(front, Matrix)


def test_clamp_chains_in_one_direction_combine_to_the_tighter_limit():
    frags = {1: View(), 2: Clamp(True, 1.0, -0.0, NAN, data=1), 3: Clamp(True, 0.5, 0.0, 2.0, data=2),
             4: Clamp(True, 3.0, 3.0, -INF, data=3, span=S)}
    out, front = folded(frags)
    assert isinstance(front, Clamp) and front.data == 1 and front.span == S
    assert bits(front.limit) == bits((0.5, -0.0, NAN))
    assert len(out.fragments) == 3


def test_clamp_chains_in_opposite_directions_stay():
    out, front = folded({1: View(), 2: Clamp(True, 1.0, 1.0, 1.0, data=1), 3: Clamp(False, 0.0, 0.0, 0.0, data=2)})
    assert isinstance(front, Clamp) and isinstance(out.fragments[front.data], Clamp)


def test_identity_chains_collapse_in_one_pass():
    frags = {1: View(), 2: Color(1.0, 1.0, 1.0)}
    prev = 1
    for i in range(10, 20):
        frags[i] = Blender(BlendType.MULTIPLY, prev, 2)
        prev = i
    frags[999] = Output("color", prev, 15)
    m = Material("m", frags, bindings=(Binding("last", 19, uses=1),))
    out, stats = fold_constants_counted(m)
    assert out.fragments[999].front == 1 and out.fragments[999].back == 1
    assert stats.identities == 10 and stats.total == 10
    assert out.bindings[0].fragment == 1
    assert list(prune_dead(out).fragments) == [1, 999]


def test_fold_alone_keeps_ids_and_order_and_leaves_pruning_to_prune():
    m = Material("m", {5: Color(1.0, 1.0, 1.0), 3: Color(2.0, 2.0, 2.0), 4: Blender(BlendType.ADD, 5, 3),
                       1: Output("color", 4)})
    out = fold_constants(m)
    assert list(out.fragments) == [5, 3, 4, 1]
    assert out.fragments[4].rgb == (3.0, 3.0, 3.0)


def test_nothing_to_fold_returns_the_same_material():
    m = Material("m", {1: View(), 2: Output("color", 1)})
    assert fold_constants(m) is m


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


def test_fixture():
    s = Span("f.mat", 1, 1, 1, 4)
    m = Material("folded", {
        1: Color(0.5, 0.5, 0.5, name="grey", span=s),
        2: Color(2.0, 2.0, 2.0),
        3: Blender(BlendType.MULTIPLY, 1, 2, name="bright", span=s),
        4: Geometry("map_u", "map_v", ""),
        5: Color(1.0, 1.0, 1.0),
        6: Blender(BlendType.MULTIPLY, 4, 5, name="same"),
        7: Blender(BlendType.ADD, 6, 3),
        8: Clamp(True, 1.0, 1.0, 1.0, data=7),
        9: Clamp(True, 0.5, 2.0, 0.5, data=8),
        10: Color(0.0, 0.0, 0.0),
        11: Color(0.0, 0.0, 0.0),
        12: Blender(BlendType.DIVIDE, 10, 11, name="nan"),
        13: Output("color", 9, 12),
    })
    f, stats = fold_constants_counted(m)
    text = (format_material(m) + "--- after fold\n" + format_material(f)
            + f"--- {stats.constants} constants, {stats.identities} identities, {stats.clamps} clamp chains\n")
    if os.environ.get("MATC_UPDATE_FIXTURES"):
        FIXTURE.write_text(text)
    assert text == FIXTURE.read_text()
