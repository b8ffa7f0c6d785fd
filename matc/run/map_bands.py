"""One band of a texture set: every map of a matc.run.maps.SetPlan over a
band of pixel rows, from its roots' colours.

numpy evaluates the plan's roots at the pixels' samples in one walk of the
set's material (shared subgraphs once) and box-filters each
(:func:`set_band`); another engine gives each root's band its own way
(matc.run.plan_engines).  :func:`compose_band` makes the maps of them either
way: a height one channel, a derived map its formula (matc.run.pbr), and a
normal map the pixel's mean slope of the displacement: its heights at the
band's samples (numpy's walk's own) and one ring of samples around the band,
central differences across each sample (:func:`normal_from_samples`).  The
derived maps and the normal are made when first read (:class:`Band`): a set's
files read them on their writer thread.
"""
from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

from matc.engines.bands import BAND_POINTS, BakeSettings, box_filter, evaluate_tiled, sample_mean
from matc.engines.evaluate import evaluate_joined, plane_points, sample_offsets, surface_points
from matc.run.maps import MapOptions, SetPlan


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


def band_points(plan: SetPlan, settings: BakeSettings) -> int:
    """The points of a band's pixels: BAND_POINTS, or where a normal's ring of
    samples goes with them (:func:`ring_apart`), few enough rows that the
    ring fits in the same tile of evaluate_tiled (a tile of the ring alone
    would be a second walk)."""
    if plan.slope_root is None or ring_apart(plan):
        return BAND_POINTS
    k, width = len(sample_offsets(settings.samples)), settings.width
    rows = max(1, (BAND_POINTS - 2 * k * width) // (k * k * width + 2 * k))
    return rows * width * settings.samples


def ring_apart(plan: SetPlan) -> bool:
    """Whether a normal's ring of samples is a walk of the displacement alone
    rather than points of the band's walk of every root: where other roots
    are baked (albedo, the physically based maps' weights) they would be
    evaluated at the ring too, 2 sample rows a band that its own rows then
    make room for (at 2048 wide, 5 rows a band instead of 8: 40% more
    points for every fragment, and 60% more bands, each a walk's fixed cost).
    The displacement's few fragments take the ring's points beside the band's
    in the same walk (matc.engines.evaluate.evaluate_joined)."""
    return plan.slope_root is not None and any(r != plan.slope_root for r in plan.roots)


def _walk(plan: SetPlan, settings: BakeSettings, rows: tuple, roots: list) -> tuple:
    """(each root's values at the band's samples, and where a normal is made,
    the slope root's heights framed by its ring) from one numpy walk of the
    graph; where the ring goes apart (:func:`ring_apart`) the slope root's
    fragments alone take the ring's points too, in the same walk, or in a
    walk of their own past a tile's points."""
    ctx = plan.context
    pts = plane_points(settings.width, settings.height, context=ctx, samples=settings.samples, rows=rows,
                       side=settings.side, dtype=settings.dtype)
    n = len(pts["u"])
    if plan.slope_root is None:
        return evaluate_tiled(plan.material, roots, settings, ctx, pts), None
    halo = halo_points(settings, rows, ctx)
    if ring_apart(plan) and roots != [plan.slope_root]:
        if n <= BAND_POINTS:    # the ring joins the band's points for the displacement's fragments alone
            vals, ring = evaluate_joined(plan.material, roots, plan.slope_root, points=pts, extra=halo,
                                         context=ctx, dtype=settings.dtype)
        else:                   # a band of one row past a tile: in tiles, the ring a walk of its own
            vals = evaluate_tiled(plan.material, roots, settings, ctx, pts)
            ring = evaluate_tiled(plan.material, [plan.slope_root], settings, ctx, halo)[0]
        h = height_of(vals[roots.index(plan.slope_root)])
        return vals, haloed_heights(sample_grid(h[:, None], settings, rows)[..., 0], height_of(ring))
    pts = surface_points(np.concatenate([pts["u"], halo["u"]]), np.concatenate([pts["v"], halo["v"]]),
                         context=ctx, side=settings.side, dtype=settings.dtype)
    vals = evaluate_tiled(plan.material, roots, settings, ctx, pts)
    h = height_of(vals[roots.index(plan.slope_root)])
    inner = sample_grid(h[:n, None], settings, rows)[..., 0]
    return [v[:n] for v in vals], haloed_heights(inner, h[n:])


def set_band(plan: SetPlan, settings: BakeSettings, options: MapOptions, rows: tuple) -> dict:
    """Every map's pixels of rows ``rows``: name -> (rows, width, channels);
    heights absolute (normalised when the whole range is known).  numpy:
    every root, and a normal's ring of samples, in one walk of the graph."""
    got, heights = {}, None
    if plan.roots:
        vals, heights = _walk(plan, settings, rows, list(plan.roots))
        got = {root: box_filter(v, settings, rows) for root, v in zip(plan.roots, vals)}
    return compose_band(plan, settings, options, rows, got, heights)


def compose_band(plan: SetPlan, settings: BakeSettings, options: MapOptions, rows: tuple, got: dict,
                 heights=None) -> dict:
    """The maps of a band from its roots' box-filtered colours ``got`` (root
    -> (rows, width, 3)), whichever engine made them; a normal map's slope is
    of the displacement's heights at the samples framed by their ring
    (``heights``, from set_band's walk; numpy's walk of the slope root alone
    where another engine made ``got``, so a normal is the same on every engine)."""
    slopes, walked = None, heights is not None
    if plan.slope_root is not None:
        if heights is None:
            _, heights = _walk(plan, settings, rows, [plan.slope_root])
        slopes = functools.cache(functools.partial(normal_from_samples, heights, settings, options))
    # one sample a pixel: the walk's framed heights hold the height map's pixels, the same height_of of the
    # same values (box_filter's identity); another engine's height is its own, not numpy's
    inner = heights[1:-1, 1:-1, None] if walked and settings.samples == 1 else None
    out: dict = {}
    later: dict = {}
    shared: dict = {}       # what the band's derived maps have in common (matc.run.pbr)
    for m in plan.maps:
        if m.kind == "normal":
            later[m.name] = slopes
        elif m.kind == "height":
            out[m.name] = inner if inner is not None and m.root == plan.slope_root else height_of(got[m.root])[..., None]
        elif m.kind == "derived":
            later[m.name] = functools.partial(m.derive.pixels, [got[r] for r in m.inputs], shared)
        else:
            out[m.name] = got[m.root]
    return Band([m.name for m in plan.maps], out, later)


class Band(Mapping):
    """A band's maps by name, a normal's and each derived map's made when first read: a set's files
    read them on the thread that writes them (matc.run.set_baker), so that the thread that walks
    the graph only walks it (bench_pbr's stone at 2048², timed band by band in one process: the
    roughness, metallic and ORM formulas 0.10 CPU s, the normal's slopes 0.02, of a thread that takes
    about 0.9 s to walk the set).  The maps of one band are read on one thread at a time.  Pickled (to
    or from a band worker, a cluster), a plain dict of every map, made first."""

    def __init__(self, names: list, made: dict, later: dict):
        self.names, self.made, self.later = names, made, later

    def __getitem__(self, name: str):
        if name not in self.made:
            self.made[name] = self.later.pop(name)()        # KeyError for a map the band does not have
        return self.made[name]

    def __iter__(self):
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __reduce__(self):
        return dict, (dict(self.items()),)
