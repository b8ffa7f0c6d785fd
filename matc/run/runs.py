"""Bake, preview and bench runs, from a source to pixels or a file: the one
code path behind ``matc bake``, ``matc preview``, ``matc bench`` and their
library calls (matc.api).

A run compiles its source, picks one material, builds the bake context that
the options describe on top of the scene file's (each of those steps is
matc.run.inputs', shared with ``bake --map``), checks that the material
reads nothing the context lacks, and only then bakes.  A bake is a texture
set of one map: its run is matc.run.set_run's, the one bake orchestrator.  Nothing here prints
or exits: every problem is a diagnostic in the result (see
matc.diagnostics.exit_status for what it makes the exit status).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

from matc.diagnostics import MatcError, Outcome, diag
from matc.run.inputs import (ContextOptions, choose_material, compile_source, guard_run, make_context,
                             resolve_scene, sha256, shipped_files, source_bitmaps)


@dataclass
class Baked(Outcome):
    diagnostics: list = field(default_factory=list)
    material: Optional[str] = None      # the material baked
    result: Optional[object] = None     # matc.engines.bands.BakeResult, when written to a file
    pixels: Optional[object] = None     # (height, width, channels) array, when baked to memory
    imports: tuple = ()                 # real paths of the files the source's imports read
    shipped_bitmaps: tuple = ()         # the bitmaps/ files beside the source that the bake reads
    sampling: Optional[object] = None   # matc.run.sampling.SamplingChoice, for --samples auto


@dataclass
class Previewed(Outcome):
    diagnostics: list = field(default_factory=list)
    material: Optional[str] = None
    pixels: Optional[object] = None     # (size, size, 3) linear float64


@dataclass
class Benched(Outcome):
    diagnostics: list = field(default_factory=list)
    material: Optional[str] = None
    bench: Optional[object] = None      # matc.run.benchmark.Bench


# --------------------------------------------------------------------------- the runs


@dataclass(frozen=True)
class BakeJob:
    """A bake ready to run: everything matc.engines.bands needs (picklable, so a
    cluster's workers can take it)."""
    material: object                    # matc.ir.fragments.Material
    settings: object                    # matc.engines.bands.BakeSettings
    context: object                     # matc.ir.context.BakeContext
    source_sha256: Optional[str]


def _single(source, out, settings, material, context, normal, view, input_format, progress,
            follow_links: bool = True):
    """The request of a single --label bake: a texture set of that one map (matc.run.set_run)."""
    from matc.engines.bands import BakeSettings
    from matc.run.maps import MapOptions
    from matc.run.set_run import SetRequest
    settings = settings or BakeSettings()
    return SetRequest(out, (settings.label,), [material] if material else None, settings, MapOptions(),
                      context or ContextOptions(), normal, view, input_format, progress, single=True,
                      follow_links=follow_links)


def _baked(got, out: Optional[str]) -> Baked:
    """A single bake's result, of the set of one map that made it."""
    res = Baked(diagnostics=got.diagnostics, material=got.materials[0] if got.materials else None,
                imports=got.imports, shipped_bitmaps=got.shipped_bitmaps)
    if res.material is None:
        return res
    res.sampling = got.sampling.get(res.material)
    if res.material in got.pixels:
        res.pixels = next(iter(got.pixels[res.material].values()))
    if out is not None and res.material in got.results:
        (res.result,) = got.results[res.material].values()
    return res


def prepare_bake(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                 context: Optional[ContextOptions] = None, normal: Optional[str] = None,
                 view: Optional[str] = None, input_format: Optional[str] = None) -> tuple[Baked, Optional[BakeJob]]:
    """Everything of :func:`bake_texture` before the pixels (matc build's
    cluster bakes the bands): compile, choose the material, build, check and
    tile the context, choose the samples.  The job is None when the result's
    diagnostics say why it cannot bake; a map that is not an output label of
    the material (albedo, a derived map) has no job: a cluster bakes labels."""
    from matc.run.set_run import BakedSet, plan_samples, prepare_request
    req = _single(source, out, settings, material, context, normal, view, input_format, None)
    got = BakedSet()
    try:
        prepared = prepare_request(source, req, got)
        if prepared is None:
            return _baked(got, out), None
        [(mat, plan)], layout = prepared
        chosen = plan_samples(plan, req.settings, layout.files_of(mat.name), single=True)
        if chosen.sampling is not None:
            got.sampling[mat.name] = chosen.sampling
        if plan.maps[0].kind not in ("rgb", "height") or plan.maps[0].name not in {o.label for _, o in
                                                                                   mat.outputs()}:
            raise MatcError([diag("E901", f"map '{plan.maps[0].name}' is not an output label of material "
                                          f"'{mat.name}': bake it without a cluster")])
        return _baked(got, out), BakeJob(plan.material, chosen, plan.context, sha256(source) if out else None)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return _baked(got, out), None


def bake_texture(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                 context: Optional[ContextOptions] = None, normal: Optional[str] = None,
                 view: Optional[str] = None, input_format: Optional[str] = None,
                 progress: Optional[Callable[[str, int, int], None]] = None, follow_links: bool = True) -> Baked:
    """Bake ``source``'s material (matc.engines.bands.BakeSettings ``settings``) over the
    bake plane: to ``out`` (.exr, .png, .tif, .tx or .ktx2, atomically) or, when ``out`` is None,
    to ``Baked.pixels``.  ``settings.label`` is an output label of the material or
    any map of a texture set (albedo, roughness...; matc-bake(1), MAPS): a single
    bake is a texture set of one map (matc.run.set_run), on any engine.
    ``normal`` and ``view`` are X,Y,Z specs of the
    plane's normal and the direction to the viewer.  ``progress(material,
    rows_done, rows_total)`` is called after each band of a file bake.
    ``follow_links`` False: ``out`` is a name made of a pattern (matc build),
    and a symlink there is replaced rather than written through."""
    from matc.run.set_run import run_request
    req = _single(source, out, settings, material, context, normal, view, input_format, progress, follow_links)
    return _baked(run_request(source, req), out)


def render_preview(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                   context: Optional[ContextOptions] = None, input_format: Optional[str] = None,
                   pixels: bool = True) -> Previewed:
    """``source``'s material on a lit, cut-away sphere over a checker
    (matc.run.preview.PreviewSettings ``settings``): written to ``out`` (.png,
    .exr or .gif) when given; the linear pixels in ``Previewed.pixels``
    either way, unless ``pixels`` is False and there is an ``out``: then none
    are kept, and the file is encoded band by band as it is rendered (memory
    a band's for a still, a frame of 8-bit pixels for an animation)."""
    from matc.run.preview import PreviewSettings, image_kind, preview_to_file, render
    settings = settings or PreviewSettings()
    options = context or ContextOptions()
    got = Previewed()
    try:
        guard_run([out], [source], options)
        scene = resolve_scene(options)
        settings.check()
        if out is not None:
            image_kind(out)
        compiled = compile_source(source, scene, options, input_format, got.diagnostics,
                                  [material] if material else None)
        if compiled is None:
            return got
        mat = choose_material(compiled.materials, source, "preview")
        got.material = mat.name
        shipped = source_bitmaps(source, input_format, [mat])
        guard_run([out], [source], options, [*compiled.imports, *shipped_files(shipped)])
        ctx = make_context(scene, options, shipped)
        got.pixels = preview_to_file(mat, out, settings, ctx, keep_pixels=pixels) if out is not None else \
            render(mat, settings, ctx)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


@dataclass
class Sheeted(Outcome):
    diagnostics: list = field(default_factory=list)
    materials: list = field(default_factory=list)     # the names of the tiles, in reading order


def sheet_sources(sources: Sequence) -> list:
    """``sources`` with each directory replaced by its .mat files, sorted by name."""
    from pathlib import Path
    got = []
    for src in sources:
        if isinstance(src, str) and src != "-" and Path(src).is_dir():
            got += sorted(str(p) for p in Path(src).glob("*.mat"))
        else:
            got.append(src)
    return got


def render_sheet(sources, out: str, *, settings=None, context: Optional[ContextOptions] = None,
                 input_format: Optional[str] = None, columns: Optional[int] = None) -> Sheeted:
    """A contact sheet (``out``, a .png) of every material of ``sources`` (files
    or directories of .mat files): one preview tile each, labelled with its
    name.  Nothing is written when any material has errors or cannot render."""
    from matc.run.preview import PreviewSettings, image_kind, render_sheet as draw_sheet
    settings = settings or PreviewSettings()
    options = context or ContextOptions()
    got = Sheeted()
    try:
        files = sheet_sources(list(sources) if isinstance(sources, (list, tuple)) else [sources])
        guard_run([out], files, options)
        scene = resolve_scene(options)
        settings.check()
        image_kind(out)
        mats, shipped, read = [], {}, []
        for f in files:
            compiled = compile_source(f, scene, options, input_format, got.diagnostics)
            if compiled is not None:
                mats += compiled.materials
                shipped = {**source_bitmaps(f, input_format, compiled.materials), **shipped}
                read += compiled.imports
        if not got.ok:
            return got
        guard_run([out], files, options, [*read, *shipped_files(shipped)])
        got.materials = [m.name for m in mats]
        draw_sheet(mats, out, settings, make_context(scene, options, shipped), columns)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


def bench(source, *, material: Optional[str] = None, context: Optional[ContextOptions] = None,
          input_format: Optional[str] = None, progress: Optional[Callable[[str, str], None]] = None,
          **grid) -> Benched:
    """Bake ``source``'s material over a grid of settings and compare each
    bake with a float64, 64-sample reference: ``grid`` holds the keywords of
    matc.run.benchmark.run_bench (label, side, sizes, samples, precisions,
    repeat, memory; None keeps its default).  The grid takes both paths of
    the alternatives the output reads, unless ``context.alternative`` (or the
    scene) chooses one, as it does for a bake.  ``progress(material, text)``
    is told what runs next."""
    options = context or ContextOptions()
    grid = {k: v for k, v in grid.items() if v is not None}
    got = Benched()
    try:
        scene = resolve_scene(options)
        compiled = compile_source(source, scene, options, input_format, got.diagnostics,
                                  [material] if material else None)
        if compiled is None:
            return got
        mat = choose_material(compiled.materials, source, "bench")
        got.material = mat.name
        ctx = make_context(scene, options, source_bitmaps(source, input_format, [mat]))
        from matc.run.benchmark import run_bench
        from matc.engines.evaluate import check_context
        missing = check_context(mat, grid.get("label", "color"), grid.get("side", "front"), ctx)
        if missing:
            got.diagnostics.extend(missing)
            return got
        if options.alternative:
            grid.setdefault("alternatives", (options.alternative,))
        told = (lambda text: progress(mat.name, text)) if progress else None
        got.bench = run_bench(mat, ctx, progress=told, **grid)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got
