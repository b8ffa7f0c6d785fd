"""The noise fragment: Perlin or point noise of the mapping input, as grey.

``xp.noise(base, x, y, z, period)`` is the lattice walk (numpy:
matc.engines.noise; GLSL: backends/glsl/lib/noise.glsl, both over
:mod:`noise_tables`); NaN where a coordinate is not finite.  This module maps
it to the type's range: ZERO_TO_ONE of Perlin is ``0.5 * s + 0.5``, which
stays in [0, 1] in every precision because s is in [-1, 1] and both
operations are exact at the ends; point MINUS_ONE_TO_ONE is ``2 * p - 1``,
exact for the same reason.

Tiling (``matc bake --tileable``; matc.passes.tiling decides each noise
fragment's :class:`Tiling`).  The lattice repeats every PERIOD cells on every
axis; a tiled noise repeats every ``period`` cells of its axis instead: both
walks wrap a coordinate into (-PERIOD, PERIOD) as always, take the integer
cell c = floor of it, and hash corner c + d as :func:`wrap_cell` (c + d, period),
so corner cells repeat with the period while the fractions, fades and
gradients are unchanged.  Period PERIOD is exactly the untiled noise.  A
period that divides PERIOD holds at every coordinate; another holds while the
coordinate stays inside (-PERIOD, PERIOD), which the analysis checks.  Where
the texture spans a fractional number of cells, the analysis scales the
coordinate first (``scale``, computed here in the namespace, so every
realisation performs the same multiplication).
"""
from __future__ import annotations

from dataclasses import dataclass

from matc.ir.fragments import Noise
from matc.semantics.noise_tables import PERIOD
from matc.semantics.xp import BLACK

#: NoiseType -> (lattice, in the type's range)
KINDS = {
    0: ("perlin", lambda xp, s: s * xp.const(0.5) + xp.const(0.5)),
    1: ("perlin", lambda xp, s: s),
    2: ("point", lambda xp, s: s),
    3: ("point", lambda xp, s: s * xp.const(2.0) - xp.const(1.0)),
}

#: The untiled lattice: every axis repeats after PERIOD cells.
UNTILED = (PERIOD, PERIOD, PERIOD)


@dataclass(frozen=True)
class Tiling:
    """How one noise fragment tiles the bake plane: per lattice axis (x, y,
    z), its period in cells (1 to PERIOD; PERIOD: the lattice's own) and the
    factor its coordinate is multiplied by first (1.0: none)."""
    period: tuple = UNTILED
    scale: tuple = (1.0, 1.0, 1.0)


def wrap_cell(i, period: int):
    """Cell ``i`` (an int or an integer array, -2 PERIOD < i < 2 PERIOD) of
    an axis repeating every ``period`` cells: i mod period, in [0, period).
    Written with a positive left operand, where GLSL's ``%`` is defined."""
    return (i + 2 * PERIOD * period) % period


def in_range(xp, kind: int, x, y, z, period: tuple = UNTILED):
    """The value of noise type ``kind`` at (x, y, z): one channel."""
    base, scale = KINDS[kind]
    return scale(xp, xp.noise(base, x, y, z, period))


def tiling_of(frag: Noise, fid, context) -> dict:
    """The keyword arguments of :func:`noise_value` that the bake context
    gives (its ``noise_tiling``, by fragment id)."""
    tiling = getattr(context, "noise_tiling", None) or {}
    got = tiling.get(fid)
    return {"tiling": got} if got is not None else {}


def noise_value(xp, frag: Noise, inputs, tiling: Tiling = Tiling()):
    m = inputs.get("mapping", BLACK)
    x, y, z = (c if s == 1.0 else c * xp.const(s) for c, s in zip(m, tiling.scale))
    n = in_range(xp, int(frag.type), x, y, z, tiling.period)
    return (n, n, n)
