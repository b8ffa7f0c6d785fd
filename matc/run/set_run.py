"""Every ``matc bake`` run, the one bake orchestrator: texture sets of one or
more materials of a file, from a source to files named by a pattern (or to
arrays), and a single bake, a set of one map to a file named whole
(:class:`SetRequest`'s ``single``; matc.run.runs.bake_texture).  The library
calls are :func:`bake_set` (matc.bake_set) and bake_texture; nothing here
prints or exits.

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
from typing import Callable, Mapping, Optional, Sequence

from matc.diagnostics import MatcError, Outcome, diag
from matc.display import display
from matc.imageio.files import map_role
from matc.run.inputs import (ContextOptions, choose_material, compile_source, guard_run, make_context, no_material,
                             resolve_scene, sha256, shipped_files, source_bitmaps)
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
    materials: tuple = ()               # the names of the materials baked, once chosen
    shipped_bitmaps: tuple = ()         # the bitmaps/ files beside the source that the bake reads
    results: dict = field(default_factory=dict)     # material -> {map: matc.engines.bands.BakeResult}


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
    """material -> its packages (matc.backends.packages.Package), each of
    ``packages`` with its pattern filled: a pattern may hold {material} (and
    must, for several materials); E901 otherwise."""
    out: dict = {mat: [] for mat in materials}
    for package in packages:
        pattern = package.path
        used = pattern_fields(pattern)
        if "map" in used:
            raise MatcError([diag("E901", f"{package.said} '{display(pattern)}': a package holds every map; "
                                          "its name may hold {material}, not {map}")])
        if len(materials) > 1 and "material" not in used:
            raise MatcError([diag("E901", f"{package.said}: {len(materials)} materials ({', '.join(materials)}) "
                                          f"would all be packaged in '{display(pattern)}'; put {{material}} in it")])
        for mat in materials:
            out[mat].append(dataclasses.replace(package, path=pattern.format(material=file_name_part(mat))))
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


def set_samples(plan, settings, paths: Optional[dict], by_label: bool = False):
    """``settings`` with the samples --samples auto chooses for ``plan``: the
    most that any of its maps needs in its own file's encoding.  ``by_label``:
    the one map is ``settings.label``'s output, measured in its file's
    channels (a displacement's one height), as a single bake measures it."""
    from matc.run import sampling
    from matc.imageio.files import file_kind
    best = None
    for m in plan.maps:
        kind = file_kind(paths[m.name]) if paths is not None else None
        root = None if by_label else plan.slope_root if m.kind == "normal" else m.root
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
    packaged: dict                      # material -> [Package]
    follow_maps: bool = True
    follow_package: dict = field(default_factory=dict)

    def outputs(self) -> list:
        """Every file of the run, maps and packages of every material."""
        return [*(self.paths or {}).values(), *(p.path for pkgs in self.packaged.values() for p in pkgs)]

    def files_of(self, material: str) -> Optional[dict]:
        if self.paths is None:
            return None
        return {m: self.paths[(material, m)] for m in self.maps_of[material]}


def package_requests(packages) -> tuple:
    """``packages`` as the run's Packages (matc.backends.packages): the
    library's mapping {"gltf": path, "mtlx": path} (its messages name
    packages["gltf"]), or Packages that name themselves in their caller's
    words (matc bake's --gltf, a build manifest's 'gltf').  Pairs of the
    command line's options ([("--gltf", path)]) are refused: that spelling
    is the command's, not the library's (issue 21)."""
    from matc.backends.packages import KINDS, Package
    if not packages:
        return ()
    if isinstance(packages, Mapping):
        got = tuple(Package(kind, path) for kind, path in packages.items() if path is not None)
    else:
        got = tuple(packages)
    if not all(isinstance(p, Package) for p in got):
        raise MatcError([diag("E901", 'packages is a mapping of kind to file: {"gltf": path, "mtlx": path}')])
    bad = [p.kind for p in got if p.kind not in KINDS]
    if bad:
        raise MatcError([diag("E901", f"unknown package kind '{display(str(bad[0]))}': gltf or mtlx")])
    if len({p.kind for p in got}) < len(got):
        raise MatcError([diag("E901", "one package of each kind: gltf, mtlx")])
    return got


def _check_request(maps: list, packages: tuple, map_options, settings, chosen=None) -> None:
    """What is wrong with the request itself, before anything is read."""
    from matc.engines.bands import check_settings
    from matc.run.sampling import AUTO
    if not maps and not packages and not chosen:
        raise MatcError([diag("E901", "no map to bake")])
    bad = map_options.problems()
    if bad:
        raise MatcError([diag("E901", m) for m in bad])
    check_settings(dataclasses.replace(settings, samples=1) if settings.samples == AUTO else settings)


def set_layout(pattern: Optional[str], mats: list, maps: list, packages: tuple, side: str,
               chosen=None) -> SetLayout:
    """The files of a run (E901 for a pattern that cannot name them): the
    maps asked for, then the preset's (``chosen``, matc.run.presets), then
    the packages'."""
    from matc.backends.packages import usage, with_package_maps
    from matc.run.pbr import surface_lobes
    kinds = [p.kind for p in packages]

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
                     follow_package={p.kind: not pattern_fields(p.path) for p in packages})


def single_layout(out: Optional[str], mat, label: str, follow_links: bool) -> SetLayout:
    """The one file of a single --label bake: ``out`` as it is named (not a
    pattern), or an array."""
    return SetLayout({mat.name: [label]}, None if out is None else {(mat.name, label): out}, {mat.name: []},
                     follow_maps=follow_links)


def _check_outputs(layout: SetLayout, mats: list, settings, map_options, read: list) -> None:
    """Every file of the run refused together, before any pixel: what each
    package would refuse (first: a combination no install can make, such as
    a MaterialX document of .ktx2 maps, before what this install lacks), each
    map's encoding, its directory."""
    from matc.backends.packages import check_packages
    from matc.run.set_baker import check_paths
    if layout.paths is None:
        return
    conventions = {"normal": {"matc:normal_convention": map_options.normal_convention}}
    for m in mats:
        if layout.packaged[m.name]:
            check_packages(layout.packaged[m.name], layout.files_of(m.name), conventions, read)
    check_paths(layout.paths, {m: map_role(m) for m in sum(layout.maps_of.values(), [])}, settings)
    _directories_exist(layout.paths.values())


def _plans(mats: list, layout: SetLayout, settings, ctx, diags: list, single: bool = False) -> Optional[list]:
    """(material, its checked and tiled SetPlan) per material; None (the
    diagnostics in ``diags``) when one reads what the context lacks."""
    from matc.engines.evaluate import check_context
    from matc.run.maps import plan_set
    plans = []
    for mat in mats:
        plan = plan_set(mat, layout.maps_of[mat.name], settings.side, ctx, labels_first=single)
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


@dataclass(frozen=True)
class SetRequest:
    """A run of ``matc bake``, as the library takes it: a set of maps to a
    pattern, or (``single``) one label to one file named as it is."""
    out: Optional[str]                  # the pattern, or the single bake's file; None: to arrays
    maps: tuple
    materials: Optional[Sequence[str]]
    settings: object                    # matc.engines.bands.BakeSettings
    map_options: object                 # matc.run.maps.MapOptions
    options: ContextOptions
    normal: Optional[str] = None
    view: Optional[str] = None
    input_format: Optional[str] = None
    progress: Optional[Callable[[str, int, int], None]] = None
    packages: tuple = ()                # matc.backends.packages.Package
    chosen: Optional[object] = None     # the preset (matc.run.presets)
    single: bool = False                # a --label bake: exactly one material, ``out`` not a pattern
    follow_links: bool = True           # single: False for a name made of a pattern (matc build)


def prepare_request(source, req: SetRequest, got: BakedSet) -> Optional[tuple]:
    """Everything before the pixels, for sets and single bakes alike: the
    request checked, the source compiled, the materials chosen, every output
    guarded and checked, each material's plan checked and tiled.  (plans,
    layout), or None with the diagnostics in ``got``."""
    maps = list(dict.fromkeys(req.maps))
    _check_request(maps, req.packages, req.map_options, req.settings, req.chosen)
    if req.single:          # a file named whole: refused against the inputs before the compile too
        guard_run([req.out], [source], req.options)
    scene = resolve_scene(req.options)
    compiled = compile_source(source, scene, req.options, req.input_format, got.diagnostics, req.materials)
    if compiled is None:
        return None
    got.imports = compiled.imports
    if req.single:
        mats = [choose_material(compiled.materials, source, "bake")]
        layout = single_layout(req.out, mats[0], maps[0], req.follow_links)
    elif not compiled.materials:
        raise no_material(source, "bake")
    else:
        mats = compiled.materials
        layout = set_layout(req.out, mats, maps, req.packages, req.settings.side, req.chosen)
    got.materials = tuple(m.name for m in mats)
    shipped = source_bitmaps(source, req.input_format, mats)
    got.shipped_bitmaps = shipped_files(shipped)
    read = [*got.imports, *got.shipped_bitmaps]
    # every output of the run against every other, not one material's against its own
    guard_run(layout.outputs(), [source], req.options, read)
    _check_outputs(layout, mats, req.settings, req.map_options, [source_path(source), *req.options.files(), *read])
    ctx = make_context(scene, req.options, shipped, normal=req.normal, view=req.view)
    plans = _plans(mats, layout, req.settings, ctx, got.diagnostics, req.single)
    return None if plans is None else (plans, layout)


def plan_samples(plan, settings, paths: Optional[dict], single: bool = False):
    """``settings`` as the bake of ``plan`` takes them: with the samples
    --samples auto chooses (set_samples), else as they are."""
    from matc.run.sampling import AUTO
    if settings.samples != AUTO:
        return settings
    if single:              # a label's own output, measured in its file's channels as it always was
        settings = dataclasses.replace(settings, label=plan.maps[0].name)
    return set_samples(plan, settings, paths, by_label=single and plan.maps[0].kind in ("rgb", "height"))


def _bake_plans(got: BakedSet, req: SetRequest, plans: list, layout: SetLayout, sha: Optional[str]) -> None:
    """Each material's set baked in order (whole or not at all), then its packages."""
    from matc.backends.packages import seam_note, write_package
    from matc.run.set_baker import SetBake, bake_set_plan
    written = []
    for mat, plan in plans:
        rows = (lambda done, total, name=mat.name: req.progress(name, done, total)) if req.progress else None
        mine = layout.files_of(mat.name)
        chosen = plan_samples(plan, req.settings, mine, req.single)
        if chosen.sampling is not None:
            got.sampling[mat.name] = chosen.sampling
        baked = bake_set_plan(SetBake(plan, chosen, req.map_options, mat.name, sha, single=req.single), mine,
                              progress=rows, follow_links=layout.follow_maps)
        got.results[mat.name] = baked.results
        got.engine = got.engine or baked.description
        if baked.written is None:
            got.pixels[mat.name] = baked.pixels
            continue
        written.append(baked.written)
        for package in layout.packaged[mat.name]:
            write_package(package, baked.written, follow_links=layout.follow_package[package.kind])
        note = seam_note(baked.written) if layout.packaged[mat.name] else None
        if note is not None:
            got.diagnostics.append(diag("N722", note))
    got.sets = tuple(written)


def run_request(source, req: SetRequest) -> BakedSet:
    """Bake ``req`` of ``source``: the one orchestrator of ``matc bake``
    (sets, packages and single bakes)."""
    got = BakedSet()
    try:
        prepared = prepare_request(source, req, got)
        if prepared is not None:
            _bake_plans(got, req, *prepared, sha256(source) if req.out is not None else None)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


def bake_set(source, pattern: Optional[str] = None, *, maps: Sequence[str] = ("color",),
             materials: Optional[Sequence[str]] = None, settings=None, map_options=None,
             context: Optional[ContextOptions] = None, normal: Optional[str] = None,
             view: Optional[str] = None, input_format: Optional[str] = None,
             progress: Optional[Callable[[str, int, int], None]] = None, packages=None,
             preset: Optional[str] = None) -> BakedSet:
    """Bake the texture set ``maps`` (matc-bake(1), MAPS) of ``source``'s
    ``materials`` (None: every material) to the files ``pattern`` names
    ({material}, {map}) or, when ``pattern`` is None, to ``BakedSet.pixels``.
    ``settings`` is a matc.engines.bands.BakeSettings (its label and
    shrink_constant are not used), ``map_options`` a matc.run.maps.MapOptions.
    ``packages``: {"gltf": "a.gltf", "mtlx": "{material}.mtlx"} (or
    matc.Package objects, which messages name as their caller does), written of
    each material's set after it (matc.backends.packages); the maps they are
    made of are baked too, and everything they would refuse is refused before
    the first pixel.  ``preset`` ("unreal"...; matc.run.presets) adds the
    engine's maps after ``maps``, names their files in its way and sets the
    normal convention of ``map_options``."""
    from matc.engines.bands import BakeSettings
    from matc.run.maps import MapOptions
    map_options = map_options or MapOptions()
    try:
        chosen = None
        if preset is not None:
            from matc.run.presets import preset as find_preset
            chosen = find_preset(preset)
            map_options = dataclasses.replace(map_options, normal_convention=chosen.normal_convention)
        wrapped = package_requests(packages)
    except MatcError as e:
        return BakedSet(diagnostics=list(e.diagnostics))
    return run_request(source, SetRequest(pattern, tuple(maps), materials, settings or BakeSettings(), map_options,
                                          context or ContextOptions(), normal, view, input_format, progress,
                                          wrapped, chosen))
