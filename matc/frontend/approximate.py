"""The built-ins that lower to ramps: placeholders made while lowering,
resolved into ramp fragments once the graph exists and its ranges are known.

Lowering makes, for each such call, a linear ramp without points that reads
the argument (a *placeholder*) and a Pending that says what it stands for.
``resolve`` then visits the placeholders dependencies first (``sin(sin(x))``
needs the inner one's range), asks the value-range analysis for the
argument's range per channel, fits a piecewise-linear function (matc.frontend.fit)
and replaces the placeholder by the ramps, summed by add blenders.

A ramp reads one channel and writes a colour.  Where the argument is grey
(its three channels provably equal: noise, a geometry fragment reading one
layer thrice, arithmetic of such) and the call's constants are too, one
chain of ramps with grey points does; otherwise each channel has its own
chain, whose points are zero in the other two channels, and the three are
summed (adding zeros is exact), so colour arguments work per channel as in GLSL.
"""
from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass
from typing import Mapping, Optional

from matc.diagnostics import Note, diag
from matc.ir import fragments as ir
from matc.ir.fragments import BlendType, RampChannel, RampType, Span, fragment_key, ramp_point

#: The default target error of an approximation (an 8-bit channel's step is 1/255).
DEFAULT_APPROX_ERROR = 1.0 / 1024
#: Ramps one call may lower to, per channel: past this the range is too wide
#: for the target (fract over [0, 10000] would need 445 ramps).
MAX_RAMPS_PER_CALL = 16
#: The breakpoints those ramps hold: each shares its first with the one before.
MAX_POINTS_PER_CALL = MAX_RAMPS_PER_CALL * (ir.RAMP_MAX_POINTS - 1) + 1

#: Built-ins whose lowering is an approximation (their error is reported);
#: the others that lower to ramps are exact up to rounding.
APPROXIMATED = frozenset({"sin", "cos", "pow", "sqrt"})
#: Built-ins that lower to ramps without needing their argument's range.
RANGE_FREE = frozenset({"step", "smoothstep"})
RAMP_LOWERED = APPROXIMATED | {"floor", "fract", "mod"} | RANGE_FREE


def parse_approx_error(text) -> float:
    """A target error as the command line and matc.toml write it: a number
    (0.001, 1e-3) or a fraction (1/1024), above 0 and at most 1; ValueError
    (saying so) otherwise.  The one check of the value, for --approx-error
    and the configuration's approx-error alike."""
    try:
        if isinstance(text, bool):
            value = math.nan
        elif isinstance(text, str) and "/" in text:
            num, den = text.split("/", 1)
            value = float(num) / float(den)
        else:
            value = float(text)
    except (ValueError, ZeroDivisionError, TypeError, OverflowError):   # OverflowError: an int past 1e308
        value = math.nan
    if not (0.0 < value <= 1.0):
        shown = repr(text) if len(repr(text)) <= 40 else repr(text)[:30] + "..."
        raise ValueError(f"an approximation error must be a number above 0 and at most 1, such as 1/1024 "
                         f"or 0.001, not {shown}")
    return value


@dataclass(frozen=True)
class Pending:
    """A call lowered to a placeholder: ``fid`` is the placeholder ramp."""
    fid: int
    func: str
    consts: tuple            # per channel, the call's constants (an exponent, a divisor, edges)
    span: Optional[Span]


@dataclass(frozen=True)
class Fitted:
    """One call lowered to ramps that approximate it, as fitted: what its
    N121 note says, kept as numbers (Material.approximations) for the
    language server's hints."""
    span: Optional[Span]     # the call's
    func: str
    error: float             # the bound on |f - ramps| over the argument's range (max over channels)
    target: float
    ramps: int

    @property
    def error_text(self) -> str:
        """The bound as N121 writes it: three digits, rounded up."""
        return _up(self.error)


def exact_value(func: str, consts: tuple, x: tuple) -> tuple:
    """The call's value at a constant argument (float64, per channel)."""
    import numpy as np
    from matc.frontend.fit import curve_for
    with np.errstate(all="ignore"):
        return tuple(float(curve_for(func, consts[c]).f(np.float64(x[c]))) for c in range(3))


# --------------------------------------------------------------------------- grey


def grey_fragments(frags: Mapping[int, ir.Fragment], order) -> set:
    """The fragments (of ``order``, dependencies first) whose three channels
    are provably equal wherever they are evaluated."""
    grey: set = set()

    def g(ref) -> bool:
        return ref is None or ref in grey

    def same(a, b, c) -> bool:
        return fragment_key(ir.Color(a, a, a)) == fragment_key(ir.Color(a, b, c))

    for i in order:
        f = frags[i]
        if isinstance(f, ir.Color):
            ok = same(*f.rgb)
        elif isinstance(f, ir.Noise):
            ok = True
        elif isinstance(f, (ir.Geometry, ir.Texture)):
            ok = f.layer_r == f.layer_g == f.layer_b
        elif isinstance(f, ir.Blender):
            ok = g(f.data_a) and g(f.data_b) and (f.type != BlendType.FADE or g(f.control))
        elif isinstance(f, ir.Clamp):
            ok = same(*f.limit) and g(f.data)
        elif isinstance(f, ir.Matrix):
            rows = [f.matrix[4 * r:4 * r + 3] for r in range(3)]
            ok = rows[0] == rows[1] == rows[2] or (g(f.data) and len({sum(r) for r in rows}) == 1)
        elif isinstance(f, ir.Ramp):
            ok = bool(f.points) and all(same(*p.rgb) for p in f.points)
        elif isinstance(f, ir.Alternative):
            ok = g(f.alt_a) and g(f.alt_b)
        else:
            ok = False
        if ok:
            grey.add(i)
    return grey


# --------------------------------------------------------------------------- resolving


@dataclass(frozen=True)
class Lowered:
    """How one channel of a call lowered: its chain of ramps and error."""
    chain: tuple             # tuples of (position, value), one per ramp
    error: float             # the bound on |f - chain| over the range (0: exact up to rounding)
    low: float
    high: float


@functools.lru_cache(maxsize=1024)
def fit_channel(func: str, k: tuple, lo: float, hi: float, target: float) -> Lowered:
    """The ramps for one channel over [lo, hi] with error within ``target``;
    raises ValueError (with the reason) where it cannot be done.  Remembered:
    a function called on many equal ranges is fitted once.  (numpy
    is loaded here, not with the module: lint without these calls needs none.)"""
    import numpy as np
    from matc.frontend import fit
    curve = fit.curve_for(func, k)
    if func == "step":
        # The point before keeps float32 right at the edge: there the two
        # floats are one, and a ramp's first point would win.
        e = k[0]
        below = max(e - max(1.0, abs(e)), -sys.float_info.max)     # step(-1e308, x): not at -inf
        return Lowered((((below, 0.0), (math.nextafter(e, -math.inf), 0.0), (e, 1.0)),), 0.0, lo, hi)
    if func == "smoothstep":
        e0, e1 = k
        pts = ((e0, 0.0), (e1, 1.0)) if e0 < e1 else ((e1, 1.0), (e0, 0.0))
        return Lowered((pts,), 0.0, lo, hi)
    jumps = curve.jump_count(lo, hi)
    if 2 * jumps + 2 > MAX_POINTS_PER_CALL:
        raise ValueError(f"its argument's range [{_num(lo)}, {_num(hi)}] crosses {_count(jumps)} steps, more than "
                         f"{MAX_RAMPS_PER_CALL} ramps can hold; narrow it with clamp(x, lo, hi)")
    if func in ("pow", "sqrt") and lo < 0.0 and not float(k[0] if func == "pow" else 0.5).is_integer():
        raise ValueError(f"its argument can be negative (down to {_num(lo)}), where a power of "
                         f"{_num(k[0] if func == 'pow' else 0.5)} is not a number; wrap it in max(x, 0)")
    with np.errstate(all="ignore"):
        ends = curve.f(np.array([lo, lo / 2 + hi / 2, hi]))
    if not np.all(np.isfinite(ends)) or not math.isfinite(hi - lo):
        raise ValueError(f"it is not finite over its argument's range [{_num(lo)}, {_num(hi)}]; "
                         "narrow the argument with clamp(x, lo, hi)")
    # Refused before any fitting where the curve alone says the ramps cannot
    # hold it; and the fitting stops as soon as they cannot: either way the
    # work is bounded whatever the range and the target.
    # (every segment the fit makes is within the tolerance it aims at, below the target)
    at_least = min(curve.min_points(lo, hi, target * fit.AIM), fit.float_count(lo, hi))
    if func in APPROXIMATED and at_least > MAX_POINTS_PER_CALL:
        raise _too_many(lo, hi, target, at_least)
    if func in APPROXIMATED and _rounding(((lo, float(np.max(np.abs(ends)))),)) > target:
        raise _rounding_over(lo, hi, target)
    tolerance = target * fit.AIM
    if func not in APPROXIMATED:
        # Linear between its steps, so a chord there is exact but for rounding,
        # which a tiny target must not split into a point a float; (a step the
        # jump search missed still splits its chord.)
        tolerance = max(tolerance, 64.0 * sys.float_info.epsilon * max(abs(lo), abs(hi), float(np.max(np.abs(ends)))))
    for _ in range(4):
        try:
            points = fit.fit(curve, lo, hi, tolerance, MAX_POINTS_PER_CALL)
        except fit.TooManyPoints:
            raise _too_many(lo, hi, target) from None
        chain = fit.chain_points(points)
        if len(chain) > MAX_RAMPS_PER_CALL:
            raise _too_many(lo, hi, target)
        error = fit.chain_error(curve, chain) + _rounding(points)
        if func not in APPROXIMATED or error <= target:
            return Lowered(chain, error if func in APPROXIMATED else 0.0, lo, hi)
        if _rounding(points) > target:      # finer ramps round no less
            raise _rounding_over(lo, hi, target)
        tolerance /= 2.0
    raise ValueError(f"its error over [{_num(lo)}, {_num(hi)}] stays above {_num(target)}")


def _rounding_over(lo: float, hi: float, target: float) -> ValueError:
    return ValueError(f"over its argument's range [{_num(lo)}, {_num(hi)}] the rounding of its values alone is "
                      f"more than an error of {_num(target)}; allow more error (--approx-error) or narrow the "
                      "argument with clamp(x, lo, hi)")


def _too_many(lo: float, hi: float, target: float, at_least: float = 0.0) -> ValueError:
    need = f" (at least {_count(at_least)} points)" if at_least else ""
    return ValueError(f"over its argument's range [{_num(lo)}, {_num(hi)}] it needs more than "
                      f"{MAX_RAMPS_PER_CALL} ramps of {ir.RAMP_MAX_POINTS} points{need} for an error of "
                      f"{_num(target)}; narrow it with clamp(x, lo, hi) or allow more error (--approx-error)")


def _count(n) -> str:
    """A count that may be past any float (10^400 steps is inf)."""
    return "more than 1e308" if n > 1e308 else f"{n:.3g}" if n >= 1e6 else str(int(n))


def _rounding(points) -> float:
    """What rounding in the ramps and adds can add between the samples."""
    from matc.frontend.fit import ramps_needed
    return 8.0 * sys.float_info.epsilon * max((abs(y) for _, y in points), default=0.0) * ramps_needed(len(points))


def _num(x: float) -> str:
    return f"{x:.6g}"


def _channel_spans(rng) -> tuple:
    """Per channel, the (lo, hi) of a Range's numbers; a channel that can only
    be NaN has none, and a one-point ramp at 0 does for it (NaN in, NaN out)."""
    return tuple((0.0, 0.0) if iv.empty else (iv.lo, iv.hi) for iv in rng.channels)


def resolve(frags: dict, pending: list, target: float, ranges, skip: set,
            fitted: Optional[list] = None) -> tuple[dict, list]:
    """Replace every placeholder of ``pending`` in ``frags`` by its ramps,
    dependencies first; (the new fragments, the diagnostics: a note per
    approximation, an error per range that cannot be bounded); each
    approximation's Fitted goes to ``fitted`` too, where given.  ``ranges``
    is a matc.passes.ranges.RangeAnalysis of the graph as it grows.  Placeholders
    in ``skip`` (whose argument failed, or that lie on a cycle) and those
    that fail become one-point ramps of NaN, quietly."""
    from matc.ir.graph import CycleError, dependencies_first

    frags = dict(frags)
    diags: list = []
    by_id = {p.fid: p for p in pending}

    def reads(i):
        return [r for r in ir.links(frags[i]) if r in frags]

    try:
        order = [i for i in dependencies_first(sorted(by_id), reads) if i in by_id]
    except CycleError:
        order = sorted(by_id)
    next_id = max(frags, default=0) + 1
    for fid in order:
        p, holder = by_id[fid], frags[fid]
        ramps = None
        if fid not in skip and holder.mapping in frags:
            ramps = _lower(p, frags, holder.mapping, target, ranges, diags, fitted)
        if ramps is None:
            frags[fid] = _replace(holder, points=(ir.RampPoint(0.0, math.nan, math.nan, math.nan),))
        else:
            next_id = _sum_into(frags, fid, ramps, holder.name, p.span, next_id)
    return frags, diags


def _lower(p: Pending, frags: dict, arg: int, target: float, ranges, diags: list, fitted: Optional[list]):
    """The ramps (reading ``arg``) that ``p`` lowers to; None after an error (in ``diags``)."""
    from matc.ir.graph import dependencies_first
    sub = dependencies_first([arg], lambda i: [r for r in ir.links(frags[i]) if r in frags])
    if p.func in RANGE_FREE:
        per_channel, zero = ((0.0, 0.0),) * 3, (False,) * 3
    else:
        rng = ranges.range_of(frags, arg)
        per_channel = _channel_spans(rng)
        # a channel that is a constant where the function is 0 adds nothing (unless it may be NaN)
        zero = tuple(lo == hi and not iv.may_nan and exact_value(p.func, (k,) * 3, (lo,) * 3)[0] == 0.0
                     for (lo, hi), iv, k in zip(per_channel, rng.channels, p.consts))
    grey = arg in grey_fragments(frags, sub) and len(set(p.consts)) == 1
    channels = (0,) if grey else tuple(c for c in range(3) if not zero[c]) or (0,)
    unbounded = [c for c in channels if not all(map(math.isfinite, per_channel[c]))]
    if unbounded:
        diags.append(_unbounded(p, unbounded, per_channel, grey,
                                [frags[i] for i in ranges.unbounded_origins(frags, arg)]))
        return None
    lowered = {}
    for c in channels:
        try:
            lowered[c] = fit_channel(p.func, p.consts[c], *per_channel[c], target)
        except ValueError as e:
            diags.append(diag("E120", f"{p.func}() cannot be lowered to ramps: {e}", p.span))
            return None
    kind = RampType.SMOOTH if p.func == "smoothstep" else RampType.LINEAR
    ramps = [ir.Ramp(kind, RampChannel(c), arg, _points(part, c, grey), span=p.span)
             for c, low in lowered.items() for part in low.chain]
    if p.func in APPROXIMATED and any(low.low != low.high for low in lowered.values()):
        diags.append(_note(p, lowered, len(ramps), target, grey))
        if fitted is not None:
            fitted.append(Fitted(p.span, p.func, max(low.error for low in lowered.values()), target, len(ramps)))
    return ramps


def _points(part, c: int, grey: bool) -> tuple:
    """A fitted part's (x, y) as ramp points: y in every channel where grey,
    else in channel ``c`` and 0 in the others (a channel at a time: a generator
    per point was most of the lowering of 2,000 calls to ramps)."""
    point = ramp_point
    if grey:
        return tuple([point(x, y, y, y) for x, y in part])
    if c == 0:
        return tuple([point(x, y, 0.0, 0.0) for x, y in part])
    if c == 1:
        return tuple([point(x, 0.0, y, 0.0) for x, y in part])
    return tuple([point(x, 0.0, 0.0, y) for x, y in part])


def _sum_into(frags: dict, fid: int, ramps: list, name, span, next_id: int) -> int:
    """``ramps`` summed by add blenders, the sum at ``fid`` (what links to
    the placeholder needs no change), the rest at new ids from ``next_id``;
    the next id still free."""
    if len(ramps) == 1:
        frags[fid] = _replace(ramps[0], name=name)
        return next_id
    acc = next_id
    frags[acc] = ramps[0]
    next_id += 1
    for k, r in enumerate(ramps[1:]):
        frags[next_id] = r
        last = k == len(ramps) - 2
        blend = ir.Blender(BlendType.ADD, acc, next_id, None, span=span, name=name if last else None)
        next_id += 1
        if last:
            frags[fid] = blend
        else:
            frags[next_id] = blend
            acc = next_id
            next_id += 1
    return next_id


def _replace(f, **kw):
    import dataclasses
    return dataclasses.replace(f, **kw)


def _note(p: Pending, lowered: dict, ramps: int, target: float, grey: bool):
    error = max(low.error for low in lowered.values())
    spans = "; ".join(f"{'x' if grey else ('red', 'green', 'blue')[c]} in [{_num(low.low)}, {_num(low.high)}]"
                      for c, low in lowered.items())
    points = sum(len(part) for low in lowered.values() for part in low.chain)
    return diag("N121", f"{p.func}() is approximated by {ramps} ramp{'s' if ramps != 1 else ''} "
                        f"({points} points) over {spans}: max error {_up(error)} (target {_num(target)})", p.span)


def _up(x: float) -> str:
    """``x`` to three significant digits, rounded up: a bound stays a bound.
    In decimal, which a subnormal bound (1e-322) cannot underflow."""
    if x <= 0.0 or not math.isfinite(x):
        return f"{x:.3g}"
    from decimal import Decimal     # here, not at import: a bake that prints no N121 never loads decimal
    near = Decimal(f"{x:.3g}")
    if float(near) < x * (1.0 - 1e-9):        # rounded down: one unit of the third digit up
        near += Decimal(1).scaleb(near.adjusted() - 2)
    return f"{float(near):.3g}"


def _unbounded(p: Pending, channels: list, spans: tuple, grey: bool, origins: list):
    if grey or len(channels) == 3:
        which, (lo, hi) = "its argument", spans[channels[0]]
    else:
        which = " and ".join(("red", "green", "blue")[c] for c in channels) + " of its argument"
        lo, hi = spans[channels[0]]
    return diag("E120", f"{p.func}() lowers to ramps over the range its argument takes, but {which} has no "
                        f"bounded range (the analysis finds [{_num(lo)}, {_num(hi)}]): wrap the argument in "
                        "clamp(x, lo, hi), or declare the range of the layer or animation it reads in the "
                        "scene file", p.span,
                [Note(f"{_origin(f)} has no bounded range", f.span) for f in origins[:3]])


def _origin(f: ir.Fragment) -> str:
    """What a fragment whose range is unbounded is, in the author's words."""
    if isinstance(f, ir.Animation):
        return f'animation("{f.label}")'
    if isinstance(f, ir.Geometry):
        layers = sorted({x for x in (f.layer_r, f.layer_g, f.layer_b) if x})
        return "geometry layer " + ", ".join(f'"{x}"' for x in layers)
    if isinstance(f, ir.Texture):
        return f"the bitmap of node {f.bitmap}"
    if isinstance(f, ir.Blender) and f.type == BlendType.DIVIDE:
        return "a division by a range holding 0"
    return f"a {f.TYPE.name.lower()} fragment"
