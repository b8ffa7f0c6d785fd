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

from matc.compiler import compile_paths
from matc.diagnostics import MatcError, Outcome, diag
from matc.display import display
from matc.run.runs import ContextOptions, _scene, _sha256, plane_context, source_bitmaps
from matc.system.atomic import guard_outputs, write_error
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


def output_paths(pattern: str, materials: Sequence[str], maps: Sequence[str]) -> dict:
    """(material, map) -> the file ``pattern`` names for it; E901 where two
    maps would go to one file."""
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
            path = pattern.format(material=file_name_part(mat), map=m)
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


def _displaced(material, side: str) -> bool:
    """Whether ``material`` has a displacement output on ``side`` (a normal map can be made of it)."""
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
        enc = sampling.encoding_for(kind, settings.bits, role=m.role, pixel_type=settings.format)
        c = sampling.choose_samples(plan.material, settings, plan.context, enc, root=root)
        if best is None or (c.samples, c.error_steps) > (best.samples, best.error_steps):
            best = c
    return dataclasses.replace(settings, samples=best.samples, sampling=best)


def bake_set(source, pattern: Optional[str] = None, *, maps: Sequence[str] = ("color",),
             materials: Optional[Sequence[str]] = None, settings=None, map_options=None,
             context: Optional[ContextOptions] = None, normal: Optional[str] = None,
             view: Optional[str] = None, input_format: Optional[str] = None,
             progress: Optional[Callable[[str, int, int], None]] = None, packages: Sequence = ()) -> BakedSet:
    """Bake the texture set ``maps`` (matc-bake(1), MAPS) of ``source``'s
    ``materials`` (None: every material) to the files ``pattern`` names
    ({material}, {map}) or, when ``pattern`` is None, to ``BakedSet.pixels``.
    ``settings`` is a matc.engines.bands.BakeSettings (its output and
    shrink_constant are not used), ``map_options`` a matc.run.maps.MapOptions.
    ``packages``: (option, path) pairs, ("--gltf", "a.gltf") or ("--mtlx",
    "{material}.mtlx"), written of each material's set after it
    (matc.backends.packages); the maps they are made of are baked too, and
    everything they would refuse is refused before the first pixel."""
    from matc.backends.packages import check_packages, seam_note, usage, with_package_maps, write_package
    from matc.engines.bands import BakeSettings, check_settings
    from matc.run.set_baker import ENGINE_NOTE, bake_set as bake_plan, check_paths, refuse_gl
    from matc.engines.evaluate import check_context
    from matc.run.maps import MapOptions, map_role, plan_set
    settings = settings or BakeSettings()
    map_options = map_options or MapOptions()
    options = context or ContextOptions()
    maps = list(dict.fromkeys(maps))
    packages = tuple(packages)
    got = BakedSet(engine=ENGINE_NOTE)
    try:
        if not maps and not packages:
            raise MatcError([diag("E901", "no map to bake")])
        bad = map_options.problems()
        if bad:
            raise MatcError([diag("E901", m) for m in bad])
        from matc.run.sampling import AUTO
        auto = settings.samples == AUTO
        check_settings(dataclasses.replace(settings, samples=1) if auto else settings)
        refuse_gl(settings.engine)
        sc = _scene(options)
        res = compile_paths([source], kind=input_format, materials=list(materials) if materials else None,
                            scene=sc, approx_error=options.approx_error)
        got.diagnostics.extend(res.diagnostics)
        got.imports = tuple(res.imports)
        if res.program is None:
            return got
        mats = list(res.program.materials)
        if not mats:
            raise MatcError([diag("E901", f"{display(str(getattr(source, 'name', source)))} has no material "
                                          f"to bake")])
        kinds = [option for option, _ in packages]
        maps_of = {m.name: list(with_package_maps(maps, kinds, _displaced(m, settings.side))) for m in mats}
        packaged = package_outputs(packages, [m.name for m in mats])
        if packages and pattern is None:
            raise usage("a package refers to the map files it is made of: bake them to files (-o)")
        inputs = [source_path(source), *options.files(), *got.imports]
        outputs: list = []
        if pattern is not None:
            paths = output_paths(pattern, [m.name for m in mats], list(dict.fromkeys(sum(maps_of.values(), []))))
            # every output of the run against every other, not one material's against its own
            outputs = [*paths.values(), *(path for m in mats for _, path in packaged[m.name])]
            guard_outputs(outputs, inputs)
            check_paths(paths, {m: map_role(m) for m in sum(maps_of.values(), [])}, settings)
            _directories_exist(paths.values())
        conventions = {"normal": {"matc:normal_convention": map_options.normal_convention}}
        for m in mats if packages else ():
            check_packages(packaged[m.name], {k: paths[(m.name, k)] for k in maps_of[m.name]}, conventions, inputs)
        shipped = source_bitmaps(source, input_format, mats)
        guard_outputs(outputs, [p for p in shipped.values() if isinstance(p, str)])
        # a name made of a pattern's fields is matc's: a symlink found there is replaced, not
        # followed (matc-bake(1), FILES AND COLOUR); a name given as it is follows its link
        follow_maps = pattern is not None and not pattern_fields(pattern)
        follow_package = {option: not pattern_fields(name) for option, name in packages}
        ctx = plane_context(sc, options, shipped, normal, view)
        plans = []
        for mat in mats:
            plan = plan_set(mat, maps_of[mat.name], settings.side, ctx)
            missing = []
            for root in plan.roots + ([plan.slope_root] if plan.slope_root is not None else []):
                missing.extend(d for d in check_context(plan.material, "", settings.side, plan.context,
                                                        root=root) if d not in missing)
            if missing:
                got.diagnostics.extend(missing)
                return got
            got.diagnostics.extend(plan.warnings)
            if settings.tileable:
                plan = tile_plan(plan, settings, got.diagnostics)
            plans.append((mat, plan))
        sha = _sha256(source) if pattern is not None else None
        written = []
        for mat, plan in plans:
            rows = (lambda done, total, name=mat.name: progress(name, done, total)) if progress else None
            mine = {m: paths[(mat.name, m)] for m in maps_of[mat.name]} if pattern is not None else None
            chosen = set_samples(plan, settings, mine) if auto else settings
            if auto:
                got.sampling[mat.name] = chosen.sampling
            ts, pixels, _ = bake_plan(plan, chosen, map_options, mine, material_name=mat.name,
                                      source_sha256=sha, progress=rows, follow_links=follow_maps)
            if ts is not None:
                written.append(ts)
                for option, path in packaged[mat.name]:
                    write_package(option, path, ts, follow_links=follow_package[option])
                note = seam_note(ts) if packaged[mat.name] else None
                if note is not None:
                    got.diagnostics.append(diag("N722", note))
            else:
                got.pixels[mat.name] = pixels
        got.sets = tuple(written)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got
