"""matc preview: a material on a lit, cut-away sphere over a checker, as a PNG.

Also the context options and material loading that ``matc bench`` shares:
the same spellings as ``matc bake`` (see matc-bake(1)).
"""
from __future__ import annotations

import math

import click

from ..limits import MAX_PREVIEW_SIZE, MAX_SAMPLES

from .common import (INPUT_KINDS, build_context, color_option, environment_file, guard_outputs, input_kind,
                     option_files, show, trouble, vml_bitmaps)


class FiniteFloat(click.ParamType):
    """A float that is a number of the scene (a time): NaN and infinities are
    usage errors, not values."""
    name = "float"

    def convert(self, value, param, ctx):
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return x


FINITE = FiniteFloat()


def context_options(f):
    """--scene, --layer, --bitmap, --light, --environment, --time (as for bake)."""
    opts = [
        click.option("--scene", type=click.Path(dir_okay=False), help="A scene file (JSON): see matc-bake(1)."),
        click.option("--layer", "layers", multiple=True, metavar="NAME=SOURCE",
                     help="A geometry layer: SOURCE is u, v, x, y, z, position, normal, a number, r,g,b, "
                          "or none (repeatable)."),
        click.option("--bitmap", "bitmaps", multiple=True, metavar="NODE=FILE",
                     help="The image a bitmap node reads (any format OpenImageIO reads; repeatable)."),
        click.option("--light", "lights", multiple=True, metavar="SPEC",
                     help="directional:X,Y,Z[:R,G,B], point:X,Y,Z[:R,G,B] or none; replaces the default "
                          "lights (repeatable)."),
        click.option("--environment", metavar="SPEC",
                     help="uniform:R,G,B, sky:R,G,B:R,G,B (zenith:ground) or image:FILE."),
        click.option("--time", "time_", type=FINITE, help="The value of animation fragments (default 0)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def load_material(file, material, input_format, scene, color, verb):
    """Compile FILE and pick one material; shows diagnostics; exits 1/2 on errors."""
    from ..compiler import compile_paths
    from ..diagnostics import MatcError, diag
    res = compile_paths([file], kind=input_kind(input_format), materials=[material] if material else None,
                        scene=scene)
    show(res.diagnostics, color)
    if res.program is None:
        raise SystemExit(2 if trouble(res.diagnostics) else 1)
    mats = res.program.materials
    if not mats:
        raise MatcError([diag("E901", f"{file} has no material to {verb}")])
    if len(mats) > 1:
        raise MatcError([diag("E901", f"{file} has {len(mats)} materials ({', '.join(m.name for m in mats)}); "
                                      f"choose one with --material")])
    return mats[0]


def exit_for(diags) -> int:
    """1 when the material (or what it reads) is at fault, 2 for usage and I/O trouble."""
    return 2 if any(d.code in ("E900", "E901", "E702", "E703") for d in diags) else 1


@click.command("preview")
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False),
              help="The image to write: .png (8-bit sRGB) or .exr (linear half).")
@click.option("-m", "--material", help="Which material of FILE (needed when it has several).")
@click.option("--output", "label", default="color", show_default=True, help="Output label to show.")
@click.option("--size", type=click.IntRange(1, MAX_PREVIEW_SIZE), default=256, show_default=True,
              help="Width and height in pixels.")
@click.option("--samples", type=click.IntRange(1, MAX_SAMPLES), default=4, show_default=True,
              help="Samples per pixel, a square (1, 4, 9, 16...): a stratified grid, box-filtered.")
@click.option("--precision", type=click.Choice(["float32", "float64"]), default="float32", show_default=True)
@click.option("--cutaway", type=click.Choice(["auto", "always", "never"]), default="auto", show_default=True,
              help="Cut the sphere open to show the back side: auto does when the output has both sides.")
@click.option("--alternative", type=click.Choice(["a", "b"]), help="Which path every alternative takes (default a).")
@context_options
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True)
@color_option
def command(file, out, material, label, size, samples, precision, cutaway, alternative, scene, layers, bitmaps,
            lights, environment, time_, input_format, color):
    """Render FILE's material on a sphere to an image: lit, cut open where the
    material has a back side, over a checker that transparency sees through.

    Exit status: 0 written, 1 the material has errors or reads what the
    context lacks, 2 usage or I/O trouble.  No partial file is left behind.
    """
    from ..diagnostics import MatcError
    try:
        guard_outputs([out], [file, scene, *option_files(bitmaps), environment_file(environment)])
        from ..scene import load_scene
        sc = load_scene(scene) if scene else None
        from ..preview import PreviewSettings, image_kind, preview_to_file
        settings = PreviewSettings(size=size, samples=samples, output=label, precision=precision,
                                   cutaway=cutaway)
        settings.check()
        image_kind(out)
        mat = load_material(file, material, input_format, sc, color, "preview")
        ctx = build_context(sc, layers, bitmaps, lights, environment, time_, alternative,
                            base_bitmaps=vml_bitmaps(file, input_format))
        preview_to_file(mat, out, settings, ctx)
    except MatcError as e:
        show(list(e.diagnostics), color)
        raise SystemExit(exit_for(e.diagnostics))
