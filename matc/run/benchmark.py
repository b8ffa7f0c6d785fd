"""The speed/accuracy trade of baking one material, measured (``matc bench``).

For each size, the material is baked (in memory, through ``matc.engines.bands``'s
banded ``bake_array``, so exactly what ``matc bake`` computes, minus the
file) at every combination of precision (float32, float64), samples per
pixel (1, 4, 16) and, when the output reads an alternative, path A and B.
Each bake is compared with the reference of its size: float64, 64 samples,
path A (the path a renderer prefers).  So path-B rows say what the fallback
costs against the real thing, not only its own rounding.

Measures, per row:

* ``seconds``: wall time of the bake (time.perf_counter), the best of
  ``repeat`` runs, without tracing.
* ``peak_mib``: the peak of memory allocated through Python's allocators
  during one more run of the bake (``memory="separate"``, the default; with
  "inline" the timed run itself is traced, which saves the extra run and
  costs the timing a few per cent), above what was allocated before it,
  measured with tracemalloc (numpy reports its array buffers to
  tracemalloc, so arrays count; the interpreter and libraries' own static
  memory do not).  Includes the result image.  None when not measured.
* ``max_abs_error``: the largest |bake - reference| over all pixels and
  channels; NaN against NaN and equal infinities count as equal, NaN or inf
  against anything else as an infinite error.
* ``psnr_db``: 10 log10(1 / MSE) over all pixels and channels, peak 1 (the
  linear [0, 1] range textures store): inf for an exact match.
"""
from __future__ import annotations

import math
import time
import tracemalloc
from dataclasses import asdict, dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from matc.engines.bands import BakeSettings, bake_array, check_settings
from matc.ir.context import BakeContext
from matc.diagnostics import MatcError, diag
from matc.engines.evaluate import needed, output_root
from matc.ir.fragments import Alternative, Material

PRECISIONS = ("float32", "float64")
SAMPLES = (1, 4, 16)
SIZES = (64, 128)
REFERENCE = ("float64", 64)        # precision, samples
QUICK_SIZES = (64,)
QUICK_SAMPLES = (1, 4)


@dataclass(frozen=True)
class Row:
    width: int
    height: int
    precision: str
    samples: int
    alternative: str
    seconds: float
    peak_mib: Optional[float]
    max_abs_error: float
    psnr_db: float
    reference: bool = False

    @property
    def points(self) -> int:
        return self.width * self.height * self.samples


@dataclass(frozen=True)
class Bench:
    material: str
    label: str                   # the output label benched
    side: str
    alternatives: tuple          # the paths benchmarked: ("a",) or ("a", "b")
    rows: tuple = field(default_factory=tuple)
    memory: str = "separate"     # how peak_mib was measured (MEMORY)
    recommendation: Optional["Recommendation"] = None


@dataclass(frozen=True)
class Recommendation:
    """The settings a bake of the material at its real size should use: the
    samples --samples auto chooses, the cheaper precision where the dearer
    one changes no output step, and the engine auto bakes them with."""
    width: int
    height: int
    target: str                 # the output's encoding: "8-bit", "16-bit", "half"
    sampling: object            # matc.run.sampling.SamplingChoice (float32)
    precision: str
    precision_steps: float      # float32 against float64 at those samples, in output steps
    engine: str
    engine_why: str

    def line(self) -> str:
        s = self.sampling
        sampled = (f"sampling error {s.error_steps:.2g} of a step against {s.reference} samples" if s.probe_pixels
                   else "the output is constant")
        if not s.met:
            sampled += ", above the target of 0.5: hard edges"
        return (f"recommended for {self.width}x{self.height} {self.target}: --samples {s.samples} --precision "
                f"{self.precision} --engine {self.engine} ({sampled}; float32 differs from float64 by "
                f"{self.precision_steps:.2g} steps; {self.engine_why})")

    def to_json(self) -> dict:
        return {"width": self.width, "height": self.height, "target": self.target,
                "samples": self.sampling.to_json(), "precision": self.precision,
                "precision_steps": _num(self.precision_steps), "engine": self.engine, "engine_why": self.engine_why,
                "line": self.line()}


def recommend(material: Material, context: BakeContext, *, label: str, side: str, width: int, height: int,
              kind: str = "png", bits: Optional[int] = None) -> Recommendation:
    """What a bake to a ``kind`` file at ``width`` x ``height`` should use (see
    Recommendation)."""
    from matc.run import sampling
    from matc.engines.bands import resolve_engine
    st = BakeSettings(label=label, side=side, width=width, height=height, precision="float32")
    check_settings(st)
    enc = sampling.encoding_for(kind, bits, role=st.role)
    choice = sampling.choose_samples(material, st, context, enc)
    pixels = sampling.probe_pixels(width, height)
    n = choice.samples
    if choice.probe_pixels:
        p32 = sampling.probe(material, st, context, n, pixels)
        p64 = sampling.probe(material, replace(st, precision="float64"), context, n, pixels)
        steps = sampling.error_steps(p32, p64, enc)[0]
    else:
        steps = 0.0
    precision = "float32" if steps < 0.5 else "float64"
    engine, passed = resolve_engine(BakeSettings(label=label, side=side, width=width, height=height, samples=n,
                                                 precision=precision, engine="auto"), material)
    why = "what auto takes here" if not passed else "auto passes over " + "; ".join(passed)
    return Recommendation(width, height, enc.target, choice, precision, steps, engine, why)


def uses_alternative(material: Material, output: str, side: str, context: BakeContext) -> bool:
    """Whether the output side reads an alternative under either choice."""
    root = output_root(material, output, side)
    for pick in ("a", "b"):
        ctx = context.replace(alternative=pick, alternatives={})
        if any(isinstance(material.fragments[f], Alternative) for f in needed(material, root, ctx)):
            return True
    return False


def compare(got: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(max abs error, PSNR in dB with peak 1) of ``got`` against ``ref``."""
    a = got.astype(np.float64)
    b = ref.astype(np.float64)
    with np.errstate(all="ignore"):
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        d = np.where(same, 0.0, np.abs(a - b))
        d = np.where(np.isnan(d), np.inf, d)
        worst = float(d.max()) if d.size else 0.0
        mse = float(np.mean(d * d)) if d.size else 0.0
    if mse == 0.0:
        return worst, math.inf
    if not math.isfinite(mse):      # an infinite (or overflowing) error: no signal survives
        return worst, -math.inf
    return worst, 10.0 * math.log10(1.0 / mse)


def _timed(material, settings, context, repeat):
    best, px = math.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        px = bake_array(material, settings, context)
        best = min(best, time.perf_counter() - t0)
    return px, best


def _traced(material, settings, context):
    """(pixels, seconds, peak MiB) of one bake under tracemalloc."""
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        t0 = time.perf_counter()
        px = bake_array(material, settings, context)
        secs = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if started:
            tracemalloc.stop()
    return px, secs, max(0, peak - base) / (1 << 20)


MEMORY = ("separate", "inline", "off")


def run_bench(material: Material, context: Optional[BakeContext] = None, *, label: str = "color",
              side: str = "front", sizes: Sequence = SIZES, samples: Sequence[int] = SAMPLES,
              precisions: Sequence[str] = PRECISIONS, alternatives: Optional[Sequence[str]] = None,
              repeat: int = 1, memory: str = "separate", progress=None,
              target: Optional[tuple] = None, target_kind: str = "png", target_bits: Optional[int] = None) -> Bench:
    """Bake ``material`` over the grid and compare each bake with its size's
    reference.  ``sizes`` holds N or (W, H); ``alternatives`` None means
    ("a", "b") when the output reads an alternative, else ("a",).
    ``memory`` is one of MEMORY (see the module docstring).
    ``target`` (W, H): also recommend settings for a bake of that size to a
    ``target_kind`` file (:func:`recommend`).
    ``progress(text)`` is told what runs next."""
    context = context or BakeContext()
    sizes = [(s, s) if isinstance(s, int) else tuple(s) for s in sizes]
    if memory not in MEMORY:
        raise MatcError([diag("E901", f"memory must be one of {', '.join(MEMORY)}, not '{memory}'")])
    for p in precisions:
        if p not in PRECISIONS:
            raise MatcError([diag("E901", f"precision must be float32 or float64, not '{p}'")])
    if alternatives is None:
        alternatives = ("a", "b") if uses_alternative(material, label, side, context) else ("a",)
    for (w, h) in sizes:
        for n in list(samples) + [REFERENCE[1]]:
            check_settings(BakeSettings(label=label, side=side, width=w, height=h, samples=n))
    rows = []
    ref_p, ref_n = REFERENCE
    for (w, h) in sizes:
        def bake(precision, n, alt):
            ctx = context.replace(alternative=alt, alternatives={})
            st = BakeSettings(label=label, side=side, width=w, height=h, samples=n, precision=precision)
            if progress:
                progress(f"{w}x{h} {precision} {n} sample{'s' if n != 1 else ''} path {alt}")
            if memory == "inline":
                return _traced(material, st, ctx)
            px, secs = _timed(material, st, ctx, repeat)
            peak = _traced(material, st, ctx)[2] if memory == "separate" else None
            return px, secs, peak

        ref, secs, peak = bake(ref_p, ref_n, alternatives[0])
        for alt in alternatives:
            for precision in precisions:
                for n in samples:
                    if (precision, n, alt) == (ref_p, ref_n, alternatives[0]):
                        continue
                    px, s2, p2 = bake(precision, n, alt)
                    err, psnr = compare(px, ref)
                    rows.append(Row(w, h, precision, n, alt, s2, p2, err, psnr))
        rows.append(Row(w, h, ref_p, ref_n, alternatives[0], secs, peak, 0.0, math.inf, reference=True))
    advice = None
    if target is not None:
        if progress:
            progress(f"choosing settings for {target[0]}x{target[1]}")
        advice = recommend(material, context.replace(alternative=alternatives[0], alternatives={}), label=label,
                           side=side, width=target[0], height=target[1], kind=target_kind, bits=target_bits)
    return Bench(material.name, label, side, tuple(alternatives), tuple(rows), memory, advice)


# --------------------------------------------------------------------------- reports


def _num(x: Optional[float]):
    """A JSON-able number: non-finite values as the strings "inf", "-inf", "nan"."""
    if x is None or (isinstance(x, float) and math.isfinite(x)) or isinstance(x, int):
        return x
    return "nan" if x != x else ("inf" if x > 0 else "-inf")


def to_json(bench: Bench, file: Optional[str] = None) -> dict:
    rows = []
    for r in bench.rows:
        d = asdict(r)
        d["points"] = r.points
        for k in ("seconds", "peak_mib", "max_abs_error", "psnr_db"):
            d[k] = _num(d[k])
        rows.append(d)
    return {
        "format": "matc-bench", "version": 1, "file": file, "material": bench.material,
        "output": bench.label, "side": bench.side, "alternatives": list(bench.alternatives),
        "reference": {"precision": REFERENCE[0], "samples": REFERENCE[1], "alternative": bench.alternatives[0]},
        "memory": bench.memory,
        "memory_unit": "MiB, tracemalloc peak above the start of the bake",
        "rows": rows,
        "recommendation": bench.recommendation.to_json() if bench.recommendation is not None else None,
    }


def _fmt_err(x: float) -> str:
    if x == 0:
        return "0"
    return f"{x:.2e}" if math.isfinite(x) else str(x)


def _fmt_psnr(x: float) -> str:
    return f"{x:.1f}" if math.isfinite(x) else str(x)


def format_table(bench: Bench, file: Optional[str] = None) -> str:
    """The human table: one line per bake, the reference last in each size."""
    from matc.display import display, display_path
    # Names come from the input (a JSON or VML file may put anything in them).
    head = (f"matc bench: {display(bench.material)} ({display(bench.label)}, {bench.side})"
            + (f" from {display_path(file)}" if file else "")
            + f"; reference: {REFERENCE[0]}, {REFERENCE[1]} samples, path {bench.alternatives[0]}\n")
    cols = ("size", "path", "precision", "samples", "time ms", "Mpt/s", "peak MiB", "max abs err", "PSNR dB")
    lines = [cols]
    for r in bench.rows:
        rate = r.points / r.seconds / 1e6 if r.seconds > 0 else math.inf
        lines.append((f"{r.width}x{r.height}", r.alternative, r.precision, str(r.samples),
                      f"{r.seconds * 1e3:.1f}", f"{rate:.1f}",
                      "-" if r.peak_mib is None else f"{r.peak_mib:.1f}",
                      _fmt_err(r.max_abs_error), _fmt_psnr(r.psnr_db) + ("  (reference)" if r.reference else "")))
    widths = [max(len(l[i]) for l in lines) for i in range(len(cols) - 1)]
    out = [head]
    for l in lines:
        cells = [c.ljust(widths[i]) if i < 3 else c.rjust(widths[i]) for i, c in enumerate(l[:-1])]
        out.append("  ".join(cells) + "  " + l[-1] + "\n")
    if bench.recommendation is not None:
        out.append(bench.recommendation.line() + "\n")
    return "".join(out)
