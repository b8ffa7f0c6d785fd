"""Bake, preview and bench runs, from a source to pixels or a file: the one
code path behind ``matc bake``, ``matc preview``, ``matc bench`` and their
library calls (matc.api).

A run compiles its source, picks one material, builds the bake context that
the options describe on top of the scene file's, checks that the material
reads nothing the context lacks, and only then bakes.  Nothing here prints
or exits: every problem is a diagnostic in the result (see
matc.diagnostics.exit_status for what it makes the exit status).
"""
from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

from matc.system.atomic import guard_outputs
from matc.compiler import compile_paths
from matc.diagnostics import MatcError, Outcome, diag
from matc.system.inputs import ReadError, Source, read_source, sniff, source_path


@dataclass(frozen=True)
class ContextOptions:
    """The bake context as the command line spells it (matc-bake(1)): a scene
    file and spec strings over it.  Later specs win; none given keeps the
    scene's (or the default) context."""
    scene: Optional[str] = None                 # a scene file (JSON)
    layers: Sequence[str] = ()                  # NAME=SOURCE
    bitmaps: Sequence[str] = ()                 # NODE=FILE
    lights: Sequence[str] = ()                  # directional:X,Y,Z[:R,G,B], point:..., none
    environment: Optional[str] = None           # uniform:R,G,B, sky:..., image:FILE
    time: Optional[float] = None                # the value of animation fragments
    alternative: Optional[str] = None           # "a" or "b" for every alternative
    approx_error: Optional[float] = None        # target error of built-ins lowered to ramps (None: configured)

    def files(self) -> list:
        """Every file these options read (to refuse one as an output)."""
        return [self.scene, *(spec.partition("=")[2] for spec in self.bitmaps if "=" in spec),
                self.environment[len("image:"):] if self.environment and self.environment.startswith("image:")
                else None]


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


# --------------------------------------------------------------------------- one material and its context


def _shown(source) -> str:
    return source.name if isinstance(source, Source) else str(source)


def _scene(options: ContextOptions):
    if not options.scene:
        return None
    from matc.readers.scene import load_scene       # here: a bake without --scene never loads the reader
    return load_scene(options.scene)


def load_material(source, material: Optional[str], input_format: Optional[str], scene, verb: str, diags: list,
                  imports: Optional[list] = None, approx_error: Optional[float] = None):
    """Compile ``source`` and pick its one material (or ``material``); the
    compile's diagnostics go into ``diags`` (and the files its imports read
    into ``imports``); None when the source has errors.
    MatcError E901 when there is no material, or several and none chosen."""
    res = compile_paths([source], kind=input_format, materials=[material] if material else None, scene=scene,
                        approx_error=approx_error)
    diags.extend(res.diagnostics)
    if imports is not None:
        imports.extend(res.imports)
    if res.program is None:
        return None
    mats = res.program.materials
    if not mats:
        raise MatcError([diag("E901", f"{_shown(source)} has no material to {verb}")])
    if len(mats) > 1:
        raise MatcError([diag("E901", f"{_shown(source)} has {len(mats)} materials "
                                      f"({', '.join(m.name for m in mats)}); choose one with --material")])
    return mats[0]


def build_context(scene, options: ContextOptions, alternative: Optional[str] = None, base_bitmaps=None):
    """The bake context ``options`` describe, on top of the scene's (MatcError
    E901 on bad specs).  ``base_bitmaps`` (a VML input's own bitmap nodes) sit
    under the scene's and the options'."""
    from matc.ir import context as ctxmod
    ctx = scene.context() if scene else ctxmod.BakeContext()
    ch: dict = {}
    if options.layers:
        new = dict(ctx.layers)
        for spec in options.layers:
            name, src = ctxmod.parse_layer(spec)
            if src is None:
                new.pop(name, None)
            else:
                new[name] = src
        ch["layers"] = new
    if options.bitmaps or base_bitmaps:
        ch["bitmaps"] = {**(base_bitmaps or {}), **ctx.bitmaps,
                         **dict(ctxmod.parse_bitmap(b) for b in options.bitmaps)}
    if options.lights:
        ch["lights"] = tuple(light for light in map(ctxmod.parse_light, options.lights) if light is not None)
    if options.environment:
        ch["environment"] = ctxmod.parse_environment(options.environment)
    if alternative:
        ch["alternative"] = alternative
        ch["alternatives"] = {}
    if options.time is not None:
        ch["time"] = options.time
    return ctx.replace(**ch)


def plane_context(scene, options: ContextOptions, base_bitmaps, normal: Optional[str], view: Optional[str]):
    """build_context, with the bake plane's ``normal`` and ``view`` X,Y,Z specs
    (the bake's --normal and --view) over it."""
    from matc.ir import context as ctxmod
    ctx = build_context(scene, options, options.alternative, base_bitmaps=base_bitmaps)
    ch: dict = {}
    if normal:
        ch["normal"] = ctxmod.normalize(ctxmod.parse_numbers(normal, 3, "--normal"), "normal")
    if view:
        ch["view"] = ctxmod.normalize(ctxmod.parse_numbers(view, 3, "--view"), "view direction")
    return ctx.replace(**ch)


def vml_bitmaps(source, input_format: Optional[str]) -> dict:
    """The bitmap nodes of a VML input, as images the evaluator reads (the same
    pixels `matc import` writes out as EXR)."""
    if source == "-" or input_format not in (None, "vml"):
        return {}
    try:
        data = read_source(source)
    except ReadError:           # reported when the materials are read
        return {}
    name = _shown(source)
    if input_format is None and sniff(name, data) != "vml":
        return {}
    from matc.imageio.read import Image
    from matc.readers.vml import load_vml_scene
    out = {}
    for node, bm in sorted(load_vml_scene(data, name).bitmaps.items()):
        try:
            px, channels = bm.image(0)
        except (ValueError, IndexError, KeyError):   # an empty or ragged bitmap: reported by the reader
            continue
        if px.size == 0:        # <dimensions>0 0 0</dimensions>: no texel to read; E700 says it is missing
            continue
        out[node] = Image(f"{name}#n{node}", px, tuple(channels))
    return out


def source_bitmaps(source, input_format: Optional[str], materials) -> dict:
    """The bitmaps that come with ``source`` for ``materials``: a VML input's
    own bitmap nodes, over the files in the ``bitmaps/`` folder beside the
    source (matc.run.default_bitmaps); a scene and ``--bitmap`` sit above
    both."""
    from matc.run.default_bitmaps import bitmap_nodes, default_bitmaps
    return {**default_bitmaps(source, bitmap_nodes(materials)), **vml_bitmaps(source, input_format)}


def _sha256(source) -> Optional[str]:
    if source == "-":
        return None
    try:
        return hashlib.sha256(read_source(source)).hexdigest()
    except ReadError:
        return None


def _guard(out: Optional[str], source, options: ContextOptions) -> None:
    """E900 before any work for an output that is one of the run's inputs."""
    if out is not None:
        guard_outputs([out], [source_path(source), *options.files()])


# --------------------------------------------------------------------------- the runs


@dataclass(frozen=True)
class BakeJob:
    """A bake ready to run: everything matc.engines.bands needs (picklable, so a
    cluster's workers can take it)."""
    material: object                    # matc.ir.fragments.Material
    settings: object                    # matc.engines.bands.BakeSettings
    context: object                     # matc.ir.context.BakeContext
    source_sha256: Optional[str]


def tile_context(material, settings, context, diags: list):
    """``context`` with the bake plane wrapped for ``material``'s output side:
    its noise made periodic (matc.passes.tiling); W720 for what cannot tile and
    W721 for what was adjusted go into ``diags``."""
    from matc.passes.tiling import analyse_tiling
    from matc.engines.evaluate import output_root
    found = analyse_tiling(material, output_root(material, settings.output, settings.side), settings.side,
                           context)
    diags.extend(found.diagnostics)
    return context.replace(noise_tiling=found.noise)


def prepare_bake(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                 context: Optional[ContextOptions] = None, normal: Optional[str] = None,
                 view: Optional[str] = None, input_format: Optional[str] = None) -> tuple[Baked, Optional[BakeJob]]:
    """Everything of :func:`bake_texture` before the pixels: compile, choose the
    material, build and check the context.  The job is None when the result's
    diagnostics say why it cannot bake."""
    from matc.engines.bands import BakeSettings
    settings = settings or BakeSettings()
    options = context or ContextOptions()
    got = Baked()
    try:
        _guard(out, source, options)
        sc = _scene(options)
        if sc is not None and options.alternative:
            # the options override the scene, also for the paths compile takes
            sc = dataclasses.replace(sc, alternative=options.alternative, alternatives={})
        imported: list = []
        mat = load_material(source, material, input_format, sc, "bake", got.diagnostics, imported,
                            options.approx_error)
        got.imports = tuple(imported)
        if mat is None:
            return got, None
        got.material = mat.name
        shipped = source_bitmaps(source, input_format, [mat])
        got.shipped_bitmaps = tuple(sorted(p for p in shipped.values() if isinstance(p, str)))
        if out is not None:
            guard_outputs([out], list(got.shipped_bitmaps))
        ctx = plane_context(sc, options, shipped, normal, view)

        from matc.engines.bands import check_settings, encoding_of
        from matc.imageio.files import file_kind
        from matc.engines.evaluate import check_context
        from matc.run.sampling import AUTO
        auto = settings.samples == AUTO
        check_settings(dataclasses.replace(settings, samples=1) if auto else settings)
        kind = file_kind(out) if out is not None else None
        if kind is not None:
            encoding_of(settings, kind)             # a format/option combination that makes no sense
        missing = check_context(mat, settings.output, settings.side, ctx)
        if missing:
            got.diagnostics.extend(missing)
            return got, None
        if settings.tileable:
            ctx = tile_context(mat, settings, ctx, got.diagnostics)
        if auto:
            settings = choose_samples(mat, settings, ctx, kind)
            got.sampling = settings.sampling
        return got, BakeJob(mat, settings, ctx, _sha256(source) if out is not None else None)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got, None


def choose_samples(material, settings, context, kind: Optional[str]):
    """``settings`` with samples chosen by measurement for a file of ``kind``
    (matc.run.sampling; None: a bake to memory)."""
    from matc.run import sampling
    enc = sampling.encoding_for(kind, settings.bits, role=settings.role, pixel_type=settings.format)
    choice = sampling.choose_samples(material, settings, context, enc)
    return dataclasses.replace(settings, samples=choice.samples, sampling=choice)


def bake_texture(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                 context: Optional[ContextOptions] = None, normal: Optional[str] = None,
                 view: Optional[str] = None, input_format: Optional[str] = None,
                 progress: Optional[Callable[[str, int, int], None]] = None, follow_links: bool = True) -> Baked:
    """Bake ``source``'s material (matc.engines.bands.BakeSettings ``settings``) over the
    bake plane: to ``out`` (.exr, .png, .tif or .tx, atomically) or, when ``out`` is None,
    to ``Baked.pixels``.  ``normal`` and ``view`` are X,Y,Z specs of the
    plane's normal and the direction to the viewer.  ``progress(material,
    rows_done, rows_total)`` is called after each band of a file bake.
    ``follow_links`` False: ``out`` is a name made of a pattern (matc build),
    and a symlink there is replaced rather than written through."""
    got, job = prepare_bake(source, out, settings=settings, material=material, context=context, normal=normal,
                            view=view, input_format=input_format)
    if job is None:
        return got
    from matc.engines.bands import bake_array, bake_to_file
    try:
        if out is None:
            got.pixels = bake_array(job.material, job.settings, job.context)
        else:
            rows = (lambda done, total: progress(got.material, done, total)) if progress else None
            got.result = bake_to_file(job.material, job.settings, out, job.context,
                                      source_sha256=job.source_sha256, progress=rows, follow_links=follow_links)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


def render_preview(source, out: Optional[str] = None, *, settings=None, material: Optional[str] = None,
                   context: Optional[ContextOptions] = None, input_format: Optional[str] = None) -> Previewed:
    """``source``'s material on a lit, cut-away sphere over a checker
    (matc.run.preview.PreviewSettings ``settings``): written to ``out`` (.png or
    .exr) when given; the linear pixels in ``Previewed.pixels`` either way."""
    from matc.run.preview import PreviewSettings, image_kind, preview_to_file, render
    settings = settings or PreviewSettings()
    options = context or ContextOptions()
    got = Previewed()
    try:
        _guard(out, source, options)
        sc = _scene(options)
        settings.check()
        if out is not None:
            image_kind(out)
        mat = load_material(source, material, input_format, sc, "preview", got.diagnostics)
        if mat is None:
            return got
        got.material = mat.name
        ctx = build_context(sc, options, options.alternative, base_bitmaps=source_bitmaps(source, input_format, [mat]))
        got.pixels = preview_to_file(mat, out, settings, ctx) if out is not None else render(mat, settings, ctx)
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
        guard_outputs([out], [*(source_path(f) for f in files), *options.files()])
        sc = _scene(options)
        settings.check()
        image_kind(out)
        mats, shipped = [], {}
        for f in files:
            res = compile_paths([f], kind=input_format, scene=sc)
            got.diagnostics.extend(res.diagnostics)
            if res.program is not None:
                mats += res.program.materials
                shipped = {**source_bitmaps(f, input_format, res.program.materials), **shipped}
        if not got.ok:
            return got
        ctx = build_context(sc, options, options.alternative, base_bitmaps=shipped)
        got.materials = [m.name for m in mats]
        draw_sheet(mats, out, settings, ctx, columns)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


def bench(source, *, material: Optional[str] = None, context: Optional[ContextOptions] = None,
          input_format: Optional[str] = None, progress: Optional[Callable[[str, str], None]] = None,
          **grid) -> Benched:
    """Bake ``source``'s material over a grid of settings and compare each
    bake with a float64, 64-sample reference: ``grid`` holds the keywords of
    matc.run.benchmark.run_bench (output, side, sizes, samples, precisions,
    repeat, memory; None keeps its default).  The grid chooses the paths of
    alternatives, so ``context.alternative`` is not used.  ``progress(material,
    text)`` is told what runs next."""
    options = context or ContextOptions()
    grid = {k: v for k, v in grid.items() if v is not None}
    got = Benched()
    try:
        sc = _scene(options)
        mat = load_material(source, material, input_format, sc, "bench", got.diagnostics)
        if mat is None:
            return got
        got.material = mat.name
        ctx = build_context(sc, options, base_bitmaps=source_bitmaps(source, input_format, [mat]))
        from matc.run.benchmark import run_bench
        from matc.engines.evaluate import check_context
        missing = check_context(mat, grid.get("output", "color"), grid.get("side", "front"), ctx)
        if missing:
            got.diagnostics.extend(missing)
            return got
        told = (lambda text: progress(mat.name, text)) if progress else None
        got.bench = run_bench(mat, ctx, progress=told, **grid)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got
