"""One band of a texture set: every map of a matc.run.maps.SetPlan over a
band of pixel rows, from its roots' colours.

numpy evaluates the plan's roots at the pixels' samples in one walk of the
set's material (shared subgraphs once) and box-filters each
(:func:`set_band`); another engine gives each root's band its own way
(matc.run.plan_engines).  :func:`compose_band` makes the maps of them either
way: a height one channel, a derived map its formula (matc.run.pbr), and a
normal map the pixel's mean slope of the displacement, evaluated at the
corners of the pixels' samples (central differences at +-1/2 sample, see
:func:`normal_from_corners`).
"""
from __future__ import annotations

import numpy as np

from matc.engines.bands import BakeSettings, box_filter, evaluate_tiled, sample_mean
from matc.engines.evaluate import plane_points, sample_offsets, surface_points
from matc.run.maps import MapOptions, SetPlan


def corner_points(settings: BakeSettings, rows: tuple, context) -> tuple:
    """The plane's points at the corners of the sample grid of pixel rows
    ``rows``: (k*rows + 1) x (k*width + 1) of them, row by row from the top,
    with k x k samples a pixel; and that grid's shape."""
    k = len(sample_offsets(settings.samples))
    nx, ny = k * settings.width, k * settings.height
    xs = np.arange(nx + 1, dtype=np.float64) / nx
    ys = np.arange(k * rows[0], k * rows[1] + 1, dtype=np.float64) / ny
    shape = (len(ys), len(xs))
    u = np.broadcast_to(xs[None, :], shape).reshape(-1).astype(settings.dtype)
    v = np.broadcast_to(1.0 - ys[:, None], shape).reshape(-1).astype(settings.dtype)
    return surface_points(u, v, context=context, side=settings.side, dtype=settings.dtype), shape


def height_of(rgb: np.ndarray) -> np.ndarray:
    """A displacement colour's height, (R + G + B) / 3, as matc.engines.bands's displacement bakes it."""
    dt = rgb.dtype.type
    with np.errstate(all="ignore"):
        return (rgb[..., 0] + rgb[..., 1] + rgb[..., 2]) / dt(3.0)


def normal_from_corners(h: np.ndarray, settings: BakeSettings, options: MapOptions) -> np.ndarray:
    """The encoded tangent-space normals (rows, width, 3) of heights ``h`` at
    the sample grid's corners (k*rows + 1, k*width + 1).  Each sample cell's
    slope is the central difference across it, its corners averaged per side
    (dh/du = (right - left) / cell width; v grows upwards, rows downwards); a
    pixel's slope is the mean over its k x k cells.  n = normalise(-s dh/du,
    -s dh/dv, 1) (Y negated for directx), written as n * 0.5 + 0.5."""
    k = len(sample_offsets(settings.samples))
    dt = np.dtype(settings.dtype)
    du, dv = dt.type(1.0 / (k * settings.width)), dt.type(1.0 / (k * settings.height))
    with np.errstate(all="ignore"):
        across = h[:-1] + h[1:]                 # each cell's left and right sides, summed down them
        dhdu = (across[:, 1:] - across[:, :-1]) / (dt.type(2.0) * du)
        down = h[:, :-1] + h[:, 1:]             # each cell's top and bottom sides
        dhdv = (down[:-1] - down[1:]) / (dt.type(2.0) * dv)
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
    heights absolute (normalised when the whole range is known).  numpy:
    every root in one walk of the graph."""
    got: dict = {}
    if plan.roots:
        pts = plane_points(settings.width, settings.height, context=plan.context, samples=settings.samples,
                           rows=rows, side=settings.side, dtype=settings.dtype)
        vals = evaluate_tiled(plan.material, plan.roots, settings, plan.context, pts)
        got = {root: box_filter(v, settings, rows) for root, v in zip(plan.roots, vals)}
    return compose_band(plan, settings, options, rows, got)


def compose_band(plan: SetPlan, settings: BakeSettings, options: MapOptions, rows: tuple, got: dict) -> dict:
    """The maps of a band from its roots' box-filtered colours ``got`` (root
    -> (rows, width, 3)), whichever engine made them; a normal map's slope is
    evaluated here, at the samples' corners."""
    slopes = None
    if plan.slope_root is not None:
        pts, shape = corner_points(settings, rows, plan.context)
        h = height_of(evaluate_tiled(plan.material, [plan.slope_root], settings, plan.context, pts)[0])
        slopes = normal_from_corners(h.reshape(shape), settings, options)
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
