"""What every run starts from, written once: the options over the scene, the
compiled source, its material, the bitmaps it ships, the bake context, and
the guard over every file it will write.

``matc bake``, ``bake --map``, ``matc preview`` (and ``--sheet``), ``matc
bench``, ``matc build`` and the library calls all come through here, so an
option means the same in each: ``--alternative`` overrides the scene file's
choice before the compile prunes by it (resolve_scene) and in the context
(make_context), ``--approx-error`` reaches every compile (compile_source),
and the outputs are refused against the same inputs (guard_run).
"""
from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

from matc.compiler import compile_paths
from matc.diagnostics import MatcError, diag
from matc.system.atomic import guard_outputs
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


def shown(source) -> str:
    return source.name if isinstance(source, Source) else str(source)


def resolve_scene(options: ContextOptions):
    """The scene file ``options`` name, with ``--alternative`` over its own
    choice (the compile prunes each material to the scene's paths, so the
    override must be there too); None without a scene."""
    if not options.scene:
        return None
    from matc.readers.scene import load_scene       # here: a bake without --scene never loads the reader
    scene = load_scene(options.scene)
    if options.alternative:
        scene = dataclasses.replace(scene, alternative=options.alternative, alternatives={})
    return scene


@dataclass
class Compiled:
    """A source compiled for a run: its materials (after the scene's pruning)
    and the real paths of the files its imports read."""
    materials: list
    imports: tuple


def compile_source(source, scene, options: ContextOptions, input_format: Optional[str], diags: list,
                   materials: Optional[Sequence[str]] = None) -> Optional[Compiled]:
    """Compile ``source`` as every run does (the scene, ``options.approx_error``
    over the configured one); its diagnostics go into ``diags``; None when it
    has errors."""
    res = compile_paths([source], kind=input_format, materials=list(materials) if materials else None, scene=scene,
                        approx_error=options.approx_error)
    diags.extend(res.diagnostics)
    if res.program is None:
        return None
    return Compiled(list(res.program.materials), tuple(res.imports))


def no_material(source, verb: str) -> MatcError:
    from matc.display import display
    return MatcError([diag("E901", f"{display(shown(source))} has no material to {verb}")])


def choose_material(materials: list, source, verb: str):
    """The one material of a single-material run; E901 when there is none, or
    several (the compile already kept only ``--material``'s)."""
    if not materials:
        raise no_material(source, verb)
    if len(materials) > 1:
        raise MatcError([diag("E901", f"{shown(source)} has {len(materials)} materials "
                                      f"({', '.join(m.name for m in materials)}); choose one with --material")])
    return materials[0]


def make_context(scene, options: ContextOptions, base_bitmaps=None, *, normal: Optional[str] = None,
                 view: Optional[str] = None):
    """The bake context of a run: the scene's (or the default), with each
    option over it once (MatcError E901 on bad specs).  ``base_bitmaps`` (what
    the source ships: bitmaps/ files, a VML input's own nodes) sit under the
    scene's and the options'; ``normal`` and ``view`` are the bake plane's
    X,Y,Z specs (--normal, --view)."""
    from matc.ir import context as ctxmod
    ctx = scene.context() if scene else ctxmod.BakeContext()
    ch: dict = {}
    if options.layers:
        ch["layers"] = _layers(ctx.layers, options.layers)
    if options.bitmaps or base_bitmaps:
        ch["bitmaps"] = {**(base_bitmaps or {}), **ctx.bitmaps,
                         **dict(ctxmod.parse_bitmap(b) for b in options.bitmaps)}
    if options.lights:
        ch["lights"] = tuple(light for light in map(ctxmod.parse_light, options.lights) if light is not None)
    if options.environment:
        ch["environment"] = ctxmod.parse_environment(options.environment)
    if options.alternative:
        ch["alternative"] = options.alternative
        ch["alternatives"] = {}
    if options.time is not None:
        ch["time"] = options.time
    if normal:
        ch["normal"] = ctxmod.normalize(ctxmod.parse_numbers(normal, 3, "--normal"), "normal")
    if view:
        ch["view"] = ctxmod.normalize(ctxmod.parse_numbers(view, 3, "--view"), "view direction")
    return ctx.replace(**ch)


def _layers(base, specs: Sequence[str]) -> dict:
    from matc.ir.context import parse_layer
    new = dict(base)
    for spec in specs:
        name, src = parse_layer(spec)
        if src is None:
            new.pop(name, None)
        else:
            new[name] = src
    return new


# --------------------------------------------------------------------------- bitmaps a source ships


def vml_bitmaps(source, input_format: Optional[str]) -> dict:
    """The bitmap nodes of a VML input, as images the evaluator reads (the same
    pixels `matc import` writes out as EXR)."""
    if source == "-" or input_format not in (None, "vml"):
        return {}
    try:
        data = read_source(source)
    except ReadError:           # reported when the materials are read
        return {}
    name = shown(source)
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


def shipped_files(bitmaps: dict) -> tuple:
    """The files among ``bitmaps`` (a VML input's nodes are in memory), sorted."""
    return tuple(sorted(p for p in bitmaps.values() if isinstance(p, str)))


def sha256(source) -> Optional[str]:
    if source == "-":
        return None
    try:
        return hashlib.sha256(read_source(source)).hexdigest()
    except ReadError:
        return None


# --------------------------------------------------------------------------- the output guard


def guard_run(outputs: Iterable[Optional[str]], sources: Iterable, options: ContextOptions,
              also_read: Iterable = ()) -> None:
    """E900, before any pixel, for an output of the run that is one of its
    inputs or another of its outputs: every output together, against the
    sources, the files the options name, and ``also_read`` (the imports and
    shipped bitmaps, once the compile has found them).  Called with the same
    outputs before the compile and after it."""
    outs = [o for o in outputs if o is not None]
    if outs:
        guard_outputs(outs, [*(source_path(s) for s in sources), *options.files(), *also_read])
