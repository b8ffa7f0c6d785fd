"""How many samples per pixel a bake needs, chosen by measurement
(``--samples auto``).

A bake box-filters each pixel over a k x k stratified grid of samples.  Too
few samples alias: a checker finer than the pixels bakes to one of its
colours instead of their mean.  ``choose_samples`` measures the error
instead of guessing:

* probe pixels: PROBE_PIXELS pixels scattered over the image at the bake's
  real size (so the frequencies are the ones the bake meets), at fixed
  positions (deterministic): a sample of one-pixel tiles;
* the reference: those pixels at REFERENCE_SAMPLES (16 x 16) samples, in the
  bake's own precision (so the measure is the sampling error alone);
* candidates 1, 4, 9, ... 64 in turn: the largest difference from the
  reference over the probe pixels, in the file's encoding (sRGB-encoded for
  colour in 8- and 16-bit files, linear otherwise), measured in the output's
  quantisation steps (1/255 for 8-bit, 1/65535 for 16-bit, one unit in the
  last place of a half at the reference's value for EXR; float EXRs use
  half's step: no count reaches a float's);
* the choice: the smallest count whose error is below half a step.  Where
  none is, the largest (64, or what a wide bake's row allows), and the choice says the target was not met (a
  hard edge at an arbitrary position keeps an error of about 1/(2k) of its
  contrast at any k: only more samples reduce it, slowly).

A material whose output folds to a constant needs one sample and no probe.
A texture set takes, per material, the largest count any of its maps needs
(a normal map is judged by the displacement it differentiates).
The probe evaluates with the numpy evaluator whatever engine bakes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from matc.srgb import srgb_encode

CANDIDATES = (1, 4, 9, 16, 25, 36, 49, 64)
REFERENCE_SAMPLES = 256
PROBE_PIXELS = 1024
AUTO = "auto"


@dataclass(frozen=True)
class SamplingChoice:
    """What ``--samples auto`` chose, and the measurement behind it."""
    samples: int
    error_steps: float          # the chosen count's largest error, in quantisation steps
    error: float                # the same, in the file's encoded units
    target: str                 # the encoding the steps are of: "8-bit", "16-bit", "half"
    reference: int              # samples per pixel of the reference
    probe_pixels: int
    met: bool                   # error_steps < 0.5
    tried: tuple = ()           # (samples, error_steps) of each count measured, in order

    def describe(self) -> str:
        how = f"against {self.reference} samples on {self.probe_pixels} probe pixels"
        if not self.probe_pixels:
            return f"--samples auto: {self.samples} (the output is constant)"
        if self.met:
            return (f"--samples auto: {self.samples} (largest error {self.error_steps:.3g} of a {self.target} "
                    f"step, {how}; the target is below 0.5)")
        return (f"--samples auto: {self.samples}, the most it tries; its largest error is {self.error_steps:.3g} "
                f"{self.target} steps ({self.error:.3g}), {how}, above the target of 0.5 (hard edges alias "
                f"at any count: give --samples N to trade time for less)")

    def to_json(self) -> dict:
        return {"samples": self.samples, "error_steps": _finite(self.error_steps), "error": _finite(self.error),
                "target": self.target, "reference": self.reference, "probe_pixels": self.probe_pixels,
                "met": self.met, "tried": [[n, _finite(e)] for n, e in self.tried]}


def _finite(x: float):
    return x if math.isfinite(x) else ("inf" if x > 0 else "nan")


# --------------------------------------------------------------------------- the output's encoding


@dataclass(frozen=True)
class Encoding:
    """How a file stores a value, as far as its error goes."""
    target: str                 # "8-bit", "16-bit" or "half"
    srgb: bool                  # colour in an integer file: sRGB-encoded

    def encode(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self.target == "half":
            return x
        x = np.clip(np.nan_to_num(x, nan=0.0), 0.0, 1.0)
        if self.srgb:
            x = srgb_encode(x)
        return x

    def step(self, reference: np.ndarray) -> np.ndarray:
        """The quantisation step at each (encoded) reference value."""
        if self.target == "8-bit":
            return np.full(reference.shape, 1.0 / 255.0)
        if self.target == "16-bit":
            return np.full(reference.shape, 1.0 / 65535.0)
        mag = np.maximum(np.abs(np.nan_to_num(reference, nan=0.0, posinf=0.0, neginf=0.0)), 2.0 ** -14)
        return 2.0 ** (np.floor(np.log2(mag)) - 10)


def encoding_for(kind: Optional[str], bits: Optional[int] = None, role: str = "color",
                 pixel_type: Optional[str] = None) -> Encoding:
    """The encoding of a file of ``kind`` ("png", "tiff", "exr", "tx", "ktx2"; None: a
    bake to memory, judged as a half EXR) with ``bits`` per channel (integer
    formats; default 8 for PNG and KTX2, 16 for TIFF) or a float ``pixel_type`` (a
    float TIFF), for a map of ``role``."""
    if kind in (None, "exr", "tx") or (kind == "tiff" and pixel_type is not None):
        return Encoding("half", False)
    if bits is None:
        bits = 8 if kind in ("png", "ktx2") else 16
    return Encoding("8-bit" if bits == 8 else "16-bit", role == "color")


# --------------------------------------------------------------------------- the probe


def probe_pixels(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(columns, rows) of the probe pixels: PROBE_PIXELS of them spread over
    the image by the R2 low-discrepancy sequence (every pixel of a smaller
    image), none repeated, in a fixed order.  Scattered pixels meet the
    edges of a pattern about as often as the image has them, which a few
    clustered tiles would not."""
    n = width * height
    if n <= PROBE_PIXELS:
        idx = np.arange(n)
    else:
        g = 1.32471795724474602596          # the plastic number: R2's generator
        i = np.arange(PROBE_PIXELS, dtype=np.float64)
        x = np.floor(width * ((0.5 + i / g) % 1.0)).astype(np.int64)
        y = np.floor(height * ((0.5 + i / (g * g)) % 1.0)).astype(np.int64)
        idx = np.unique(y * width + x)
    return idx % width, idx // width


def probe(material, settings, context, samples: int, pixels, root: Optional[int] = None) -> np.ndarray:
    """The probe pixels baked at ``samples``, in the file's channels, flat
    (``root``: that fragment's colour instead of the settings' output)."""
    return probes(material, settings, context, (samples,), pixels, root)[0]


def probes(material, settings, context, counts: tuple, pixels, root: Optional[int] = None) -> list:
    """:func:`probe` at each of ``counts`` samples, from one walk of the
    graph a band of pixels: the walk's cost for each fragment, whatever the
    points, is most of a small bake's probe (the points are evaluated each
    on its own: the values are those of a walk a count)."""
    from matc.engines.bands import BAND_POINTS, sample_mean, to_channels
    from matc.engines.evaluate import evaluate, evaluate_roots, plane_points, surface_points
    from matc.ir.context import BakeContext
    cols, rows = pixels
    step = max(1, BAND_POINTS // sum(counts))
    out: list = [[] for _ in counts]
    for a in range(0, len(cols), step):
        parts = [plane_points(settings.width, settings.height, context=context, samples=n, side=settings.side,
                              dtype=settings.dtype, pixels=(cols[a:a + step], rows[a:a + step])) for n in counts]
        pts = parts[0] if len(parts) == 1 else surface_points(
            np.concatenate([p["u"] for p in parts]), np.concatenate([p["v"] for p in parts]),
            context=context or BakeContext(), side=settings.side, dtype=settings.dtype)
        if root is None:
            vals = evaluate(material, settings.label, settings.side, points=pts, context=context,
                            dtype=settings.dtype)
        else:
            vals = evaluate_roots(material, [root], points=pts, context=context, dtype=settings.dtype)[0]
        at = 0
        for got, n, p in zip(out, counts, parts):
            size = len(p["u"])
            px = sample_mean(vals[at:at + size].reshape(1, -1, n, 3), 2, settings.dtype)
            got.append((to_channels(px, settings) if root is None else px).reshape(-1))
            at += size
    return [np.concatenate(got) for got in out]


def error_steps(got: np.ndarray, reference: np.ndarray, encoding: Encoding) -> tuple[float, float]:
    """The largest difference of ``got`` from ``reference`` once encoded: in
    quantisation steps and in encoded units.  Equal non-finite values agree;
    a non-finite value against anything else is an infinite error."""
    a, b = encoding.encode(got), encoding.encode(reference)
    with np.errstate(all="ignore"):
        diff = np.abs(a - b)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        diff = np.where(same, 0.0, np.where(np.isfinite(diff), diff, np.inf))
        steps = diff / encoding.step(b)
    if diff.size == 0:
        return 0.0, 0.0
    return float(steps.max()), float(diff.max())


def choose_samples(material, settings, context, encoding: Encoding, root: Optional[int] = None) -> SamplingChoice:
    """The smallest of CANDIDATES whose measured error is below half a step
    of ``encoding`` (see the module docstring).  ``settings.samples`` is
    ignored; the rest of ``settings`` is the bake's.  ``root``: measure that
    fragment (a map of a texture set) instead of the settings' output."""
    from matc.engines.evaluate import constant_values, output_root
    fid = output_root(material, settings.label, settings.side) if root is None else root
    if fid in constant_values(material):
        return SamplingChoice(1, 0.0, 0.0, encoding.target, REFERENCE_SAMPLES, 0, True, ((1, 0.0),))
    from matc.engines.evaluate import image_size_problems
    # a row of a wide bake holds at most MAX_ROW_SAMPLES samples: fewer counts are open to it
    counts = [n for n in CANDIDATES if not image_size_problems(settings.width, settings.height, n)] or [1]
    pixels = probe_pixels(settings.width, settings.height)
    # the reference and the first count together: most materials need no more
    reference, first = probes(material, settings, context, (REFERENCE_SAMPLES, counts[0]), pixels, root)
    probed = len(pixels[0])
    tried = []
    for n in counts:
        got = first if n == counts[0] else probe(material, settings, context, n, pixels, root)
        steps, err = error_steps(got, reference, encoding)
        tried.append((n, steps))
        if steps < 0.5:
            return SamplingChoice(n, steps, err, encoding.target, REFERENCE_SAMPLES, probed, True, tuple(tried))
    return SamplingChoice(counts[-1], steps, err, encoding.target, REFERENCE_SAMPLES, probed, False,
                          tuple(tried))
