"""Baking a texture set: every map of a matc.run.maps.SetPlan from one
evaluation per band, to files (each through matc.system.atomic) or arrays.

A band evaluates the plan's roots at the pixels' samples in one walk of the
set's material (shared subgraphs once), box-filters each, and, for a normal
map, differentiates the displacement's samples of that walk, evaluated again
only one sample around the band: the normal is the mean of the samples'
slopes (central differences across each, see :func:`normal_from_samples`).  The numpy evaluator bakes sets (the GL engine
bakes one output per shader).

Files: a set is written whole or not at all: every map goes to its own
temporary file and none is renamed over its target until all of them are
complete; a failure (an unwritable directory, a signal) removes them all and
leaves the earlier files as they were.  A height map's range is only known
at the end (it is normalised or recorded): its bands are spooled to an
anonymous temporary file beside the output (4 bytes a pixel on disk, 8 in
float64; deleted however the bake ends) while its range is gathered band by
band, then read back and written band by band, so memory stays one band
whatever the size.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import tempfile
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from matc.diagnostics import MatcError, diag
from matc.engines.bands import (BAND_POINTS, BakeSettings, StartedEngine, bake_bands, box_filter,
                               evaluate_tiled, sample_mean)
from matc.imageio.files import BehindWriter, Encoding, ImageWriter, choose_encoding, file_kind, metadata
from matc.engines.evaluate import plane_points, sample_offsets, surface_points
from matc.run.maps import MapOptions, SetPlan
from matc.run.seam import SeamMeter
from matc.run.texture_set import TextureSet, WrittenMap
from matc.system.atomic import atomic_path, write_error

ENGINE = "numpy"
#: Why the set is baked by numpy, for the files' matc:engine and --format json.
ENGINE_NOTE = "numpy (a texture set is one evaluation of every map; gl bakes one output per shader)"


# --------------------------------------------------------------------------- one band


def height_of(rgb: np.ndarray) -> np.ndarray:
    """A displacement colour's height, as matc.engines.bands's displacement bakes it."""
    from matc.engines.bands import height_of as bands_height_of
    return bands_height_of(rgb)


def halo_points(settings: BakeSettings, rows: tuple, context) -> dict:
    """The plane's points one sample outside the sample grid of pixel rows
    ``rows`` (k x k samples a pixel, at the centres of their cells): the
    sample row above it and the one below (k*width each), then the sample
    column left of it and the one right (k*rows each).  Outside the plane
    where the band is at its edge: the displacement continues there (a tiled
    one wraps), so an edge pixel's slope is as central as any other's."""
    k = len(sample_offsets(settings.samples))
    nx, ny = k * settings.width, k * settings.height
    y0, y1 = k * rows[0], k * rows[1]
    across = (np.arange(nx, dtype=np.float64) + 0.5) / nx
    down = (np.arange(y0, y1, dtype=np.float64) + 0.5) / ny
    u = np.concatenate([across, across, np.full(len(down), -0.5 / nx), np.full(len(down), 1.0 + 0.5 / nx)])
    ys = np.concatenate([np.full(nx, (y0 - 0.5) / ny), np.full(nx, (y1 + 0.5) / ny), down, down])
    dt = settings.dtype
    return surface_points(u.astype(dt), (1.0 - ys).astype(dt), context=context, side=settings.side, dtype=dt)


def sample_grid(values: np.ndarray, settings: BakeSettings, rows: tuple) -> np.ndarray:
    """(points, C) values at the band's samples, ordered as plane_points orders
    them (row, column, sample row, sample column), -> (k*rows, k*width, C)."""
    k = len(sample_offsets(settings.samples))
    n, w = rows[1] - rows[0], settings.width
    return values.reshape(n, w, k, k, -1).transpose(0, 2, 1, 3, 4).reshape(n * k, w * k, -1)


def haloed_heights(inner: np.ndarray, halo: np.ndarray) -> np.ndarray:
    """The band's sample heights (k*rows, k*width) framed by the halo's
    (halo_points' order) -> (k*rows + 2, k*width + 2); its corners, which no
    central difference reads, are 0."""
    r, w = inner.shape
    out = np.zeros((r + 2, w + 2), dtype=inner.dtype)
    out[1:-1, 1:-1] = inner
    out[0, 1:-1], out[-1, 1:-1] = halo[:w], halo[w:2 * w]
    out[1:-1, 0], out[1:-1, -1] = halo[2 * w:2 * w + r], halo[2 * w + r:]
    return out


def normal_from_samples(h: np.ndarray, settings: BakeSettings, options: MapOptions) -> np.ndarray:
    """The encoded tangent-space normals (rows, width, 3) of heights ``h`` at
    the band's samples framed by one sample each side (k*rows + 2, k*width + 2).
    Each sample's slope is the central difference across it, to the samples
    on either side (dh/du = (right - left) / 2 sample widths; v grows upwards,
    rows downwards); a pixel's slope is the mean over its k x k samples.
    n = normalise(-s dh/du, -s dh/dv, 1) (Y negated for directx), written as
    n * 0.5 + 0.5."""
    k = len(sample_offsets(settings.samples))
    dt = np.dtype(settings.dtype)
    du, dv = dt.type(1.0 / (k * settings.width)), dt.type(1.0 / (k * settings.height))
    with np.errstate(all="ignore"):
        dhdu = (h[1:-1, 2:] - h[1:-1, :-2]) / (dt.type(2.0) * du)
        dhdv = (h[:-2, 1:-1] - h[2:, 1:-1]) / (dt.type(2.0) * dv)
        if k > 1:
            rows, width = dhdu.shape[0] // k, settings.width
            dhdu = sample_mean(dhdu.reshape(rows, k, width, k), (1, 3), dt)
            dhdv = sample_mean(dhdv.reshape(rows, k, width, k), (1, 3), dt)
        s = dt.type(options.normal_strength)
        x, y = -s * dhdu, -s * dhdv
        if options.normal_convention == "directx":
            y = -y
        half = dt.type(0.5)
        scale = half / np.sqrt(x * x + y * y + dt.type(1.0))      # n * 0.5, n = (x, y, 1) / |(x, y, 1)|
        out = np.empty((*x.shape, 3), dtype=dt)
        out[..., 0] = x * scale + half
        out[..., 1] = y * scale + half
        out[..., 2] = scale + half
        return out


def set_band(plan: SetPlan, settings: BakeSettings, options: MapOptions, rows: tuple) -> dict:
    """Every map's pixels of rows ``rows``: name -> (rows, width, channels);
    heights absolute (normalised when the whole range is known)."""
    ctx = plan.context
    roots = plan.roots
    got: dict = {}
    slopes = None
    if roots:
        pts = plane_points(settings.width, settings.height, context=ctx, samples=settings.samples, rows=rows,
                           side=settings.side, dtype=settings.dtype)
        n = len(pts["u"])
        if plan.slope_root is not None:
            # the normal's ring of samples around the band, in the same walk: a walk of its own costs more
            # (a walk's fixed cost, per fragment) than every root at these few more points
            halo = halo_points(settings, rows, ctx)
            pts = surface_points(np.concatenate([pts["u"], halo["u"]]), np.concatenate([pts["v"], halo["v"]]),
                                 context=ctx, side=settings.side, dtype=settings.dtype)
        vals = evaluate_tiled(plan.material, roots, settings, ctx, pts)
        got = {root: box_filter(v[:n], settings, rows) for root, v in zip(roots, vals)}
        if plan.slope_root is not None:     # the normal: the height at the samples, and one sample around them
            h = height_of(vals[roots.index(plan.slope_root)])
            inner = sample_grid(h[:n, None], settings, rows)[..., 0]
            slopes = normal_from_samples(haloed_heights(inner, h[n:]), settings, options)
    out: dict = {}
    shared: dict = {}       # what the band's derived maps have in common (matc.run.pbr)
    for m in plan.maps:
        if m.kind == "normal":
            out[m.name] = slopes
        elif m.kind == "height":
            out[m.name] = height_of(got[m.root])[..., None]
        elif m.kind == "derived":
            out[m.name] = m.derive.pixels([got[r] for r in m.inputs], shared)
        else:
            out[m.name] = got[m.root]
    return out


def band_points(plan: SetPlan, settings: BakeSettings) -> int:
    """The points of a band's pixels: BAND_POINTS, or where a normal's ring of
    samples goes with them, few enough rows that the ring fits in the same
    tile of evaluate_tiled (a tile of the ring alone would be a second walk)."""
    if plan.slope_root is None:
        return BAND_POINTS
    k, width = len(sample_offsets(settings.samples)), settings.width
    rows = max(1, (BAND_POINTS - 2 * k * width) // (k * k * width + 2 * k))
    return rows * width * settings.samples


def set_bands(plan: SetPlan, settings: BakeSettings, options: MapOptions, *, threads: Optional[int] = None):
    """(first row, end row, {map: pixels}) top to bottom, bands on threads as bake_bands runs them."""
    band = functools.partial(set_band, plan, settings, options)     # pickles: band workers take it too
    # bake_bands hands an engine's band through unchanged for a colour bake: here a dict of maps
    started = StartedEngine(ENGINE, ENGINE_NOTE, band, True, band_points(plan, settings), [], process_safe=True)
    return bake_bands(plan.material, dataclasses.replace(settings, label="color"), plan.context,
                      threads=threads, started=started)


# --------------------------------------------------------------------------- heights


def height_range(h: np.ndarray) -> tuple:
    """(min, max) of the finite heights; (0, 0) when there is none."""
    got = finite_range(h)
    return got if got is not None else (0.0, 0.0)


def finite_range(h: np.ndarray) -> Optional[tuple]:
    """(min, max) of the finite values of ``h``; None when there is none."""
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
    tmp = stack.enter_context(atomic_path(path, follow_links=follow_links))
    return ImageWriter(tmp, path, map_encoding(path, sink.role, settings, sink.height), sink.channels,
                       settings.width, settings.height, sink.meta)


@dataclass
class _Sink:
    """Where one map's bands go: a writer (streaming, or at the end for a
    normalised height) or an array."""
    role: str
    channels: tuple
    height: bool                            # a height map (its own default bit depth)
    meta: dict
    writer: Optional[object] = None         # a BehindWriter, streaming
    whole: Optional[np.ndarray] = None      # the map held until the end (baked to arrays)
    spool: Optional[HeightSpool] = None     # a height map's bands, until its range is known
    range: Optional[tuple] = None           # a height map's (min, max), once known
    first: Optional[np.ndarray] = None      # the first pixel, while every pixel so far equals it
    varies: bool = False                    # a pixel differs from the first (checked no further)

    def span(self, px: np.ndarray) -> None:
        flat = px.reshape(-1, px.shape[-1])
        if self.varies or not flat.size:
            return
        if self.first is None:
            self.first = flat[0].copy()
        self.varies = not np.array_equal(flat, np.broadcast_to(self.first, flat.shape))

    def constant(self) -> Optional[tuple]:
        """Every pixel's value where all are equal (and finite), else None."""
        if self.varies or self.first is None or not np.all(np.isfinite(self.first)):
            return None
        return tuple(float(str(v)) for v in self.first)     # a float32's shortest decimal: 0.04, not 0.03999...


def _sinks(plan: SetPlan, settings: BakeSettings, options: MapOptions, to_arrays: bool,
           source_sha256: Optional[str]) -> dict:
    """map -> its _Sink, with the metadata its file carries."""
    sinks: dict = {}
    for m in plan.maps:
        # matc:settings names the map as a single bake names its label
        meta = metadata(plan.material, dataclasses.replace(settings, label=m.name), plan.context, source_sha256,
                        ENGINE_NOTE)
        meta.update({"matc:map": m.name, "matc:role": m.role})
        if plan.tiles is not None:
            meta["matc:tileable"] = "true" if plan.tiles else "false"
        if m.kind == "normal":
            meta.update(normal_metadata(options))
        if m.derive is not None:
            meta.update(m.derive.metadata)
        sinks[m.name] = _Sink(m.role, m.channels, m.kind == "height", meta)
        if to_arrays:
            sinks[m.name].whole = np.empty((settings.height, settings.width, len(m.channels)), dtype=settings.dtype)
    return sinks


def _open_sinks(stack: contextlib.ExitStack, plan: SetPlan, sinks: dict, paths: dict, settings: BakeSettings,
                follow_links: bool, behind: list) -> None:
    """Each file's writer (a height's spool, until its range is known); each
    writer behind goes into ``behind`` as it starts (to be stopped on failure)."""
    for name, sink in sinks.items():
        if name in _heights(plan):      # a height's range is known at the end
            sink.spool = HeightSpool(paths[name], settings.dtype, len(sink.channels), settings.width)
            stack.callback(sink.spool.close)
        else:
            sink.writer = BehindWriter(_open(stack, paths[name], sink, settings, follow_links))
            behind.append(sink.writer)


def _stream(plan: SetPlan, settings: BakeSettings, options: MapOptions, sinks: dict, meters: dict,
            progress: Optional[Callable[[int, int], None]]) -> None:
    """Every band of the set into its sinks (and the seam meters)."""
    for y0, y1, band in set_bands(plan, settings, options):
        for name, sink in sinks.items():
            sink.span(band[name])
            if sink.whole is not None:
                sink.whole[y0:y1] = band[name]
            elif sink.spool is not None:
                sink.spool.write(band[name])
            else:
                sink.writer.write(y0, y1, band[name])
        for name, meter in meters.items():
            meter.add(band[name])
        if progress is not None:
            progress(y1, settings.height)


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
    """The spooled height maps written, band by band, still before any rename."""
    W, H = settings.width, settings.height
    for name, sink in sinks.items():
        if sink.spool is None:
            continue
        w = _open(stack, paths[name], sink, settings, follow_links)
        step = max(1, BAND_POINTS // W)     # in bands, so the encoder's temporaries stay small
        for y0, y1, h in sink.spool.bands(H, step):
            w.write(y0, y1, normalized(h, *sink.range) if options.height_range == "normalized" else h)
        w.close()
        sink.spool.close()


def _written(plan: SetPlan, sinks: dict, paths: dict, meters: dict, settings: BakeSettings,
             material_name: str) -> TextureSet:
    kept = {"matc:settings", "matc:source_sha256", "matc:version"}
    return TextureSet(material_name, tuple(
        WrittenMap(material_name, m.name, paths[m.name], m.role, settings.width, settings.height, m.channels,
                   {k: v for k, v in sinks[m.name].meta.items() if k.startswith("matc:") and k not in kept},
                   meters[m.name].seam() if m.name in meters else None,
                   None if m.kind == "height" else sinks[m.name].constant())
        for m in plan.maps))


def bake_set_plan(plan: SetPlan, settings: BakeSettings, options: MapOptions, paths: Optional[dict] = None, *,
                  material_name: str, source_sha256: Optional[str] = None,
                  progress: Optional[Callable[[int, int], None]] = None, follow_links: bool = True) -> tuple:
    """Bake ``plan`` to ``paths`` (map -> file) or, with ``paths`` None, to
    arrays: (TextureSet or None, {map: array} or None, seconds).
    ``follow_links`` False: ``paths`` were made of a pattern, and a symlink
    at one is replaced rather than written through (matc.system.atomic)."""
    t0 = time.perf_counter()
    sinks = _sinks(plan, settings, options, paths is None, source_sha256)
    # where the analysis could not show the set tiles, its packages go by the seam measured here
    meters = {m.name: SeamMeter() for m in plan.maps} if plan.tiles is False else {}
    if paths is not None:
        import OpenImageIO  # noqa: F401  (imported before a signal can interrupt its import; see bake_to_file)
    with contextlib.ExitStack() as stack:
        behind: list = []
        try:
            if paths is not None:
                _open_sinks(stack, plan, sinks, paths, settings, follow_links, behind)
            _stream(plan, settings, options, sinks, meters, progress)
            for b in behind:
                b.finish()
        except BaseException:
            for b in behind:
                b.abandon()
                b.writer.abandon()          # the files are discarded; their own errors do not matter
            raise
        for b in behind:
            b.writer.close()
        _finish_heights(plan, sinks, options)
        if paths is None:
            return None, {n: s.whole for n, s in sinks.items()}, time.perf_counter() - t0
        _write_spooled(stack, sinks, paths, settings, options, follow_links)
        written = _written(plan, sinks, paths, meters, settings, material_name)
        # leaving the stack renames every temporary file over its target
    return written, None, time.perf_counter() - t0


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


def refuse_gl(engine: str) -> None:
    if engine not in ("auto", ENGINE):
        raise MatcError([diag("E901", f"a texture set (--map) bakes on the numpy engine, which evaluates every "
                                      f"map at once; --engine {engine} bakes one --label at a time")])
