"""``matc bake --map``: texture sets of one or more materials of a file, from
a source to files named by a pattern (or to arrays).  The library call is
:func:`bake_set` (matc.bake_set); nothing here prints or exits.

Everything that can be refused is refused before the first pixel: unknown
maps, maps whose output a material lacks, a pattern that writes two maps to
one file, a file that is one of the inputs, an output directory that does not
exist.  Materials are then baked in order, each set whole or not at all
(matc.run.set_baker)."""
from __future__ import annotations

import dataclasses
import os
import re
import string
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

from matc.diagnostics import MatcError, Outcome, diag
from matc.display import display
from matc.imageio.files import map_role
from matc.run.inputs import (ContextOptions, compile_source, guard_run, make_context, no_material, resolve_scene,
                             sha256, shipped_files, source_bitmaps)
from matc.system.atomic import write_error
from matc.system.inputs import source_path

PATTERN_FIELDS = ("material", "map")


@dataclass
class BakedSet(Outcome):
    diagnostics: list = field(default_factory=list)
    sets: tuple = ()                    # matc.run.texture_set.TextureSet per material, when written
    pixels: dict = field(default_factory=dict)      # material -> {map: (H, W, C) array}, baked to memory
    engine: str = ""                    # what baked them (with why)
    imports: tuple = ()
    sampling: dict = field(default_factory=dict)    # material -> SamplingChoice, for --samples auto


def file_name_part(name: str) -> str:
    """A material name as it goes into a file name: characters other than
    letters, digits, '.', '-' and '_' become '_', and a name of dots '_'."""
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", name) or "_"
    return "_" if set(safe) == {"."} else safe


def pattern_fields(pattern: str) -> set:
    """The fields ``pattern`` uses; E901 for any but {material} and {map}."""
    used = set()
    try:
        parts = list(string.Formatter().parse(pattern))
    except ValueError as e:
        raise MatcError([diag("E901", f"output pattern '{display(pattern)}': {e} (write {{{{ and }}}} for "
                                      f"braces)")]) from None
    for _, name, spec, conv in parts:
        if name is None:
            continue
        if name not in PATTERN_FIELDS or spec or conv:
            raise MatcError([diag("E901", f"output pattern '{display(pattern)}' has field {{{display(name)}}}; "
                                          f"it may hold {{material}} and {{map}}")])
        used.add(name)
    return used


def output_paths(pattern: str, materials: Sequence[str], maps: Sequence[str], file_part=None) -> dict:
    """(material, map) -> the file ``pattern`` names for it (``file_part(map)``:
    the {map} part of its name, a preset's; None: the map's name); E901 where
    two maps would go to one file."""
    used = pattern_fields(pattern)
    if len(maps) > 1 and "map" not in used:
        raise MatcError([diag("E901", f"{len(maps)} maps ({', '.join(maps)}) would all be written to "
                                      f"'{display(pattern)}'; put {{map}} in -o (e.g. out/{{material}}_{{map}}.png)")])
    if len(materials) > 1 and "material" not in used:
        raise MatcError([diag("E901", f"{len(materials)} materials ({', '.join(materials)}) would all be written "
                                      f"to '{display(pattern)}'; put {{material}} in -o or choose one with "
                                      f"--material")])
    out, where = {}, {}
    for mat in materials:
        for m in maps:
            path = pattern.format(material=file_name_part(mat), map=file_part(m) if file_part else m)
            key = os.path.normcase(os.path.abspath(path))
            if key in where:
                a, b = where[key]
                raise MatcError([diag("E901", f"-o '{display(pattern)}' writes map {b} of '{a}' and map {m} of "
                                              f"'{mat}' to one file, {display(path)}")])
            where[key] = (mat, m)
            out[(mat, m)] = path
    return out


def package_outputs(packages, materials: Sequence[str]) -> dict:
    """material -> its (option, path) packages: each path a pattern that may
    hold {material} (and must, for several materials); E901 otherwise."""
    out: dict = {mat: [] for mat in materials}
    for option, pattern in packages:
        used = pattern_fields(pattern)
        if "map" in used:
            raise MatcError([diag("E901", f"{option} '{display(pattern)}': a package holds every map; "
                                          "its name may hold {material}, not {map}")])
        if len(materials) > 1 and "material" not in used:
            raise MatcError([diag("E901", f"{option}: {len(materials)} materials ({', '.join(materials)}) would "
                                          f"all be packaged in '{display(pattern)}'; put {{material}} in it")])
        for mat in materials:
            out[mat].append((option, pattern.format(material=file_name_part(mat))))
    return out


def displaced(material, side: str) -> bool:
    """Whether ``material`` has a displacement output on ``side`` (a normal map can be made of it;
    matc build asks it too, for a set's maps)."""
    from matc.engines.evaluate import output_root
    try:
        output_root(material, "displacement", side)
    except MatcError:
        return False
    return True


def _directories_exist(paths) -> None:
    for path in paths:
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent):
            raise write_error(path, f"its directory {display(parent)} does not exist")


def tile_plan(plan, settings, diags: list):
    """``plan`` with its bake plane wrapped (matc.passes.tiling): every map's
    noise periodic; W720 and W721, once each, go into ``diags``.  Whether the
    set tiles is recorded in its maps' metadata (bake_set)."""
    from matc.passes.tiling import analyse_tiling
    noise: dict = {}
    found: list = []
    roots = plan.roots + ([plan.slope_root] if plan.slope_root is not None else [])
    for root in dict.fromkeys(roots):
        a = analyse_tiling(plan.material, root, settings.side, plan.context)
        noise.update(a.noise)
        found.extend(d for d in a.diagnostics if d not in found)
    diags.extend(found)
    return dataclasses.replace(plan, context=plan.context.replace(noise_tiling=noise),
                               tiles=not any(d.code == "W720" for d in found))


def set_samples(plan, settings, paths: Optional[dict]):
    """``settings`` with the samples --samples auto chooses for ``plan``: the
    most that any of its maps needs in its own file's encoding."""
    from matc.run import sampling
    from matc.imageio.files import file_kind
    best = None
    for m in plan.maps:
        kind = file_kind(paths[m.name]) if paths is not None else None
        root = plan.slope_root if m.kind == "normal" else m.root
        enc = sampling.encoding_for(kind, settings.bits, role=m.role, pixel_type=settings.pixel_type)
        c = sampling.choose_samples(plan.material, settings, plan.context, enc, root=root)
        if best is None or (c.samples, c.error_steps) > (best.samples, best.error_steps):
            best = c
    return dataclasses.replace(settings, samples=best.samples, sampling=best)


@dataclass
class SetLayout:
    """Where a run's sets go: each material's maps, every file by (material,
    map), each material's packages, and whether a name given whole follows
    its symlink (a name made of a pattern's fields is matc's: a symlink found
    there is replaced, not followed; matc-bake(1), FILES AND COLOUR)."""
    maps_of: dict                       # material -> [map]
    paths: Optional[dict]               # (material, map) -> file; None: to arrays
    packaged: dict                      # material -> [(option, path)]
    follow_maps: bool = True
    follow_package: dict = field(default_factory=dict)

    def outputs(self) -> list:
        """Every file of the run, maps and packages of every material."""
        return [*(self.paths or {}).values(), *(path for pkgs in self.packaged.values() for _, path in pkgs)]

    def files_of(self, material: str) -> Optional[dict]:
        if self.paths is None:
            return None
        return {m: self.paths[(material, m)] for m in self.maps_of[material]}


def package_options(packages) -> tuple:
    """``packages`` as (option, path) pairs: a mapping {"gltf": path, "mtlx":
    path} (the library's spelling) or pairs of the command line's options."""
    if isinstance(packages, dict):
        bad = [k for k in packages if k not in ("gltf", "mtlx")]
        if bad:
            raise MatcError([diag("E901", f"unknown package kind '{display(str(bad[0]))}': gltf or mtlx")])
        return tuple((f"--{kind}", path) for kind, path in packages.items() if path is not None)
    return tuple(packages)


def _check_request(maps: list, packages: tuple, map_options, settings, chosen=None) -> None:
    """What is wrong with the request itself, before anything is read."""
    from matc.engines.bands import check_settings
    from matc.run.sampling import AUTO
    from matc.run.set_baker import refuse_gl
    if not maps and not packages and not chosen:
        raise MatcError([diag("E901", "no map to bake")])
    bad = map_options.problems()
    if bad:
        raise MatcError([diag("E901", m) for m in bad])
    check_settings(dataclasses.replace(settings, samples=1) if settings.samples == AUTO else settings)
    refuse_gl(settings.engine)


def set_layout(pattern: Optional[str], mats: list, maps: list, packages: tuple, side: str,
               chosen=None) -> SetLayout:
    """The files of a run (E901 for a pattern that cannot name them): the
    maps asked for, then the preset's (``chosen``, matc.run.presets), then
    the packages'."""
    from matc.backends.packages import usage, with_package_maps
    from matc.run.pbr import surface_lobes
    kinds = [option for option, _ in packages]

    def wanted(m) -> list:
        lobes = surface_lobes(m, side)
        asked = [*maps, *(chosen.maps_for(displaced(m, side), "transmission" in lobes) if chosen else ())]
        return list(with_package_maps(list(dict.fromkeys(asked)), kinds, displaced(m, side), lobes))
    maps_of = {m.name: wanted(m) for m in mats}
    packaged = package_outputs(packages, [m.name for m in mats])
    if packages and pattern is None:
        raise usage("a package refers to the map files it is made of: bake them to files (-o)")
    if pattern is None:
        return SetLayout(maps_of, None, packaged)
    paths = output_paths(pattern, [m.name for m in mats], list(dict.fromkeys(sum(maps_of.values(), []))),
                         chosen.file_part if chosen else None)
    return SetLayout(maps_of, paths, packaged, follow_maps=not pattern_fields(pattern),
                     follow_package={option: not pattern_fields(name) for option, name in packages})


def _check_outputs(layout: SetLayout, mats: list, settings, map_options, read: list) -> None:
    """Every file of the run refused together, before any pixel: each map's
    encoding, its directory, and what each package would refuse."""
    from matc.backends.packages import check_packages
    from matc.run.set_baker import check_paths
    if layout.paths is None:
        return
    check_paths(layout.paths, {m: map_role(m) for m in sum(layout.maps_of.values(), [])}, settings)
    _directories_exist(layout.paths.values())
    conventions = {"normal": {"matc:normal_convention": map_options.normal_convention}}
    for m in mats:
        if layout.packaged[m.name]:
            check_packages(layout.packaged[m.name], layout.files_of(m.name), conventions, read)


def _plans(mats: list, layout: SetLayout, settings, ctx, diags: list) -> Optional[list]:
    """(material, its checked and tiled SetPlan) per material; None (the
    diagnostics in ``diags``) when one reads what the context lacks."""
    from matc.engines.evaluate import check_context
    from matc.run.maps import plan_set
    plans = []
    for mat in mats:
        plan = plan_set(mat, layout.maps_of[mat.name], settings.side, ctx)
        missing: list = []
        for root in plan.roots + ([plan.slope_root] if plan.slope_root is not None else []):
            missing.extend(d for d in check_context(plan.material, "", settings.side, plan.context, root=root)
                           if d not in missing)
        if missing:
            diags.extend(missing)
            return None
        diags.extend(plan.warnings)
        if settings.tileable:
            plan = tile_plan(plan, settings, diags)
        plans.append((mat, plan))
    return plans


def _bake_plans(got: BakedSet, plans: list, layout: SetLayout, settings, map_options, sha: Optional[str],
                progress) -> None:
    """Each material's set baked in order (whole or not at all), then its packages."""
    from matc.backends.packages import seam_note, write_package
    from matc.run.sampling import AUTO
    from matc.run.set_baker import bake_set_plan
    written = []
    for mat, plan in plans:
        rows = (lambda done, total, name=mat.name: progress(name, done, total)) if progress else None
        mine = layout.files_of(mat.name)
        chosen = set_samples(plan, settings, mine) if settings.samples == AUTO else settings
        if chosen is not settings:
            got.sampling[mat.name] = chosen.sampling
        ts, pixels, _ = bake_set_plan(plan, chosen, map_options, mine, material_name=mat.name,
                                      source_sha256=sha, progress=rows, follow_links=layout.follow_maps)
        if ts is None:
            got.pixels[mat.name] = pixels
            continue
        written.append(ts)
        for option, path in layout.packaged[mat.name]:
            write_package(option, path, ts, follow_links=layout.follow_package[option])
        note = seam_note(ts) if layout.packaged[mat.name] else None
        if note is not None:
            got.diagnostics.append(diag("N722", note))
    got.sets = tuple(written)


def bake_set(source, pattern: Optional[str] = None, *, maps: Sequence[str] = ("color",),
             materials: Optional[Sequence[str]] = None, settings=None, map_options=None,
             context: Optional[ContextOptions] = None, normal: Optional[str] = None,
             view: Optional[str] = None, input_format: Optional[str] = None,
             progress: Optional[Callable[[str, int, int], None]] = None, packages=(),
             preset: Optional[str] = None) -> BakedSet:
    """Bake the texture set ``maps`` (matc-bake(1), MAPS) of ``source``'s
    ``materials`` (None: every material) to the files ``pattern`` names
    ({material}, {map}) or, when ``pattern`` is None, to ``BakedSet.pixels``.
    ``settings`` is a matc.engines.bands.BakeSettings (its label and
    shrink_constant are not used), ``map_options`` a matc.run.maps.MapOptions.
    ``packages``: {"gltf": "a.gltf", "mtlx": "{material}.mtlx"}, written of
    each material's set after it (matc.backends.packages); the maps they are
    made of are baked too, and everything they would refuse is refused before
    the first pixel.  ``preset`` ("unreal"...; matc.run.presets) adds the
    engine's maps after ``maps``, names their files in its way and sets the
    normal convention of ``map_options``."""
    from matc.engines.bands import BakeSettings
    from matc.run.maps import MapOptions
    from matc.run.set_baker import ENGINE_NOTE
    settings = settings or BakeSettings()
    map_options = map_options or MapOptions()
    options = context or ContextOptions()
    got = BakedSet(engine=ENGINE_NOTE)
    try:
        maps, packages = list(dict.fromkeys(maps)), package_options(packages)
        chosen = None
        if preset is not None:
            from matc.run.presets import preset as find_preset
            chosen = find_preset(preset)
            map_options = dataclasses.replace(map_options, normal_convention=chosen.normal_convention)
        _check_request(maps, packages, map_options, settings, chosen)
        scene = resolve_scene(options)
        compiled = compile_source(source, scene, options, input_format, got.diagnostics, materials)
        if compiled is None:
            return got
        got.imports = compiled.imports
        if not compiled.materials:
            raise no_material(source, "bake")
        mats = compiled.materials
        layout = set_layout(pattern, mats, maps, packages, settings.side, chosen)
        shipped = source_bitmaps(source, input_format, mats)
        read = [*got.imports, *shipped_files(shipped)]
        # every output of the run against every other, not one material's against its own
        guard_run(layout.outputs(), [source], options, read)
        _check_outputs(layout, mats, settings, map_options, [source_path(source), *options.files(), *read])
        plans = _plans(mats, layout, settings, make_context(scene, options, shipped, normal=normal, view=view),
                       got.diagnostics)
        if plans is not None:
            _bake_plans(got, plans, layout, settings, map_options, sha256(source) if pattern is not None else None,
                        progress)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got
