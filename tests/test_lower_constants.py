"""Constants of two literals (``3 / 10``, ``rgb(i / 10, ...)``) are evaluated
without a scratch graph (lower_constants.literal_binop): their values must be
the bits the folder gives the same expression in the graph, and the bits the
scratch graph gives (an expression the fast path does not take), with the
same errors in the same order."""
from __future__ import annotations

import itertools
import struct

import pytest

from matc.frontend.loader import load_source
from matc.ir.fragments import Color, Output
from matc.passes import run_pipeline

LITERALS = ("0", "-0.0", "0.1", "3", "-7.5", "1e308", "-1e308", "5e-324", "2.2250738585072014e-308", "(2)", "-(0.5)")
OPS = ("+", "-", "*", "/")


def bits(x: float) -> int:
    return -1 if x != x else struct.unpack("<q", struct.pack("<d", x))[0]


def lowered(src: str):
    r = load_source(src, "t.mat")
    assert not [d for d in r.diagnostics if d.level >= 2], r.diagnostics
    return r.materials[0]


def rgb_value(expr: str) -> tuple:
    """The colour rgb(expr, expr, expr) lowers to: the constant path."""
    m = lowered(f"material m {{\n    output color(front: rgb({expr}, {expr}, {expr}))\n}}\n")
    (c,) = [f for f in m.fragments.values() if isinstance(f, Color)]
    return tuple(map(bits, c.rgb))


def folded_value(expr: str) -> tuple:
    """The colour the folder makes of ``expr`` lowered into the graph."""
    m, diags = run_pipeline(lowered(f"material m {{\n    output color(front: {expr})\n}}\n"))
    out = next(f for f in m.fragments.values() if isinstance(f, Output))
    return tuple(map(bits, m.fragments[out.front].rgb))


@pytest.mark.parametrize("op", OPS)
def test_two_literals_give_the_folders_bits_and_the_scratch_graphs(op):
    for a, b in itertools.product(LITERALS, repeat=2):
        expr = f"{a} {op} {b}"
        fast = rgb_value(expr)
        assert fast == folded_value(expr), expr
        # x * 1 is exact for every x (NaN and -0.0 included) and not two literals: the scratch graph
        assert fast == rgb_value(f"({expr}) * 1"), expr


def test_a_hex_colour_operand_is_a_colour():
    src = "material m {\n    output color(front: ramp(geometry(\"map_u\", \"\", \"\")) { 0: #ff8000 * 0.5 })\n}\n"
    m = lowered(src)
    (ramp,) = [f for f in m.fragments.values() if type(f).__name__ == "Ramp"]
    assert tuple(map(bits, ramp.points[0].rgb)) == folded_value("#ff8000 * 0.5")
    assert ramp.points[0].rgb[1] != ramp.points[0].rgb[0]


def errors(src: str) -> list:
    return [(d.code, d.span.line, d.span.col) for d in load_source(src, "t.mat").diagnostics if d.level >= 2]


def test_both_operands_are_checked_where_lowering_recovers():
    src = "material m {\n    output color(front: rgb(1e400 / 1e-400, 0, 0))\n}\n"
    assert errors(src) == [("E102", 2, 29), ("E102", 2, 37)]


def test_in_a_function_the_first_error_unwinds():
    src = "fn f(x) = x * rgb(1e400 / 1e-400, 0, 0)\nmaterial m {\n    output color(front: f(1))\n}\n"
    assert errors(src) == [("E102", 1, 19)]


def test_a_colour_where_a_number_is_wanted_is_still_e107():
    src = "material m {\n    output color(front: rgb(#ff0000 / 2, 0, 0))\n}\n"
    assert errors(src) == [("E107", 2, 29)]
