"""matc bake: a material's output baked to an EXR, PNG or TIFF texture, or a
texture set (--map) of one or more materials."""
from __future__ import annotations

import json
import sys

import click

from matc import api, run
from matc.diagnostics import Severity
from matc.display import display
from matc.limits import MAX_SAMPLES
from matc.run.presets import PRESETS
from matc.commands.common import show
from matc.commands.options import (FINITE, INPUT_KINDS, SAMPLES, SIZE, LABEL_RENAMES, Renamed, RenamedOptions,
                                   approx_error_option, color_option, context_options, input_kind)


class _Progress:
    """A one-line bar on a terminal's stderr; nothing anywhere else."""

    def __init__(self, enabled: bool, size: str):
        self.enabled, self.size, self.last = enabled, size, -1

    def __call__(self, material: str, done: int, total: int):
        if not self.enabled:
            return
        self.label = f"baking {material} {self.size}"
        pct = 100 * done // max(1, total)
        if pct == self.last:
            return
        self.last = pct
        n = pct * 30 // 100
        sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {pct:3d}%")
        sys.stderr.flush()

    def end(self):
        if self.enabled and self.last >= 0:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


@click.command("bake", cls=RenamedOptions,
               renamed=LABEL_RENAMES + (Renamed("--format", "--pixel-type", why="--format is a report's format",
                                                only_values=("half", "float")),))
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-o", "--output", "out", required=True, type=click.Path(dir_okay=False),
              help="The texture to write: .exr (half/float), .png (8/16-bit), .tif/.tiff (8/16-bit or float), "
                   ".tx (a tiled, mip-mapped texture) or .ktx2 (Basis Universal UASTC with its mip chain, for "
                   "GPUs; needs matc[ktx] or node with npm's @loaders.gl/textures); with --map a pattern of {material} and {map} "
                   "(out/{material}_{map}.png).")
@click.option("-m", "--material", "materials", multiple=True,
              help="Which material of FILE (needed when it has several; with --map repeatable, and every "
                   "material when none is given and -o has {material}).")
@click.option("--label", "label", default="color", show_default=True,
              help="Output label to bake: color, displacement (a one-channel height), another label, or any map "
                   "of a texture set (albedo, roughness...; a single bake is a set of one map).")
@click.option("--map", "maps", multiple=True, metavar="MAP",
              help="A map of the texture set to write (repeatable): color, albedo, normal, height, "
                   "reflection, base_color, metallic, roughness, specular, transmission, ior, opacity, the packed "
                   "orm, hdrp_mask, urp_metallic or base_color_opacity, or an output label; all from one evaluation "
                   "(matc-bake(1), TEXTURE SETS).")
@click.option("--preset", type=click.Choice(list(PRESETS)),
              help="The maps an engine's material takes, its packed mask among them, in its normal convention "
                   "and with its file names in {map}; implies --map (matc-bake(1), PRESETS).")
@click.option("--normal-strength", type=FINITE, default=1.0, show_default=True,
              help="Scale of the slope in a normal map (1: the displacement in units of the plane).")
@click.option("--normal-convention", type=click.Choice(["opengl", "directx"]), default="opengl",
              show_default=True, help="opengl: +Y up (Blender, Unity, Godot, glTF); directx: -Y (Unreal).")
@click.option("--height-range", type=click.Choice(["normalized", "absolute"]), default="normalized",
              show_default=True, help="A height map normalised to [0, 1] (its range in the metadata) or "
                                      "the displacement's own values.")
@click.option("--side", type=click.Choice(["front", "back"]), default="front", show_default=True)
@click.option("--size", type=SIZE, default="1024", show_default=True, help="W or WxH pixels.")
@click.option("--samples", type=SAMPLES, default="auto", show_default=True,
              help=f"Samples per pixel: a square (1, 4, 9, 16... up to {MAX_SAMPLES}), a stratified grid, "
                   "box-filtered; auto: the fewest whose error, measured against 256 on 1,024 probe pixels, is below "
                   "half a step of the output's encoding.")
@click.option("--precision", type=click.Choice(["float32", "float64"]), default="float32", show_default=True,
              help="float32: fast path; float64: the reference path.")
@click.option("--pixel-type", "fmt", type=click.Choice(["half", "float"]),
              help="Float pixels: .exr and .tx half (the default) or float; .tif float.")
@click.option("--bits", type=click.Choice(["8", "16"]),
              help="Integer pixels: .png 8 (the default) or 16; .tif 8 or 16 (the default).")
@click.option("--compression", type=click.Choice(["zip", "piz", "dwaa", "none"]),
              help="Lossless zip (the default), piz or none; dwaa is lossy.  .exr takes all four, .tif and .tx "
                   "zip or none, .png none of them.")
@click.option("--mipmap", is_flag=True,
              help="A tiled, mip-mapped .exr, as engines and renderers stream (.tx always is; a .ktx2 holds "
                   "its levels either way); written in bands like any other file, at any size.")
@click.option("--engine", default="auto", show_default=True, help=run.engine_help())
@context_options
@click.option("--normal", metavar="X,Y,Z", help="The plane's normal (default 0,0,1).")
@click.option("--view", metavar="X,Y,Z", help="Direction from the plane to the viewer (default 0,0,1).")
@click.option("--alternative", type=click.Choice(["a", "b"]), help="Which path every alternative takes (default a).")
@click.option("--tileable", is_flag=True,
              help="Opposite edges meet: noise over u and v becomes periodic (W720 names what cannot tile).")
@click.option("--shrink-constant", is_flag=True, help="Write a bake whose pixels are all equal as 1x1.")
@click.option("--gltf", "gltf", type=click.Path(dir_okay=False), metavar="FILE.gltf|FILE.glb",
              help="Also write a glTF 2.0 asset: a quad carrying the set (albedo or base_color, normal; orm, "
                   "transmission, specular where it reflects or transmits) as its material; implies --map "
                   "(matc-bake(1), PACKAGES).")
@click.option("--mtlx", "mtlx", type=click.Path(dir_okay=False), metavar="FILE.mtlx",
              help="Also write a MaterialX document: image nodes (albedo or base_color, normal, height; "
                   "metallic, roughness, specular, transmission where it reflects or transmits) feeding a "
                   "standard_surface; implies --map.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no notes.")
@click.option("-f", "--format", "report", type=click.Choice(["text", "json"]), default="text", show_default=True,
              help="json: what was written (each map's file, role, size, metadata) on standard output.")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True)
@approx_error_option
@color_option
def command(file, out, materials, label, maps, normal_strength, normal_convention, height_range, side, size,
            samples, precision, fmt, bits, compression, mipmap, engine, scene, layers, bitmaps, lights, environment,
            normal, view, alternative, time_, tileable, shrink_constant, gltf, mtlx, quiet, report, input_format,
            color, preset=None, approx_error=None):
    """Bake FILE's material to a texture: its OUTPUT on the bake plane (the unit
    square, u right, v up, viewed head-on), lit by the bake context; or, with
    --map, a texture set of maps from one evaluation.

    Exit status: 0 baked, 1 the material has errors or reads what the context
    lacks, 2 usage or I/O trouble.  No partial file is ever left behind.
    """
    width, height = size
    label_given = click.get_current_context().get_parameter_source("label") != click.core.ParameterSource.DEFAULT
    # the option gives the kind; its messages name the option, as the user spelled it
    packages = [api.Package(kind, path, f"--{kind}") for kind, path in (("gltf", gltf), ("mtlx", mtlx))
                if path is not None]
    _refuse_mixed(maps or preset or (), packages, label_given, shrink_constant, materials)
    _refuse_convention(preset, normal_convention)
    settings = api.BakeSettings(label=label, side=side, width=width, height=height, samples=samples,
                            precision=precision, pixel_type=fmt, bits=int(bits) if bits else None,
                            compression=compression, mipmap=mipmap, engine=engine, shrink_constant=shrink_constant,
                            tileable=tileable)
    options = api.ContextOptions(scene=scene, layers=layers, bitmaps=bitmaps, lights=lights,
                                 environment=environment, time=time_, alternative=alternative,
                                 approx_error=approx_error)
    bar = _Progress(not quiet and sys.stderr.isatty(), f"{width}x{height}")
    try:
        if maps or packages or preset:
            mopts = api.MapOptions(normal_strength=normal_strength, normal_convention=normal_convention,
                                   height_range=height_range)
            res = api.bake_set(file, out, maps=maps, materials=materials or None, settings=settings,
                               map_options=mopts, context=options, normal=normal, view=view,
                               input_format=input_kind(input_format), progress=bar, packages=packages,
                               preset=preset)
        else:
            res = api.bake_texture(file, out, settings=settings, material=materials[0] if materials else None,
                                   context=options, normal=normal, view=view, input_format=input_kind(input_format),
                                   progress=bar)
    finally:
        bar.end()
    show(res.diagnostics, color, Severity.WARNING if quiet else Severity.NOTE)
    if maps or packages or preset:
        _report_sets(res, report, quiet)
    else:
        _report_one(res, settings, report, quiet)
    raise SystemExit(res.exit_status())


def _refuse_convention(preset, normal_convention: str) -> None:
    """A usage error for --normal-convention against the preset's own."""
    if preset is None or click.get_current_context().get_parameter_source("normal_convention") \
            == click.core.ParameterSource.DEFAULT:
        return
    wanted = PRESETS[preset].normal_convention
    if normal_convention != wanted:
        raise click.UsageError(f"--preset {preset} writes {wanted} normal maps; --normal-convention "
                               f"{normal_convention} contradicts it")


def _refuse_mixed(maps, packages: list, label_given: bool, shrink_constant: bool, materials) -> None:
    """A usage error for options of a single bake given with a set's, or the reverse."""
    if (maps or packages) and (label_given or shrink_constant):
        what = ("--preset bakes a texture set" if isinstance(maps, str) else "--map bakes a texture set" if maps
                else f"{packages[0].said} packages a texture set")
        raise click.UsageError(f"{what}; {'--label' if label_given else '--shrink-constant'}"
                               " is for a single output (bake a label as --map LABEL)")
    if not maps and not packages and len(materials) > 1:
        raise click.UsageError("several --material need --map (a texture set with {material} in -o)")


def _report_sets(res, report: str, quiet: bool) -> None:
    if not quiet and res.ok:
        for name, choice in res.sampling.items():
            click.echo(f"matc bake: {display(name)}: {choice.describe()}", err=True)
        for name, results in res.results.items():   # auto: the engine that could not bake it, as a single bake says
            note = next((r.note for r in results.values() if r.note), "")
            if note:
                click.echo(f"matc bake: {display(name)}: {note}", err=True)
    if report == "json" and res.ok:
        click.echo(_json([_set_json(ts) for ts in res.sets], res.engine))


def _report_one(res, settings, report: str, quiet: bool) -> None:
    """Notes on a single bake (its samples, its engine, a constant bake) and its JSON."""
    if res.sampling is not None and not quiet and res.result is not None:
        click.echo(f"matc bake: {res.sampling.describe()}", err=True)
    baked = res.result
    if baked is None:
        return
    if baked.note and not quiet:
        click.echo(f"matc bake: {baked.note}", err=True)
    if report == "json":
        from matc.run.image_kinds import map_role
        one = {"material": res.material, "maps": [{"map": settings.label, "path": baked.path,
                                                   "role": map_role(settings.label),
                                                   "width": baked.width, "height": baked.height,
                                                   "channels": list(baked.channels), "metadata": {}}]}
        click.echo(_json([one], baked.engine))
    if baked.constant is not None and not quiet:
        vals = ", ".join(f"{v:.9g}" for v in baked.constant)
        what = "written as 1x1" if (baked.width, baked.height) == (1, 1) and (settings.width, settings.height) != (1, 1) \
            else "--shrink-constant writes it as 1x1"
        click.echo(f"matc bake: the bake is constant ({vals}); {what}", err=True)


def _set_json(ts) -> dict:
    return {"material": ts.material,
            "maps": [{"map": m.map, "path": m.path, "role": m.role, "width": m.width, "height": m.height,
                      "channels": list(m.channels), "metadata": dict(m.metadata)} for m in ts.maps]}


def _json(sets: list, engine: str) -> str:
    """Format matc-bake-set, version 1 (matc-bake(1), JSON OUTPUT)."""
    from matc.display import json_safe
    return json_safe(json.dumps({"format": "matc-bake-set", "version": 1, "engine": engine, "sets": sets},
                                indent=2, allow_nan=False))
