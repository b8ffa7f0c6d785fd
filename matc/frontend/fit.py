"""Piecewise-linear ramps for functions the fragments cannot compute.

A linear ramp is a piecewise-linear function of one channel.  A *curve* is
the exact function (float64 numpy) with what the fitting needs to know
about it: a bound on |f''| over an interval (so that an error measured at
samples bounds the error between them), and its jumps (a jump at ``d`` is
two consecutive floats, ``prev(d)`` and ``d``, so no input falls between).

``fit`` picks breakpoints greedily: each segment is as long as it can be
with its error bound within the tolerance.  ``chain_points`` cuts the
breakpoints into ramps of at most RAMP_MAX_POINTS that are summed: each
ramp starts at the breakpoint the one before ends at and holds the values
less the value at its first breakpoint, so outside its span it adds 0 below and its whole rise
above, and the sum is the one piecewise-linear function.  ``error_bound``
measures a realised approximation against the curve: the largest sampled
error plus, per sample interval, what a function of bounded curvature can
do between samples ((dx)^2/8 * max|f''|).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from matc.ir.fragments import RAMP_MAX_POINTS

#: Samples per segment where the error is measured (the between-samples term
#: adds at most 1/256 of a segment's own error to the bound).
SAMPLES = 17
#: The share of the target error the fitting aims at; the rest absorbs rounding.
AIM = 0.9


@dataclass(frozen=True)
class Curve:
    """An exact function of one channel, as the fitting sees it."""
    f: Callable                     # float64 array -> float64 array
    curvature: Callable             # (a, b) arrays -> sup |f''| over each [a, b] (inf: unbounded)
    jumps: Callable = lambda lo, hi: ()     # the floats u in [lo, hi) after which f jumps (to its value at next(u))
    jump_count: Callable = lambda lo, hi: 0  # how many there are, without listing them


def _zero(a, b):
    return np.zeros(np.shape(a))


def _one(a, b):
    return np.ones(np.shape(a))


def _pow_curvature(p: float):
    k = abs(p * (p - 1.0))

    def curvature(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        if k == 0.0:
            return np.zeros(a.shape)
        far = np.maximum(np.abs(a), np.abs(b))
        near = np.where((a <= 0) & (b >= 0), 0.0, np.minimum(np.abs(a), np.abs(b)))
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            return k * (far ** (p - 2.0) if p >= 2.0 else near ** (p - 2.0))
    return curvature


def _int_jumps(y: float, piece):
    """Jumps near the multiples of y, where ``piece`` (which multiple of y
    the curve is on, computed from the curve itself) changes."""
    scale = abs(y)

    def count(lo, hi):
        return max(0, math.floor(hi / scale) - math.floor(lo / scale))

    def jumps(lo, hi):
        ks = np.arange(math.floor(lo / scale) + 1, math.floor(hi / scale) + 1, dtype=float)
        found = (_refine_jump(piece, k * scale) for k in ks)
        return tuple(u for u in found if lo <= u and _next(u) <= hi)
    return count, jumps


def _next(x: float) -> float:
    return float(np.nextafter(x, math.inf))


def _prev(x: float) -> float:
    return float(np.nextafter(x, -math.inf))


def _refine_jump(piece, d: float) -> float:
    """The float u near ``d`` after which ``piece`` changes: k * scale rounds,
    and so does x / scale, so the jump may be a few floats either side."""
    below, above = _prev(d), d
    for _ in range(64):
        for u in (below, above):
            if piece(np.float64(u)) != piece(np.float64(_next(u))):
                return u
        below, above = _prev(below), _next(above)
    return _prev(d)


def sin_curve() -> Curve:
    return Curve(np.sin, _one)


def cos_curve() -> Curve:
    return Curve(np.cos, _one)


def pow_curve(p: float) -> Curve:
    return Curve(lambda x: np.power(x, p), _pow_curvature(p))


def floor_curve() -> Curve:
    count, jumps = _int_jumps(1.0, np.floor)
    return Curve(np.floor, _zero, jumps, count)


def fract_curve() -> Curve:
    count, jumps = _int_jumps(1.0, np.floor)
    return Curve(lambda x: x - np.floor(x), _zero, jumps, count)


def mod_curve(y: float) -> Curve:
    """GLSL's mod, x - y * floor(x / y), as numpy's mod computes it (exactly:
    its own floor_divide can disagree with it by one next to a multiple)."""
    def piece(x):
        return np.round((x - np.mod(x, y)) / y)
    count, jumps = _int_jumps(y, piece)
    return Curve(lambda x: np.mod(x, y), _zero, jumps, count)


def step_curve(edge: float) -> Curve:
    def count(lo, hi):
        return int(lo < edge <= hi)
    return Curve(lambda x: np.where(x < edge, 0.0, 1.0), _zero,
                 lambda lo, hi: (_prev(edge),) if lo < edge <= hi else (), count)


def curve_for(func: str, k: tuple) -> Curve:
    """The exact function of a built-in lowered to ramps, with its constants ``k``."""
    if func == "sin":
        return sin_curve()
    if func == "cos":
        return cos_curve()
    if func == "pow":
        return pow_curve(k[0])
    if func == "sqrt":
        return pow_curve(0.5)
    if func == "floor":
        return floor_curve()
    if func == "fract":
        return fract_curve()
    if func == "mod":
        return mod_curve(k[0])
    if func == "step":
        return step_curve(k[0])
    if func == "smoothstep":
        e0, e1 = k
        t = lambda x: np.clip((x - e0) / (e1 - e0), 0.0, 1.0)     # noqa: E731
        return Curve(lambda x: t(x) * t(x) * (3.0 - 2.0 * t(x)), _one)
    raise AssertionError(func)


# --------------------------------------------------------------------------- error


def _samples(a: float, b: float, singular: bool) -> np.ndarray:
    s = np.linspace(a, b, SAMPLES)
    if singular:        # crowd the ends, where the curvature is unbounded
        t = 2.0 ** -np.arange(1, 1075, dtype=float)
        s = np.unique(np.concatenate([s, a + (b - a) * t, b - (b - a) * t]))
    return s


def segment_samples(curve: Curve, a: float, b: float) -> np.ndarray:
    """Where the error over [a, b] is measured."""
    if a == b:
        return np.array([a], dtype=float)
    return _samples(a, b, not np.isfinite(curve.curvature(np.float64(a), np.float64(b))))


def sampled_bound(curve: Curve, s: np.ndarray, gs: np.ndarray) -> float:
    """A bound on |f - g| over [s[0], s[-1]] from g's values ``gs`` at the
    samples ``s``, where g is linear there (up to rounding)."""
    fs = curve.f(s)
    e = np.abs(fs - gs)
    if not np.all(np.isfinite(e)):
        return math.inf
    if len(s) == 1:
        return float(e[0])
    lo, hi = s[:-1], s[1:]
    with np.errstate(invalid="ignore"):
        between = (hi - lo) ** 2 / 8.0 * curve.curvature(lo, hi)
    # Where the curvature is unbounded (pow at 0) the interval is tiny and f
    # monotone there: f and the line move at most their rise across it.
    rise = np.abs(fs[1:] - fs[:-1]) + np.abs(gs[1:] - gs[:-1])
    between = np.where(np.isfinite(between), between, rise)
    return float(np.max(np.maximum(e[:-1], e[1:]) + between))


def error_bound(curve: Curve, a: float, b: float, approx: Callable) -> float:
    """A bound on |f - approx| over [a, b], where ``approx`` is linear there
    (up to rounding)."""
    s = segment_samples(curve, a, b)
    return sampled_bound(curve, s, approx(s))


def _chord_error(curve: Curve, a: float, b: float) -> float:
    fa, fb = curve.f(np.float64(a)), curve.f(np.float64(b))
    return error_bound(curve, a, b, lambda x: fa + (x - a) * ((fb - fa) / (b - a)))


# --------------------------------------------------------------------------- fitting


def _fit_piece(curve: Curve, a: float, b: float, tolerance: float) -> list:
    """Breakpoints from a to b (both included) of a continuous piece."""
    xs = [a]
    while xs[-1] < b:
        x0 = xs[-1]
        if _chord_error(curve, x0, b) <= tolerance:
            xs.append(b)
            break
        good, bad = x0, b
        # to a thousandth of the segment; at most ~1075 halvings reach the
        # smallest float (pow(x, 0.1) near 0 needs segments of 1e-13)
        while good == x0 or bad - good > 1e-3 * (good - x0):
            mid = good + (bad - good) / 2.0
            if mid in (good, bad):
                break
            if _chord_error(curve, x0, mid) <= tolerance:
                good = mid
            else:
                bad = mid
        xs.append(good if good > x0 else bad)
    return xs


def fit(curve: Curve, lo: float, hi: float, tolerance: float) -> tuple:
    """Breakpoints (x, f(x)) of a piecewise-linear approximation of ``curve``
    over [lo, hi], every segment within ``tolerance`` (a jump is two
    consecutive floats)."""
    xs: list = []
    start = lo
    for u in curve.jumps(lo, hi):
        if u >= start:
            xs += _fit_piece(curve, start, u, tolerance)
        start = _next(u)
    xs += _fit_piece(curve, start, hi, tolerance)
    xs = np.array(xs, dtype=float)
    return tuple(zip(xs.tolist(), curve.f(xs).tolist()))


def chain_points(points: tuple) -> tuple:
    """``points`` cut into summed ramps of at most RAMP_MAX_POINTS (see the
    module's doc).  A cut never falls inside a jump: in float32 (GLSL, a half
    or float bake) the jump's two floats are one, and a ramp's end clamps."""
    if len(points) <= RAMP_MAX_POINTS:
        return (points,)
    out = []
    start = 0
    while start < len(points) - 1:
        end = min(start + RAMP_MAX_POINTS - 1, len(points) - 1)
        if end < len(points) - 1 and _next(points[end][0]) == points[end + 1][0]:
            end -= 1
        part = points[start:end + 1]
        base = part[0][1] if start else 0.0
        out.append(tuple((x, y - base) for x, y in part))
        start = end
    return tuple(out)


def ramps_needed(point_count: int) -> int:
    """Ramps for ``point_count`` breakpoints (one more where cuts dodge jumps)."""
    return max(1, math.ceil((point_count - 1) / (RAMP_MAX_POINTS - 2)))


def chain_value(chain: tuple, x: np.ndarray) -> np.ndarray:
    """What the summed linear ramps of ``chain`` compute, with the ramp
    fragment's own semantics (numpy, float64)."""
    from matc.ir.fragments import Ramp, RampPoint, RampType
    from matc.runtime.numpy_xp import NumpyMath
    from matc.semantics.ramp import ramp

    xp = NumpyMath(np.float64)
    x = np.asarray(x, dtype=np.float64)
    total = None
    with np.errstate(all="ignore"):
        for part in chain:
            frag = Ramp(RampType.LINEAR, points=tuple(RampPoint(p, y, y, y) for p, y in part))
            v = np.asarray(ramp(xp, frag, (x, x, x))[0], dtype=np.float64)
            total = v if total is None else total + v
    return total


def chain_error(curve: Curve, chain: tuple) -> float:
    """The bound on |f - chain| over the chain's span: the largest over the
    segments between breakpoints (the chain is linear there; a jump's two
    floats have no input between them), the chain evaluated once at all
    their samples."""
    xs = sorted({p for part in chain for p, _ in part})
    segments = [(a, a) if _next(a) == b else (a, b) for a, b in zip(xs[:-1], xs[1:])] + [(xs[-1], xs[-1])]
    samples = [segment_samples(curve, a, b) for a, b in segments]
    values = np.split(chain_value(chain, np.concatenate(samples)), np.cumsum([len(s) for s in samples])[:-1])
    return max(sampled_bound(curve, s, g) for s, g in zip(samples, values))
