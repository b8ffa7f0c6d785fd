"""Baking a texture set: every map of a matc.run.maps.SetPlan, band by band,
to files (each through matc.system.atomic) or arrays.  The bands are
matc.run.map_bands's, on the engine matc.run.plan_engines chooses (numpy's
one walk of the set's graph, or a shader per root on gl and wgpu).  A single
``--label`` bake is a set of one map (:func:`bake_to_file`): the same writer,
with the file's metadata a single bake always had and ``--shrink-constant``.

Files: a set is written whole or not at all: every map goes to its own
temporary file and none is renamed over its target until all of them are
complete; a failure (an unwritable directory, a signal) removes them all and
leaves the earlier files as they were.  A height map's range is only known
at the end (it is normalised or recorded): its bands are spooled to an
anonymous temporary file beside the output (4 bytes a pixel on disk, 8 in
float64; deleted however the bake ends) while its range is gathered band by
band, then read back and written band by band, so memory stays one band
whatever the size: encoded on a writer thread of its own while the set's
writer thread finishes the other files' last bands.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from matc.diagnostics import MatcError, diag
from matc.engines.bands import BAND_POINTS, BakeResult, BakeSettings, StartedEngine, bake_bands, check_settings
from matc.imageio.files import (BehindWriter, Encoding, ImageWriter, choose_encoding, file_kind, metadata,
                               to_file_values)
from matc.run.maps import MapOptions, SetPlan
from matc.run.plan_engines import start_plan_engine
from matc.run.seam import SeamMeter
from matc.run.texture_set import TextureSet, WrittenMap
from matc.system.atomic import atomic_path, write_error

def set_bands(plan: SetPlan, settings: BakeSettings, options: MapOptions, *, started: StartedEngine,
              band_points: Optional[int] = None, threads: Optional[int] = None):
    """(first row, end row, {map: pixels}) top to bottom, bands on threads or
    band workers as bake_bands runs them (``started``: the engine
    matc.run.plan_engines set up, closed at the end)."""
    # bake_bands hands an engine's band through unchanged for a colour bake: here a dict of maps
    return bake_bands(plan.material, dataclasses.replace(settings, label="color"), plan.context,
                      band_points=band_points, threads=threads, started=started)


# --------------------------------------------------------------------------- heights


def height_range(h: np.ndarray) -> tuple:
    """(min, max) of the finite heights; (0, 0) when there is none."""
    got = finite_range(h)
    return got if got is not None else (0.0, 0.0)


def finite_range(h: np.ndarray) -> Optional[tuple]:
    """(min, max) of the finite values of ``h``; None when there is none."""
    if h.size:
        # NaN propagates through min and max and inf is no finite value: both finite, every value is, and
        # they are the range, in two passes instead of a mask and a copy.  A zero is taken of the finite
        # values as below (of -0 and +0, which a minimum returns may depend on the order it reads them).
        lo, hi = h.min(), h.max()
        if np.isfinite(lo) and np.isfinite(hi) and lo != 0 and hi != 0:
            return float(lo), float(hi)
    finite = h[np.isfinite(h)]
    return (float(finite.min()), float(finite.max())) if finite.size else None


class HeightSpool:
    """A height map's bands, kept on disk until its range is known: written
    as raw values to an anonymous temporary file in the directory of
    ``path``, the output (a disk with room for the output, not a /tmp that
    may be memory), their finite range gathered as they come; read back band
    by band.  The file goes when the spool is closed or collected."""

    def __init__(self, path: str, dtype, channels: int, width: int):
        self.path = path            # the output, which errors name
        try:
            self.file = tempfile.TemporaryFile(dir=os.path.dirname(os.path.abspath(path)), prefix=".matc-height-")
        except OSError as e:
            raise write_error(path, e.strerror or str(e)) from None
        self.dtype, self.row_shape = np.dtype(dtype), (width, channels)
        self.range: Optional[tuple] = None

    def write(self, px: np.ndarray):
        got = finite_range(px)
        if got is not None:
            lo, hi = got if self.range is None else (min(self.range[0], got[0]), max(self.range[1], got[1]))
            self.range = (lo, hi)
        try:
            self.file.write(memoryview(np.ascontiguousarray(px, dtype=self.dtype)).cast("B"))
        except OSError as e:        # a full disk
            raise write_error(self.path, f"cannot hold the height map's rows: {e.strerror or e}") from None

    def bands(self, height: int, step: int):
        """(first row, end row, pixels) of the spooled rows, top to bottom."""
        self.file.seek(0)
        row_bytes = self.dtype.itemsize * self.row_shape[0] * self.row_shape[1]
        for y0 in range(0, height, step):
            y1 = min(height, y0 + step)
            try:
                data = self.file.read(row_bytes * (y1 - y0))
            except OSError as e:
                raise write_error(self.path, f"cannot read the height map's rows back: {e.strerror or e}") from None
            yield y0, y1, np.frombuffer(data, dtype=self.dtype).reshape(y1 - y0, *self.row_shape)

    def close(self):
        self.file.close()


def normalized(h: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Heights mapped from [lo, hi] to [0, 1] (a constant height: 0)."""
    with np.errstate(all="ignore"):
        if hi > lo:
            return ((h.astype(np.float64) - lo) / (hi - lo)).astype(h.dtype)
        return np.where(np.isfinite(h), 0.0, h).astype(h.dtype)


def height_metadata(lo: float, hi: float, options: MapOptions) -> dict:
    """What a height file records: its range and whether it is normalised."""
    return {"matc:height_range": options.height_range, "matc:height_min": repr(lo), "matc:height_max": repr(hi)}


def normal_metadata(options: MapOptions) -> dict:
    return {"matc:normal_convention": options.normal_convention,
            "matc:normal_strength": repr(float(options.normal_strength))}


# --------------------------------------------------------------------------- writing


def map_encoding(path: str, role: str, settings: BakeSettings, height: bool = False) -> Encoding:
    """The encoding of a map's file: its kind, its role, and the bake's pixel
    options (image_files.choose_encoding; E901 for what makes no sense).  A
    height map not told otherwise is 16-bit in PNG and TIFF and float in EXR:
    an 8-bit height bands, and engines displace by it."""
    kind = file_kind(path)
    bits, pixel_type = settings.bits, settings.pixel_type
    if height and bits is None and pixel_type is None and not settings.mipmap:
        if kind in ("png", "tif"):
            bits = 16
        elif kind == "exr":
            pixel_type = "float"
    return choose_encoding(kind, role, bits=bits, pixel_type=pixel_type, compression=settings.compression,
                           mipmap=settings.mipmap, size=(settings.width, settings.height))


def _open(stack: contextlib.ExitStack, path: str, sink, settings: BakeSettings, follow_links: bool = True):
    sink.tmp = stack.enter_context(atomic_path(path, follow_links=follow_links))
    return ImageWriter(sink.tmp, path, map_encoding(path, sink.role, settings, sink.height), sink.channels,
                       settings.width, settings.height, sink.meta)


class Constancy:
    """Whether every pixel so far equals the first (NaN equals NaN)."""

    def __init__(self):
        self.first = None
        self.constant = True

    def add(self, px: np.ndarray):
        if not self.constant or not px.size:
            return
        if self.first is None:
            self.first = px.reshape(-1, px.shape[-1])[0].copy()
        f = self.first
        self.constant = bool(((px == f) | (np.isnan(px) & np.isnan(f))).all())

    def value(self) -> Optional[tuple]:
        """Every pixel's value where all are equal, else None."""
        return tuple(float(x) for x in self.first) if self.constant and self.first is not None else None

    def finite_value(self) -> Optional[tuple]:
        """The value where all are equal and finite, each a float32's shortest
        decimal (0.04, not 0.03999...), as a package writes it; else None."""
        if self.value() is None or not np.all(np.isfinite(self.first)):
            return None
        return tuple(float(str(v)) for v in self.first)


@dataclass
class _Sink:
    """Where one map's bands go: a writer (streaming, or at the end for a
    normalised height) or an array."""
    role: str
    channels: tuple
    height: bool                            # a height map (its own default bit depth)
    meta: dict
    writer: Optional[object] = None         # an ImageWriter, streamed on the set's writer thread
    tmp: Optional[str] = None               # the temporary file it writes, renamed at the end
    whole: Optional[np.ndarray] = None      # the map held until the end (baked to arrays)
    spool: Optional[HeightSpool] = None     # a height map's bands, until its range is known
    range: Optional[tuple] = None           # a height map's (min, max), once known
    same: Constancy = field(default_factory=Constancy)
    size: tuple = ()                        # (width, height) written: 1 x 1 when --shrink-constant shrank it


@dataclass(frozen=True)
class SetBake:
    """What bake_set_plan bakes and how its files say so."""
    plan: SetPlan
    settings: BakeSettings
    options: MapOptions
    material_name: str
    source_sha256: Optional[str] = None
    #: a single --label bake (bake_to_file): its file's metadata as a single
    #: bake's always was (no matc:map, matc:role), --shrink-constant, and a
    #: displacement at the kind's own bit depth
    single: bool = False


@dataclass
class SetBaked:
    """What a set's bake gave."""
    written: Optional[TextureSet]           # to files
    pixels: Optional[dict]                  # to arrays: map -> (H, W, C)
    seconds: float
    engine: str                             # the engine that baked it (auto resolved)
    description: str                        # what the files' matc:engine says
    note: str                               # auto: why the engine it chose first could not bake it
    results: dict                           # map -> BakeResult (its path None when baked to arrays)


def _sinks(job: SetBake, to_arrays: bool, engine: str) -> dict:
    """map -> its _Sink, with the metadata its file carries (``engine``: its matc:engine)."""
    plan, settings, sinks = job.plan, job.settings, {}
    for m in plan.maps:
        # matc:settings names the map as a single bake names its label
        meta = metadata(plan.material, dataclasses.replace(settings, label=m.name), plan.context,
                        job.source_sha256, engine)
        if not job.single:
            meta.update({"matc:map": m.name, "matc:role": m.role})
            if plan.tiles is not None:
                meta["matc:tileable"] = "true" if plan.tiles else "false"
        if m.kind == "normal":
            meta.update(normal_metadata(job.options))
        if m.derive is not None:
            meta.update(m.derive.metadata)
        own_depth = m.kind == "height" and (not job.single or m.name == "height")
        sinks[m.name] = _Sink(m.role, m.channels, own_depth, meta, size=(settings.width, settings.height))
        if to_arrays:
            sinks[m.name].whole = np.empty((settings.height, settings.width, len(m.channels)), dtype=settings.dtype)
    return sinks


@dataclass
class _Writing:
    """The set's streamed files: their writers in the sinks' order, and the one thread behind them."""
    names: list = field(default_factory=list)       # the maps streamed, in the writers' order
    writers: list = field(default_factory=list)     # their ImageWriters, each as it opened
    behind: Optional[BehindWriter] = None           # the thread that writes them, once it started

    def abandon(self):
        """Stop the thread and discard every file; their own errors do not matter."""
        if self.behind is not None:
            self.behind.abandon()
        for w in self.writers:
            w.abandon()


def _open_sinks(stack: contextlib.ExitStack, plan: SetPlan, sinks: dict, paths: dict, settings: BakeSettings,
                follow_links: bool, writing: _Writing) -> None:
    """Each file's writer (a height's spool, until its range is known), each into ``writing`` as it
    opens (to be abandoned on failure), then the one thread that writes them all."""
    for name, sink in sinks.items():
        if name in _heights(plan):      # a height's range is known at the end
            sink.spool = HeightSpool(paths[name], settings.dtype, len(sink.channels), settings.width)
            stack.callback(sink.spool.close)
        else:
            sink.writer = _open(stack, paths[name], sink, settings, follow_links)
            writing.names.append(name)
            writing.writers.append(sink.writer)
    if writing.writers:
        writing.behind = BehindWriter(*writing.writers)


def _stream(bands, settings: BakeSettings, sinks: dict, meters: dict, writing: _Writing,
            progress: Optional[Callable[[int, int], None]]) -> None:
    """Every band of the set into its sinks (and the seam meters), the streamed files' on the writer
    thread: a file no meter reads has its map read there (a derived map's formula, a normal's slopes
    made there: map_bands.Band), and whether it is constant seen there too."""
    behind = [name for name in writing.names if name not in meters]
    for y0, y1, band in bands:
        for name, sink in sinks.items():
            if name in behind:
                continue
            sink.same.add(band[name])
            if sink.whole is not None:
                sink.whole[y0:y1] = band[name]
            elif sink.spool is not None:
                sink.spool.write(band[name])
        for name, meter in meters.items():
            meter.add(band[name])
        if writing.behind is not None:      # after the reads here: the writer thread has the band alone
            writing.behind.write(y0, y1, *(_read_behind(band, name, sinks[name]) if name in behind else band[name]
                                           for name in writing.names))
        if progress is not None:
            progress(y1, settings.height)


def _read_behind(band, name: str, sink: _Sink) -> Callable:
    """A map of ``band`` read on the writer thread, which also sees whether it is constant."""
    def read():
        px = band[name]
        sink.same.add(px)
        return px
    return read


def _finish_heights(plan: SetPlan, sinks: dict, options: MapOptions) -> None:
    """Each height map's range, now known: recorded, and an array normalised."""
    for name in _heights(plan):
        sink = sinks[name]
        lo, hi = height_range(sink.whole) if sink.whole is not None else (sink.spool.range or (0.0, 0.0))
        if sink.whole is not None and options.height_range == "normalized":
            sink.whole[...] = normalized(sink.whole, lo, hi)
        sink.meta.update(height_metadata(lo, hi, options))
        sink.range = (lo, hi)


def _write_spooled(stack: contextlib.ExitStack, sinks: dict, paths: dict, settings: BakeSettings,
                   options: MapOptions, follow_links: bool) -> None:
    """The spooled height maps written, band by band, still before any rename: the rows read back,
    normalised and converted to the file's values here, encoded on a writer thread of their own
    (BehindWriter), so the tail of a set, its height's PNG once the range is known, is not all on one
    core: the encoder alone is (bench_pbr's 16-bit height at 2048²: ~0.2 CPU s, its conversion 0.02)."""
    W, H = settings.width, settings.height
    for name, sink in sinks.items():
        if sink.spool is None:
            continue
        w = _open(stack, paths[name], sink, settings, follow_links)
        step = max(1, BAND_POINTS // W)     # in bands, so the encoder's temporaries stay small
        behind = None
        try:
            behind = BehindWriter(w, converted=True)
            for y0, y1, h in sink.spool.bands(H, step):
                h = normalized(h, *sink.range) if options.height_range == "normalized" else h
                behind.write(y0, y1, to_file_values(h, w.encoding))
            behind.finish()
        except BaseException:   # a failure or a signal: the file is discarded, its writer let go quietly
            if behind is not None:
                behind.abandon()
            w.abandon()
            raise
        w.close()
        sink.spool.close()


def _shrink_constant(sinks: dict, paths: dict, settings: BakeSettings) -> None:
    """--shrink-constant: each streamed file whose pixels are all equal
    rewritten as 1 x 1 (a .ktx2, of 4 x 4 blocks, stays whole), before the rename."""
    for name, sink in sinks.items():
        value = sink.same.value()
        encoding = map_encoding(paths[name], sink.role, settings, sink.height)
        if sink.writer is None or value is None or sink.size == (1, 1) or encoding.kind == "ktx2":
            continue
        w = ImageWriter(sink.tmp, paths[name], encoding, sink.channels, 1, 1,
                        {**sink.meta, "matc:shrunk_from": f"{settings.width}x{settings.height}"})
        try:
            w.write(0, 1, np.asarray(value, dtype=settings.dtype).reshape(1, 1, -1))
        except BaseException:
            w.abandon()
            raise
        w.close()
        sink.size = (1, 1)


def _written(plan: SetPlan, sinks: dict, paths: dict, meters: dict, material_name: str) -> TextureSet:
    kept = {"matc:settings", "matc:source_sha256", "matc:version"}
    return TextureSet(material_name, tuple(
        WrittenMap(material_name, m.name, paths[m.name], m.role, *sinks[m.name].size, m.channels,
                   {k: v for k, v in sinks[m.name].meta.items() if k.startswith("matc:") and k not in kept},
                   meters[m.name].seam() if m.name in meters else None,
                   None if m.kind == "height" else sinks[m.name].same.finite_value())
        for m in plan.maps))


def _write_all(stack: contextlib.ExitStack, job: SetBake, bands, sinks: dict, paths: Optional[dict],
               follow_links: bool, progress) -> dict:
    """Every band into the sinks, then the spooled heights, each writer finished or, on any failure,
    abandoned; the meters of the seams measured on the way."""
    # where the analysis could not show the set tiles, its packages go by the seam measured here
    meters = {m.name: SeamMeter() for m in job.plan.maps} if job.plan.tiles is False else {}
    writing = _Writing()
    try:
        if paths is not None:
            _open_sinks(stack, job.plan, sinks, paths, job.settings, follow_links, writing)
        _stream(bands, job.settings, sinks, meters, writing, progress)
        _finish_heights(job.plan, sinks, job.options)
        if paths is not None:   # while the writer thread finishes the last bands of the other files
            _write_spooled(stack, sinks, paths, job.settings, job.options, follow_links)
        if writing.behind is not None:
            writing.behind.finish()
    except BaseException:
        writing.abandon()
        raise
    for w in writing.writers:
        w.close()
    return meters


def bake_set_plan(job: SetBake, paths: Optional[dict] = None, *,
                  progress: Optional[Callable[[int, int], None]] = None, follow_links: bool = True,
                  band_points: Optional[int] = None, bands: Optional[tuple] = None) -> SetBaked:
    """Bake ``job``'s plan to ``paths`` (map -> file) or, with ``paths`` None,
    to arrays.  ``follow_links`` False: ``paths`` were made of a pattern, and
    a symlink at one is replaced rather than written through
    (matc.system.atomic).  ``bands``: (the engine's name, its description,
    the bands (first row, end row, {map: pixels}) top to bottom) computed
    elsewhere (matc build on a cluster) to write here."""
    t0 = time.perf_counter()
    eng = None
    if bands is None:
        eng = start_plan_engine(job.plan, job.settings, job.options, single=job.single)
        name, description, note = eng.name, eng.description, eng.note
        computed = set_bands(job.plan, job.settings, job.options, started=eng, band_points=band_points)
    else:
        (name, description, computed), note = bands, ""
    sinks = _sinks(job, paths is None, description)
    # Imported before the write starts: inside it a signal raises Interrupted at
    # any bytecode, and one raised while the binding builds its enums at import
    # time aborts the process (nanobind "critical error") instead of unwinding.
    if paths is not None:
        import OpenImageIO  # noqa: F401
    written = None
    try:
        # atomic_path: E900 naming a file for what cannot be written; the temporary
        # files go on any exception and on SIGTERM, SIGINT and SIGHUP.
        with contextlib.ExitStack() as stack:
            meters = _write_all(stack, job, computed, sinks, paths, follow_links, progress)
            if paths is not None:
                if job.single and job.settings.shrink_constant:
                    _shrink_constant(sinks, paths, job.settings)
                written = _written(job.plan, sinks, paths, meters, job.material_name)
            # leaving the stack renames every temporary file over its target
    finally:
        if eng is not None:
            eng.close()     # bake_bands closes it too; closing twice is harmless
    pixels = {n: s.whole for n, s in sinks.items()} if paths is None else None
    seconds = time.perf_counter() - t0
    results = {m.name: BakeResult(None if paths is None else paths[m.name], *sinks[m.name].size, m.channels,
                                  sinks[m.name].same.value(), seconds, name, note) for m in job.plan.maps}
    return SetBaked(written, pixels, seconds, name, description, note, results)


def bake_to_file(material, settings: BakeSettings, path: str, context=None, *,
                 source_sha256: Optional[str] = None, progress: Optional[Callable[[int, int], None]] = None,
                 band_points: Optional[int] = None, bands: Optional[tuple] = None,
                 follow_links: bool = True) -> BakeResult:
    """Bake ``settings.label`` of ``material`` to ``path`` (image_files.KINDS):
    a texture set of that one map.  ``progress(rows_done, rows_total)`` is
    called after each band is evaluated (its write may still be under way).
    With ``settings.shrink_constant`` a bake whose pixels are all equal is
    written as 1 x 1.  ``bands``: (the engine's name, its description, the
    bands (first row, end row, pixels) top to bottom as bake_bands yields
    them) computed elsewhere (matc build on a cluster) to write here."""
    from matc.ir.context import BakeContext
    from matc.run.maps import plan_set
    context = context or BakeContext()
    check_settings(settings)
    map_encoding(path, settings.role, settings)     # E901 for what makes no sense, before the engine starts
    label = settings.label
    plan = plan_set(material, [label], settings.side, context, labels_first=True)
    if bands is not None:
        name, description, rows = bands
        bands = (name, description, ((y0, y1, {label: px}) for y0, y1, px in rows))
    got = bake_set_plan(SetBake(plan, settings, MapOptions(), material.name, source_sha256, single=True),
                        {label: path}, progress=progress, follow_links=follow_links, band_points=band_points,
                        bands=bands)
    return got.results[label]


def _heights(plan: SetPlan) -> list:
    return [m.name for m in plan.maps if m.kind == "height" and m.name == "height"]


def check_paths(paths: dict, roles: dict, settings: BakeSettings) -> None:
    """E901 for a map whose file's extension matc does not write, or whose
    pixel options make no sense for it (``roles``: map -> role), or that
    would clip its values (an ior map in an integer file)."""
    from matc.display import display_path
    from matc.run.pbr import ABOVE_ONE
    for (_, name), path in paths.items():
        if map_encoding(path, roles.get(name, "color"), settings).integer and name in ABOVE_ONE:
            raise MatcError([diag("E901", f"the {name} map {display_path(path)}: its values are above 1, which "
                                          f"an integer file clips; bake it to .exr, or .tif with --pixel-type "
                                          f"float")])
