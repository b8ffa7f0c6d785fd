"""Ramp: a colour looked up along one channel of the mapping input.

Choices where the published text is open (documented in matc-language(7)):
below the first position the first colour, above the last the last; NaN in
gives NaN out.  SQUARE picks the closest point (ties go to the lower one), as
the published text says; LINEAR interpolates; SMOOTH applies smoothstep
3t^2 - 2t^3 within the segment.  A segment whose two positions coincide is
empty, so coincident positions never divide by zero.  Non-finite values
(ramp_weight, ramp_mix): a weight (after smoothing) of exactly 0 or 1 selects
that end's colour, so an input exactly on a point gives that point's colour
even when the neighbour's is inf or NaN; within a segment with an infinite end
a finite input takes the finite end's colour (the weight is 0 below +inf, 1
above -inf), never ``inf / inf``.
"""
from __future__ import annotations

import math

from matc.ir.fragments import Ramp, RampType
from matc.semantics.xp import BLACK


def ramp_weight(xp, v, p0, p1):
    """How far ``v`` (finite, p0 <= v < p1) is along the segment: (v - p0) /
    (p1 - p0), except at an infinite end, where the finite input is infinitely
    far from it (``inf / inf`` would be NaN): 0 (the lower colour) when p1 is
    +inf, else 1 (the upper colour) when p0 is -inf."""
    t = xp.div(v - p0, p1 - p0)
    t = xp.where(p0 == -math.inf, 1.0, t)
    return xp.where(p1 == math.inf, 0.0, t)


def ramp_mix(xp, c0, c1, t):
    """``c0 * (1 - t) + c1 * t``, except that a weight of exactly 0 or 1 selects
    that colour, so a point's colour is exact at the point and an inf or NaN
    on the other end does not leak in (``inf * 0``)."""
    mixed = c0 * (1.0 - t) + c1 * t
    return xp.where(t == 0.0, c0, xp.where(t == 1.0, c1, mixed))


def ramp(xp, frag: Ramp, x):
    """Ramp lookup.  Besides the common operations it uses ``xp.segment(v,
    positions)`` and ``xp.take(seq, i)``.  Every branch is computed and then
    selected with ``where``, so every namespace performs the same IEEE
    operations in the same order."""
    v = x[int(frag.channel)]
    pts = frag.points
    if not pts:
        return BLACK
    nan = math.nan
    first, last = pts[0], pts[-1]
    if len(pts) == 1:
        return tuple(xp.where(xp.isnan(v), nan, c) for c in first.rgb)
    pos = tuple(p.pos for p in pts)
    i = xp.segment(v, pos)
    found = i >= 0
    j = xp.where(found, i, 0)
    k = j + 1
    p0, p1 = xp.take(pos, j), xp.take(pos, k)
    if frag.type == RampType.SQUARE:
        lower = (v - p0) <= (p1 - v)
    else:
        t = ramp_weight(xp, v, p0, p1)
        if frag.type == RampType.SMOOTH:
            t = t * t * (3.0 - 2.0 * t)
    out = []
    for ch in range(3):
        col = tuple(p.rgb[ch] for p in pts)
        c0, c1 = xp.take(col, j), xp.take(col, k)
        if frag.type == RampType.SQUARE:
            val = xp.where(lower, c0, c1)
        else:
            val = ramp_mix(xp, c0, c1, t)
        # unordered points (from decoded data): last colour, like "above the end"
        val = xp.where(found, val, last.rgb[ch])
        val = xp.where(v >= last.pos, last.rgb[ch], val)
        val = xp.where(v <= first.pos, first.rgb[ch], val)
        out.append(xp.where(xp.isnan(v), nan, val))
    return tuple(out)


def ramp_value(xp, frag: Ramp, inputs):
    return ramp(xp, frag, inputs.get("mapping", BLACK))
