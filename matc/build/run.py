"""The one place ``matc build`` calls the run layer: :func:`run_bake` turns a
target into the run layer's request (the settings, the context, the map
options, the packages, as ``matc bake`` would pass them) and returns what the
build keeps of the result.  Every other module of matc.build speaks only of
targets, so the run layer can move and change its signatures behind this
module alone.  (The distributed build's band evaluation, matc.engines.bands's
engines, is below the run layer and is called from matc.build.distributed.)
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Callable, Optional

from matc.build.manifest import Target, in_root


@dataclass
class Ran:
    """What a bake of a target gave: its status, diagnostics and what it read."""
    status: int                         # matc bake's exit status; 0 made
    diagnostics: list = field(default_factory=list)
    imports: tuple = ()                 # real paths of the files its imports read
    bitmaps: tuple = ()                 # the bitmaps/ files beside the source that it read
    job: object = None                  # prepare=True: the single map's bake job, for a cluster's bands
    sources: object = None              # the texts its diagnostics point into (report.format_text's sources)


def bake_request(target: Target, root: str):
    """(BakeSettings, ContextOptions) of ``target``, paths made absolute."""
    from matc.run.bands import BakeSettings
    from matc.run.image_kinds import pixel_type_for
    from matc.run.runs import ContextOptions
    o = dict(target.options)
    first_map = target.set_maps[0][1] if target.set_maps else target.out
    settings = BakeSettings(label=target.map if not target.is_set else "color", side=o.get("side", "front"),
                            width=target.width, height=target.height, samples=o.get("samples", "auto"),
                            precision=o.get("precision", "float32"),
                            pixel_type=pixel_type_for(first_map, o.get("format")),     # EXR's, not PNG's
                            engine=o.get("engine", "auto"), shrink_constant=o.get("shrink_constant", False),
                            tileable=o.get("tileable", False))
    env = o.get("environment")
    if env and env.startswith("image:"):
        env = "image:" + in_root(root, env[len("image:"):])
    context = ContextOptions(scene=in_root(root, o["scene"]) if o.get("scene") else None,
                             layers=tuple(o.get("layers", ())),
                             bitmaps=tuple(f"{k}={in_root(root, v)}" for k, _, v in
                                           (b.partition("=") for b in o.get("bitmaps", ()))),
                             lights=tuple(o.get("lights", ())), environment=env, time=o.get("time"),
                             alternative=o.get("alternative"))
    return settings, context


def _escaped(path: str) -> str:
    """``path`` as a pattern of matc bake --map that names just it."""
    return path.replace("{", "{{").replace("}", "}}")


def run_bake(target: Target, root: str, *, place: Optional[Callable[[str], str]] = None,
             prepare: bool = False) -> Ran:
    """Bake ``target`` (paths relative to the manifest's folder ``root``) as
    ``matc bake`` would: a single label through bake_texture, a texture set
    and its packages through bake_set.  ``place(path)``: where to write the
    file the target names ``path`` (a cluster worker's scratch copy; by
    default the path itself).  ``prepare``: a single label only, stop before
    the pixels and return its job (matc.build.distributed bakes its bands).
    A name made of the manifest's patterns is matc's: a link at it is
    replaced, never written through (follow_links False)."""
    from matc import api
    place = place or (lambda p: p)
    settings, context = bake_request(target, root)
    source = in_root(root, target.source)
    if not target.is_set:
        out = place(in_root(root, target.out))
        if prepare:
            from matc.run.runs import prepare_bake
            got, job = prepare_bake(source, out, settings=settings, material=target.material, context=context)
            return Ran(got.exit_status() or 1 if job is None else 0, got.diagnostics, got.imports,
                       got.shipped_bitmaps, job, getattr(got, "sources", None))
        res = api.bake_texture(source, out, settings=settings, material=target.material, context=context,
                               follow_links=False)
        return Ran(res.exit_status(), res.diagnostics, res.imports, res.shipped_bitmaps, sources=res.sources)
    from matc.run.maps import MapOptions
    o = dict(target.options)
    map_options = MapOptions(normal_strength=o.get("normal_strength", 1.0),
                             normal_convention=o.get("normal_convention", "opengl"),
                             height_range=o.get("height_range", "normalized"))
    # the maps' pattern: the target's own {map}, everything else as it is
    pattern = _escaped(place(in_root(root, target.pattern))).replace("{{map}}", "{map}")
    # each package named by its manifest key in messages ('gltf'), not by matc bake's option
    packages = [api.Package(kind, _escaped(place(in_root(root, path))), f"'{kind}'") for kind, path in target.packages]
    res = api.bake_set(source, pattern, maps=[m for m, _ in target.set_maps],
                       materials=[target.material] if target.material else None, settings=settings,
                       map_options=map_options, context=context, packages=packages, preset=o.get("preset"))
    status = res.exit_status()
    return Ran(status, res.diagnostics, res.imports, res.shipped_bitmaps if status == 0 else (),
               sources=res.sources)


def set_maps(wanted, kinds, material, side: str, preset: Optional[str] = None) -> tuple:
    """The maps a set of ``wanted`` maps writes with ``preset``'s (an engine's,
    matc.run.presets) and packages of ``kinds`` ("gltf", "mtlx") for
    ``material`` (None: not known; it is then taken not to displace): matc
    bake's own choice (matc.run.set_run.set_layout's order)."""
    from matc.backends.packages import with_package_maps
    from matc.run.pbr import surface_lobes
    from matc.run.presets import PRESETS
    from matc.run.set_run import displaced
    bumpy = material is not None and displaced(material, side)
    lobes = surface_lobes(material, side) if material is not None else frozenset()
    asked = list(dict.fromkeys([*wanted, *(PRESETS[preset].maps_for(bumpy, "transmission" in lobes)
                                           if preset else ())]))
    return with_package_maps(tuple(asked), kinds, bumpy, lobes)


def scratch_place(scratch: str) -> Callable[[str], str]:
    """place() for run_bake that writes every file under ``scratch`` at its
    absolute path (so a package's references to its maps are what they
    would be in place)."""
    def place(path: str) -> str:
        return os.path.join(scratch, os.path.splitdrive(os.path.abspath(path))[1].lstrip("\\/"))
    return place
