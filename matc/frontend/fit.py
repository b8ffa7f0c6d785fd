"""Piecewise-linear ramps for functions the fragments cannot compute.

A linear ramp is a piecewise-linear function of one channel.  A *curve* is
the exact function (float64 numpy) with what the fitting needs to know
about it: a bound on |f''| over an interval (so that an error measured at
samples bounds the error between them), and its jumps (a jump at ``d`` is
two consecutive floats, ``prev(d)`` and ``d``, so no input falls between).

``fit`` picks breakpoints greedily: each segment is as long as it can be
with its error bound within the tolerance, its end found among many tried
at once (``_chord_errors``: numpy's cost is per operation), and it stops
as soon as it passes the breakpoints its caller can use; a curve's
``min_points`` bounds from below what any fit needs, so that a hopeless
range is refused before fitting.  ``chain_points`` cuts the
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
import struct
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
    # (lo, hi, error) -> a lower bound on the breakpoints any fit within that error
    # needs (0: none known); it refuses a hopeless range before any fitting
    min_points: Callable = lambda lo, hi, error: 0
    singular: bool = False          # whether the curvature can be unbounded (pow near 0)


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
        top, bottom = hi / scale, lo / scale
        if not (math.isfinite(top) and math.isfinite(bottom)):     # mod(x, 5e-324): past any count
            return math.inf
        steps = max(0, math.floor(top) - math.floor(bottom))
        return steps if steps < 2 ** 1000 else math.inf             # floor over [-1e308, 1e308]: no float holds it

    def jumps(lo, hi):
        ks = np.arange(math.floor(lo / scale) + 1, math.floor(hi / scale) + 1, dtype=float)
        found = (_refine_jump(piece, k * scale) for k in ks)
        return tuple(u for u in found if lo <= u and _next(u) <= hi)
    return count, jumps


def float_count(lo: float, hi: float) -> int:
    """How many floats lie in [lo, hi] (finite, lo <= hi): no fit needs more
    breakpoints, whatever its curve (no input falls between two floats)."""
    def ordinal(x: float) -> int:
        i = struct.unpack("<q", struct.pack("<d", x))[0]
        return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)
    return ordinal(hi) - ordinal(lo) + 1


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


#: The integral of sqrt(|sin|) over a half period.
_HALF_PERIOD_ROOT = 2.396280469471184


def _root_sin_integral(lo: float, hi: float) -> float:
    """A lower bound on the integral of sqrt(|sin x|) over [lo, hi]: the whole
    half periods exactly, the ends (each within one half period, where the
    integrand is concave) by the trapezoid rule, which falls short of a
    concave function's integral."""
    first, last = math.ceil(lo / math.pi), math.floor(hi / math.pi)
    if last - first > 1e15:                 # no float end left to integrate apart
        return (last - first) * _HALF_PERIOD_ROOT
    pieces = [(lo, hi)] if first > last else [(lo, first * math.pi), (last * math.pi, hi)]
    ends = 0.0
    for a, b in pieces:
        if b > a:
            y = np.sqrt(np.abs(np.sin(np.linspace(a, b, 65))))
            ends += float(np.sum(y[1:] + y[:-1])) * (b - a) / 128.0
    return max(last - first, 0) * _HALF_PERIOD_ROOT + ends


def _wave_points(phase: float):
    """Breakpoints sin (phase 0) or cos (phase pi/2) needs at least over [lo,
    hi] for an error: the larger of two bounds.  No chord within the error is
    longer than (250 error)^(1/3): the longest is centred on a zero, where the
    curve is straightest, h^3/125 is its error for small h, and 250 leaves a
    factor 2.  And a fit's segment is about sqrt(8 error / |f''|) long, so
    it needs about the integral of sqrt(|f''| / (8 error)); three quarters of
    that are claimed (the tests check both against the fit).  Past an error
    of 0.01 only this: under an error of 1 no chord spans 4 pi (it would hold
    x, x + pi and x + 2 pi with the curve at 1, -1 and 1, and a line cannot
    come within 1 of all three); from 1 on, none (a chord of [0, 2 pi k] is
    within 1)."""
    def points(lo: float, hi: float, error: float) -> float:
        if not math.isfinite(hi - lo):
            return math.inf if error < 1.0 else 0.0
        if error > 0.01:
            return (hi - lo) / (4.0 * math.pi) if error < 1.0 else 0.0
        chords = (hi - lo) / (250.0 * error) ** (1.0 / 3.0)
        return max(chords, 0.75 * _root_sin_integral(lo + phase, hi + phase) / math.sqrt(8.0 * error))
    return points


def _pow_points(p: float):
    """Three quarters of the breakpoints the fit's density sqrt(|f''| / (8
    error)) asks for, integrated over the range (a segment's error is about
    h^2/8 |f''|; the quarter leaves room for the greedy fit's luck; the tests
    check it against the fit).  Infinite where the integral is (a negative
    power over a range holding 0)."""
    k = abs(p * (p - 1.0))

    def antiderivative(x: float) -> float:          # of sqrt(|x|^(p-2)), from 0 (p > 0) or from inf (p < 0)
        try:
            return abs(x) ** (p / 2.0) / (p / 2.0)
        except (OverflowError, ZeroDivisionError):
            return math.inf

    def points(lo: float, hi: float, error: float) -> float:
        if k == 0.0 or lo == hi:
            return 0.0
        if lo < 0.0 < hi:
            if p < 0.0:
                return math.inf
            length = antiderivative(lo) + antiderivative(hi)
        else:
            length = abs(antiderivative(hi) - antiderivative(lo))
        return 0.75 * math.sqrt(k / (8.0 * error)) * length
    return points


def sin_curve() -> Curve:
    return Curve(np.sin, _one, min_points=_wave_points(0.0))


def cos_curve() -> Curve:
    return Curve(np.cos, _one, min_points=_wave_points(math.pi / 2))


def pow_curve(p: float) -> Curve:
    return Curve(lambda x: np.power(x, p), _pow_curvature(p), min_points=_pow_points(p), singular=p < 2.0)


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
    """The error bound of the chord over [a, b]: what _chord_errors computes
    for many ends at once (the tests hold it to this)."""
    fa, fb = curve.f(np.float64(a)), curve.f(np.float64(b))
    return error_bound(curve, a, b, lambda x: fa + (x - a) * ((fb - fa) / (b - a)))


#: Where a segment's samples lie, as shares of it (np.linspace's own arithmetic).
_SHARES = np.arange(SAMPLES, dtype=float) / (SAMPLES - 1)
#: Shares from either end where a singular segment's samples crowd (see _samples).
_CROWD = 2.0 ** -np.arange(1, 1075, dtype=float)


def _chord_errors(curve: Curve, a: float, ends: np.ndarray, tolerance: float = math.inf) -> np.ndarray:
    """``_chord_error(curve, a, e)`` for every e of ``ends`` (all above a)
    in a few array operations (NaN where it is not a number): the fitting
    asks about many ends at once, and numpy's cost is per operation.  An end
    whose segment is over ``tolerance`` may get a smaller error, still over it."""
    with np.errstate(all="ignore"):
        return _chord_errors_quiet(curve, a, ends, tolerance)


def _chord_errors_quiet(curve: Curve, a: float, ends: np.ndarray, tolerance: float) -> np.ndarray:
    # The curvature over [a, e] is a supremum: it grows with e, so the two
    # extreme ends mostly say for all.
    if not curve.singular or math.isfinite(curve.curvature(np.float64(a), ends[-1])):
        return _chord_rows(curve, a, ends, False)
    singular = ~np.isfinite(curve.curvature(np.full(len(ends), a), ends))
    out = np.empty(len(ends))
    if not singular.all():
        out[~singular] = _chord_rows(curve, a, ends[~singular], False)
    # A singular segment's bound costs a thousand samples more; where its
    # error at the usual samples is over already, that says enough.
    out[singular] = _sampled_errors(curve, a, ends[singular])
    fine = singular & (out <= tolerance)
    if fine.any():
        out[fine] = _chord_rows(curve, a, ends[fine], True)
    return out


def _sampled_errors(curve: Curve, a: float, ends: np.ndarray) -> np.ndarray:
    """The chords' largest error at their SAMPLES samples: less than their bound."""
    s = a + (ends - a)[:, None] * _SHARES
    s[:, -1] = ends
    fa = curve.f(np.float64(a))
    gs = fa + (s - a) * ((curve.f(ends) - fa) / (ends - a))[:, None]
    return np.max(np.abs(curve.f(s) - gs), axis=1)


def _chord_rows(curve: Curve, a: float, ends: np.ndarray, crowd: bool) -> np.ndarray:
    """error_bound of the chords from a to ``ends``, one row of samples each."""
    width = ends - a
    s = a + width[:, None] * _SHARES
    s[:, -1] = ends
    if crowd:
        s = np.sort(np.concatenate([s, a + width[:, None] * _CROWD, ends[:, None] - width[:, None] * _CROWD],
                                   axis=1), axis=1)
    fa = curve.f(np.float64(a))
    gs = fa + (s - a) * ((curve.f(ends) - fa) / width)[:, None]
    fs = curve.f(s)
    e = np.abs(fs - gs)
    step = s[:, 1:] - s[:, :-1]
    between = step * (step / 8.0 * curve.curvature(s[:, :-1], s[:, 1:]))     # (a 1e308 step: 0, not inf * 0)
    if crowd:
        rise = np.abs(fs[:, 1:] - fs[:, :-1]) + np.abs(gs[:, 1:] - gs[:, :-1])
        between = np.where(np.isfinite(between), between, rise)
    return np.max(np.maximum(e[:, :-1], e[:, 1:]) + between, axis=1)


# --------------------------------------------------------------------------- fitting


class TooManyPoints(ValueError):
    """The fit needs more breakpoints than it was allowed (``limit``)."""

    def __init__(self, limit: int):
        super().__init__(f"more than {limit} breakpoints")
        self.limit = limit


#: Segment lengths tried at once around a guess: half to twice it, steps of 2^(1/4).
_LADDER = 2.0 ** np.linspace(-1.0, 1.0, 9)
#: Lengths tried at once where the guess was far off: 2 to 2^64 times the nearest tried.
_WIDE = 2.0 ** np.arange(1.0, 65.0)
#: Ends tried at once around a predicted one: within 1.2%, steps of half a thousandth.
_BAND = 1.0 + 5e-4 * np.arange(-24.0, 25.0)
#: Ends tried at once between a good end and a bad one, where the band missed.
_REFINE = 24


def _try(curve: Curve, x0: float, ends: np.ndarray, tolerance: float, good, bad):
    """``good`` and ``bad`` (each (end, error), or None) narrowed by the
    segments from x0 to ``ends`` (increasing): the last end within
    ``tolerance`` before the first one over it."""
    errors = _chord_errors(curve, x0, ends, tolerance)
    over = ~(errors <= tolerance)           # NaN is over
    i = int(np.argmax(over)) if over.any() else len(ends)
    if i:
        good = (float(ends[i - 1]), float(errors[i - 1]))
    if i < len(ends):
        bad = (float(ends[i]), float(errors[i]))
    return good, bad


def _predicted(x0: float, good: tuple, bad: tuple, tolerance: float) -> float:
    """Where the error reaches the tolerance, from a power law through the
    bracket's two errors (a smooth curve's chord error grows as h^2)."""
    (g, eg), (b, eb) = good, bad
    hg, hb = g - x0, b - x0
    q = math.log(eb / eg) / math.log(hb / hg) if 0.0 < eg < eb and math.isfinite(eb) and hg > 0.0 else 2.0
    return x0 + hg * (tolerance / eg) ** (1.0 / q) if eg > 0.0 and q > 0.0 else g / 2 + b / 2


def _inside(ends: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The distinct ``ends`` (increasing) strictly between lo and hi."""
    ends = ends[(ends > lo) & (ends < hi)]
    return ends[np.concatenate(([True], ends[1:] != ends[:-1]))] if ends.size else ends


def _segment_end(curve: Curve, x0: float, b: float, tolerance: float, guess: float) -> float:
    """The end of the segment from x0 (towards b): as far as its error bound
    allows, to a thousandth of its length (the error grows with the length),
    never x0 itself.  Each round tries many ends at once: a ladder around the
    last segment's length, then a band around where the two ends of the
    bracket say the error reaches the tolerance; two rounds, mostly."""
    good, bad, ladder = None, None, _LADDER
    h = guess
    while bad is None:              # a bracket: good within, bad over the tolerance
        h = max(h, _next(x0) - x0)
        ends = _inside(np.append(np.minimum(x0 + h * ladder, b), b), x0, math.inf)     # b: the rest may be one
        if ends.size == 0:          # the ladder underflows: the next float is the shortest segment
            ends = np.array([_next(x0)])
        good, bad = _try(curve, x0, ends, tolerance, good, bad)
        if bad is None:             # all within: longer, by up to 2^64 at once
            if good[0] == b:
                return b
            h, ladder = good[0] - x0, _WIDE
        elif good is None and bad[0] != _next(x0):     # all over: shorter
            bad, h, ladder = None, bad[0] - x0, 1.0 / _WIDE[::-1]
    if good is None:
        return bad[0]
    mid = _predicted(x0, good, bad, tolerance)
    ends = _inside(mid + (mid - x0) * (_BAND - 1.0), good[0], bad[0])
    while bad[0] - good[0] > 1e-3 * (good[0] - x0) and ends.size:
        good, bad = _try(curve, x0, ends, tolerance, good, bad)
        ends = _inside(np.linspace(good[0], bad[0], _REFINE + 2), good[0], bad[0])
    return good[0]


def _fit_piece(curve: Curve, a: float, b: float, tolerance: float, xs: list, limit: float) -> None:
    """Append to ``xs`` the breakpoints from a to b (both included) of a
    continuous piece; TooManyPoints as soon as ``xs`` holds more than ``limit``."""
    xs.append(a)
    guess = b - a
    while xs[-1] < b:
        if len(xs) > limit:
            raise TooManyPoints(int(limit))
        x0 = xs[-1]
        end = _segment_end(curve, x0, b, tolerance, min(guess, b - x0) or (b - x0))
        guess = end - x0
        xs.append(end)
    if len(xs) > limit:
        raise TooManyPoints(int(limit))


def fit(curve: Curve, lo: float, hi: float, tolerance: float, limit: float = math.inf) -> tuple:
    """Breakpoints (x, f(x)) of a piecewise-linear approximation of ``curve``
    over [lo, hi], every segment within ``tolerance`` (a jump is two
    consecutive floats); TooManyPoints as soon as it needs more than
    ``limit`` of them (so the work is bounded by what the caller can use)."""
    xs: list = []
    start = lo
    with np.errstate(all="ignore"):         # a range near the largest float overflows its ladders
        for u in curve.jumps(lo, hi):
            if u >= start:
                _fit_piece(curve, start, u, tolerance, xs, limit)
            start = _next(u)
        _fit_piece(curve, start, hi, tolerance, xs, limit)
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
    from matc.semantics.numpy_xp import NumpyMath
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
    with np.errstate(all="ignore"):
        return _chain_error(curve, chain)


def _chain_error(curve: Curve, chain: tuple) -> float:
    xs = sorted({p for part in chain for p, _ in part})
    segments = [(a, a) if _next(a) == b else (a, b) for a, b in zip(xs[:-1], xs[1:])] + [(xs[-1], xs[-1])]
    samples = [segment_samples(curve, a, b) for a, b in segments]
    values = np.split(chain_value(chain, np.concatenate(samples)), np.cumsum([len(s) for s in samples])[:-1])
    return max(sampled_bound(curve, s, g) for s, g in zip(samples, values))
