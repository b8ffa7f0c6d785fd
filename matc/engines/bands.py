"""Baking: a material's output over the bake plane, to arrays or image files.

The plane is evaluated in bands of whole pixel rows, each small enough
(about BAND_POINTS surface points) that memory stays bounded whatever the
size: a band is evaluated, box-filtered over its samples and handed to a
writer thread that encodes it as scanlines while the next bands are evaluated
(at most two bands wait for it), so a 16384 x 16384 bake never holds the
image.  Files are the run layer's (matc.run.set_baker: a single bake is a
texture set of one map), written through ``matc.system.atomic``: an
interrupted or failed bake leaves no partial file.

Engines: ``ENGINES`` maps a name to a function

    engine(material, settings, context, rows) -> np.ndarray (rows, width, 3)

that returns the box-filtered colour of pixel rows ``rows = (first, end)``;
an engine whose function has ``thread_safe = True`` gets bands on several
threads at once (see bake_bands), any other one band at a time.  Optional
attributes: ``start(material, settings, context)`` returns the function of
``rows`` for one whole bake (set up once: a compiled shader), with an
optional ``close()``; ``band_points``, the band size it prefers;
``unusable(settings)``, why it cannot bake ``settings`` here (None: it can);
``auto_skip(settings)``, why auto should not take it though it can (wgpu on a
CPU adapter, no faster than numpy).
"numpy" is :func:`numpy_engine`, the reference.  A plug-in registers itself
from its own module ``matc.engines.plugins.<name>`` (see matc.engines.registry), which
:func:`get_engine` imports on demand (so ``--engine gl`` loads
``matc/engines/plugins/gl.py``).  ``auto`` picks one (:func:`resolve_engine`): the
first of engines.AUTO_ORDER that can bake the settings, so gl where a GL
driver answers and the bake is float32, numpy otherwise.

Outputs: colour bakes have channels R, G, B; a displacement bake is one
channel Y holding ``(R + G + B) / 3`` (the published text's distance,
computed as ((R + G) + B) / 3 in the bake's precision).  How each file
stores them, and the attributes it carries (``matc:source_sha256``,
``matc:material``, ``matc:version``, ``matc:settings``, ``matc:engine``, the
colour space), is matc.imageio.files's to decide.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import time
from dataclasses import dataclass
from typing import Callable, Iterator, Optional

import numpy as np

from matc.engines import registry as engines, workers
from matc.ir.context import BakeContext
from matc.diagnostics import MatcError, diag
from matc.display import display
from matc.imageio.files import map_role
from matc.engines.evaluate import evaluate_roots, image_size_problems, output_root, plane_points, sample_offsets
from matc.ir.fragments import Material

#: Surface points evaluated at once (a band is this many points, at least one row).
#: Small bands keep numpy's temporaries (dozens of live arrays inside the noise)
#: in the core's cache.  Measured in CPU time on this 2-core machine, short runs
#: interleaved (2048 x 256 marble): 1 << 14 costs 0.65x of 1 << 15 on one thread
#: and 0.72x on two; whole 2048² bakes under a load of 10 came out even.  1 << 13
#: and below lose to the per-call overhead of the evaluator (0.6 ms a call).
BAND_POINTS = 1 << 14

FORMATS = ("half", "float")
PRECISIONS = {"float32": np.float32, "float64": np.float64}


@dataclass(frozen=True)
class BakeSettings:
    """How to bake: which label and side, at what size and sampling, into
    which pixels, on which engine."""
    label: str = "color"            # the output label baked ("displacement": a one-channel height)
    side: str = "front"
    width: int = 1024
    height: int = 1024
    samples: int = 1
    precision: str = "float32"
    pixel_type: Optional[str] = None    # float files: half or float (None: the file kind's default)
    bits: Optional[int] = None      # integer files (PNG, TIFF): 8 or 16 (None: the kind's default)
    compression: Optional[str] = None   # None: the kind's default (image_files.COMPRESSIONS)
    mipmap: bool = False            # a tiled, mip-mapped texture (.exr; .tx always is)
    engine: str = "numpy"
    shrink_constant: bool = False
    sampling: Optional[object] = None   # matc.run.sampling.SamplingChoice when samples were chosen by auto
    tileable: bool = False          # opposite edges meet: noise made periodic (matc.passes.tiling)

    @property
    def dtype(self):
        return PRECISIONS[self.precision]

    @property
    def role(self) -> str:
        """The map's role (image_files.ROLES): a height is data, linear in every file."""
        return map_role(self.label)

    @property
    def channels(self) -> tuple[str, ...]:
        return ("Y",) if self.label == "displacement" else ("R", "G", "B")

    def to_json(self) -> dict:
        """The settings as a file's matc:settings records them: the keys are the
        command line's of version 1 (output: the label, format: the pixel type),
        so files and build records read the same as before the rename."""
        d = dataclasses.asdict(self)
        del d["sampling"]               # its own attribute, matc:samples_auto
        return {("output" if k == "label" else "format" if k == "pixel_type" else k): v for k, v in d.items()}


@dataclass(frozen=True)
class BakeResult:
    path: Optional[str]
    width: int                      # of what was written (1 when shrunk)
    height: int
    channels: tuple
    constant: Optional[tuple]       # the value when every pixel is the same
    seconds: float
    engine: str = ""                # the engine that baked it (auto resolved)
    note: str = ""                  # auto: why the engine it chose first could not bake it


# --------------------------------------------------------------------------- engines


def _tile(points: dict, start: int, end: int, n: int) -> dict:
    """Points ``start``..``end`` of ``n``: per-point arrays sliced (views),
    values shared by every point (a flat plane's normal) kept."""
    def cut(v):
        if isinstance(v, tuple):
            return tuple(cut(c) for c in v)
        return v[start:end] if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == n else v
    return {k: cut(v) for k, v in points.items()}


def evaluate_tiled(material: Material, roots: list, settings: BakeSettings, context: BakeContext,
                   points: dict) -> list:
    """``evaluate_roots`` over ``points`` in tiles of BAND_POINTS points, each
    on its own (so the same values come out whatever the band size)."""
    total = len(points["u"])
    if total <= BAND_POINTS:
        return evaluate_roots(material, roots, points=points, context=context, dtype=settings.dtype)
    outs = [np.empty((total, 3), dtype=settings.dtype) for _ in roots]
    for start in range(0, total, BAND_POINTS):
        end = min(total, start + BAND_POINTS)
        got = evaluate_roots(material, roots, points=_tile(points, start, end, total), context=context,
                             dtype=settings.dtype)
        for out, vals in zip(outs, got):
            out[start:end] = vals
    return outs


def box_filter(vals: np.ndarray, settings: BakeSettings, rows: tuple[int, int]) -> np.ndarray:
    """(points, C) values of pixel rows ``rows``, ordered as plane_points orders
    them, -> (rows, width, C), the mean over each pixel's samples."""
    n = rows[1] - rows[0]
    if settings.samples == 1:
        return vals.reshape(n, settings.width, -1)
    return sample_mean(vals.reshape(n, settings.width, settings.samples, -1), 2, settings.dtype)


def sample_mean(vals: np.ndarray, axis, dtype) -> np.ndarray:
    """The mean of each pixel's samples (over ``axis``, an int or a tuple) in
    ``dtype``, as every engine box-filters: their sum over their count, but
    where that sum overflows and the samples are finite (four samples of
    1e308, or of 3e38 in float32), the sum of each over the count, which
    cannot; so equal samples average to themselves, and equal infinities to
    that infinity, never NaN from inf - inf."""
    dtype = np.dtype(dtype).type
    with np.errstate(all="ignore"):
        mean = vals.mean(axis=axis, dtype=dtype)
        over = ~np.isfinite(mean)
        if over.any():
            axes = (axis,) if isinstance(axis, int) else axis
            count = dtype(np.prod([vals.shape[a] for a in axes]))
            scaled = (vals / count).sum(axis=axis, dtype=dtype)
            mean = np.where(over & np.isfinite(vals).all(axis=axis), scaled, mean)
    return mean


def numpy_engine(material: Material, settings: BakeSettings, context: BakeContext,
                 rows: tuple[int, int]) -> np.ndarray:
    """The numpy evaluator over pixel rows ``rows``, box-filtered over the
    samples.  A band holds at least a row, which can be far more than
    BAND_POINTS points (width x samples): it is evaluated in tiles of
    BAND_POINTS points, each on its own, so the same pixels come out."""
    pts = plane_points(settings.width, settings.height, context=context, samples=settings.samples,
                       rows=rows, side=settings.side, dtype=settings.dtype)
    root = output_root(material, settings.label, settings.side)
    return box_filter(evaluate_tiled(material, [root], settings, context, pts)[0], settings, rows)


numpy_engine.thread_safe = True     # bands may run on several threads at once
numpy_engine.process_safe = True    # and in band workers (its partial over material, settings, context pickles)

ENGINES: dict[str, Callable] = {"numpy": numpy_engine}


def get_engine(name: str) -> Callable:
    """The engine function called ``name`` (a plug-in is imported and registered
    on first use).  E901, naming the engines installed here, when there is none."""
    if name not in ENGINES:
        mod = engines.plugin(name)
        if mod is not None and mod.installed():
            mod.register(ENGINES)
    if name not in ENGINES:
        have = [n for n in engines.installed() if n != engines.AUTO]
        have += sorted(set(ENGINES) - set(have))        # registered by hand (tests, other code)
        raise MatcError([diag("E901", f"no bake engine '{display(name)}' (this matc has: "
                                      f"{', '.join([engines.AUTO, *have])})")])
    return ENGINES[name]


#: auto bakes with numpy below this many evaluated points (pixels x samples),
#: where a GL context and a shader compile cost more than the bake, and above
#: this many fragments, where Mesa's shader compiler takes minutes (a chain of
#: 1,500 fragments: over a minute; numpy: well under a second).
AUTO_GL_MIN_POINTS = 256 * 256
AUTO_GL_MAX_FRAGMENTS = 1000


def resolve_engine(settings: BakeSettings, material: Optional[Material] = None) -> tuple[str, list[str]]:
    """The engine that bakes ``settings`` (``auto`` resolved) and, for auto,
    why each engine before it was passed over (one line each, for a -v note).
    Asking for auto never fails and never prints: an engine that is not
    installed, or whose ``unusable(settings)`` gives a reason (gl: no GL
    driver, float64), is skipped, and so is every engine but numpy for a
    small bake or a large material (AUTO_GL_MIN_POINTS, AUTO_GL_MAX_FRAGMENTS)."""
    if settings.engine != engines.AUTO:
        get_engine(settings.engine)
        return settings.engine, []
    points = settings.width * settings.height * settings.samples
    if points < AUTO_GL_MIN_POINTS:
        return engines.REFERENCE, [f"others: {points} points is a bake too small to pay for their start-up"]
    if material is not None and len(material.fragments) > AUTO_GL_MAX_FRAGMENTS:
        return engines.REFERENCE, [f"others: {len(material.fragments)} fragments take their shader "
                                   "compilers minutes"]
    passed: list[str] = []
    for name in engines.AUTO_ORDER:
        if name == engines.REFERENCE:
            break
        try:
            fn = get_engine(name)
            why = getattr(fn, "unusable", lambda s: None)(settings) \
                or getattr(fn, "auto_skip", lambda s: None)(settings)
        except MatcError:
            why = "not installed"
        if why is None:
            return name, passed
        passed.append(f"{name}: {why}")
    return engines.REFERENCE, passed



# --------------------------------------------------------------------------- bands


def check_settings(settings: BakeSettings) -> None:
    """Usage errors in ``settings``, as MatcError(E901)."""
    bad = image_size_problems(settings.width, settings.height, settings.samples)
    if settings.precision not in PRECISIONS:
        bad.append(f"precision must be float32 or float64, not '{settings.precision}'")
    if settings.pixel_type is not None and settings.pixel_type not in FORMATS:
        bad.append(f"format must be half or float, not '{settings.pixel_type}'")
    if settings.side not in ("front", "back"):
        bad.append(f"side must be front or back, not '{settings.side}'")
    if bad:
        raise MatcError([diag("E901", m) for m in bad])
    sample_offsets(settings.samples)


def band_rows(settings: BakeSettings, band_points: int = BAND_POINTS) -> int:
    return max(1, band_points // max(1, settings.width * settings.samples))


def to_channels(rgb: np.ndarray, settings: BakeSettings) -> np.ndarray:
    """(rows, W, 3) colour -> the file's channels (displacement: one height)."""
    if settings.label != "displacement":
        return rgb
    return height_of(rgb)[..., None]


def height_of(rgb: np.ndarray) -> np.ndarray:
    """A displacement colour's height: ((R + G) + B) / 3 in the colour's
    precision, rounded as if the sum had no largest value.  Where the sum
    overflows and no channel is infinite (each near the format's maximum), it
    is taken of the channels times 1/4, which is exact there, and the quotient
    times 4: the same bits as an unbounded exponent gives, not inf."""
    dt = rgb.dtype.type
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    with np.errstate(all="ignore"):
        total = (r + g) + b
        h = total / dt(3.0)
        inf = np.isinf(total)
        # the channels looked at only where a sum is infinite (rare): two passes a band, not seven
        if inf.any():
            over = inf & np.isfinite(r) & np.isfinite(g) & np.isfinite(b)
            q = dt(0.25)
            h = np.where(over, (((r * q) + (g * q)) + (b * q)) / dt(3.0) * dt(4.0), h)
    return h


def _threads() -> int:
    """$MATC_BAKE_THREADS, else 1.  numpy lets go of the GIL only inside each
    operation, which on a cache-sized band lasts microseconds, less than a
    waiting thread takes to wake: a second thread mostly waits for the GIL and
    costs CPU handing it over.  Measured on 2 cores (2048² marble, runs
    interleaved): 1 thread 0.53 s, 2 threads 0.61 s at a load of 4; 1.18 s and
    1.65 s at 6; half the plane on a quiet machine, before the evaluator's
    shortcuts: 0.34 s and 0.52 s."""
    env = os.environ.get("MATC_BAKE_THREADS")
    if env and env.isdigit() and int(env) > 0:
        return int(env)
    return 1


@dataclass
class StartedEngine:
    """An engine set up for one bake: ``band(rows)`` is a band's colour."""
    name: str                       # the engine that bakes (auto resolved)
    description: str                # for the file's metadata: the name, and the GL renderer
    band: Callable
    thread_safe: bool
    band_points: int
    passed_over: list               # auto: "name: why" for each engine it did not take
    process_safe: bool = False      # band pickles and runs in a band worker (matc.engines.workers)
    note: str = ""                  # auto: why an engine failed to set up and numpy bakes instead

    def close(self):
        close = getattr(self.band, "close", None)
        if close is not None:
            close()


def start_engine(material: Material, settings: BakeSettings, context: BakeContext) -> StartedEngine:
    """Resolve ``settings.engine`` and set the engine up for this bake.  Under
    auto an engine that fails to set up (a GL driver that refuses the shader)
    gives way to numpy, which bakes everything; an engine asked for by name
    reports its error."""
    name, passed = resolve_engine(settings, material)
    failed = ""
    while True:
        fn = get_engine(name)
        start = getattr(fn, "start", None)
        try:
            band = start(material, settings, context) if start else functools.partial(fn, material, settings,
                                                                                      context)
            break
        except (MatcError, RuntimeError) as e:
            if settings.engine != engines.AUTO or name == engines.REFERENCE:
                raise
            why = e.diagnostics[0].message if isinstance(e, MatcError) and e.diagnostics else str(e)
            passed.append(f"{name}: {why}")
            # passed over for the settings (no driver, float64) goes unsaid; failing to set up is news
            failed = f"{name}: {getattr(e, 'reason', why)}; baked with {engines.REFERENCE} instead"
            name = engines.REFERENCE
    detail = getattr(band, "description", "")
    return StartedEngine(name, f"{name} ({detail})" if detail else name, band,
                         bool(getattr(fn, "thread_safe", False)), getattr(fn, "band_points", BAND_POINTS), passed,
                         bool(getattr(fn, "process_safe", False)) and start is None, failed)


def bake_bands(material: Material, settings: BakeSettings, context: Optional[BakeContext] = None, *,
               band_points: Optional[int] = None, threads: Optional[int] = None,
               started: Optional[StartedEngine] = None) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yields (first row, end row, pixels (rows, width, channels)) top to bottom.

    ``started``: the engine already set up (start_engine), closed here at the
    end; by default the settings' engine.  ``band_points``: points per band
    (default: what the engine prefers).  A thread-safe engine's bands are
    evaluated on ``threads`` worker threads (default: $MATC_BAKE_THREADS, else
    one, see _workers); numpy releases the GIL in its loops.  Each
    band is computed on its own, so the result does not depend on the thread
    count, and at most two bands per thread are in flight, so memory stays
    bounded."""
    context = context or BakeContext()
    check_settings(settings)
    eng = started or start_engine(material, settings, context)
    try:
        yield from _bands(eng, settings, band_points or eng.band_points, threads)
    finally:
        eng.close()


def _bands(eng: StartedEngine, settings: BakeSettings, band_points: int, threads: Optional[int]):
    step = band_rows(settings, band_points)
    bands = [(y0, min(settings.height, y0 + step)) for y0 in range(0, settings.height, step)]

    run = functools.partial(band_channels, eng.band, settings)
    n = threads or _threads()
    if n <= 1 and eng.process_safe and workers.worth_it(settings.width * settings.height * settings.samples,
                                                         len(bands)):
        yield from _pooled(run, bands)
        return
    if n <= 1 or len(bands) <= 1 or not eng.thread_safe:
        for rows in bands:
            yield rows[0], rows[1], run(rows)
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="matc-bake") as pool:
        pending: deque = deque()
        todo = iter(bands)
        try:
            for rows in todo:
                pending.append((rows, pool.submit(run, rows)))
                if len(pending) >= 2 * n:
                    break
            while pending:
                rows, fut = pending.popleft()
                px = fut.result()
                nxt = next(todo, None)
                if nxt is not None:
                    pending.append((nxt, pool.submit(run, nxt)))
                yield rows[0], rows[1], px
        finally:
            for _, fut in pending:
                fut.cancel()


def band_channels(band: Callable, settings: BakeSettings, rows: tuple[int, int]):
    """The file's channels of ``band(rows)``."""
    return to_channels(band(rows), settings)


def _pooled(run: Callable, bands: list):
    """(first row, end row, pixels) of each band, baked by the band workers
    (matc.engines.workers) where they are running, or where the first band,
    baked here, says that the rest would take long enough to pay for
    starting them; in this process otherwise."""
    pool = workers.running()
    if pool is None:
        paces = []          # the first bands' times (the first pays for warming up: the fastest counts)
        for rows in bands[:2]:
            started = time.perf_counter()
            yield rows[0], rows[1], run(rows)
            paces.append(time.perf_counter() - started)
        if workers.worth_starting(min(paces) * (len(bands) - 2)):
            pool = workers.pool()
        bands = bands[2:]
    if pool is None or not pool.taken.acquire(blocking=False):     # none, or baking another thread's bake
        for rows in bands:
            yield rows[0], rows[1], run(rows)
        return
    finished = False
    try:
        for rows, px in zip(bands, pool.bands(run, bands, run)):
            yield rows[0], rows[1], px
        finished = True
    finally:
        pool.taken.release()
        if not finished:        # an error, a signal, or a caller that stopped reading
            workers.discard()


def bake_array(material: Material, settings: BakeSettings, context: Optional[BakeContext] = None,
               *, band_points: Optional[int] = None) -> np.ndarray:
    """The whole bake in memory: (height, width, channels) of the bake's dtype."""
    out = np.empty((settings.height, settings.width, len(settings.channels)), dtype=settings.dtype)
    for y0, y1, px in bake_bands(material, settings, context, band_points=band_points):
        out[y0:y1] = px
    return out
