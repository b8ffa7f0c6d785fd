"""matc preview: a material on a lit, cut-away sphere over a checker, as a PNG."""
from __future__ import annotations

import click

from matc import api
from matc.limits import MAX_PREVIEW_SIZE, MAX_SAMPLES
from matc.commands.common import show
from matc.commands.options import (INPUT_KINDS, LABEL_RENAMES, SIZE, RenamedOptions, color_option,
                                   context_options, input_kind)


@click.command("preview", cls=RenamedOptions, renamed=LABEL_RENAMES)
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-o", "--output", "out", required=True, type=click.Path(dir_okay=False),
              help="The image to write: .png (8-bit sRGB) or .exr (linear half).")
@click.option("-m", "--material", help="Which material of FILE (needed when it has several).")
@click.option("--label", "label", default="color", show_default=True, help="Output label to show.")
@click.option("--size", type=SIZE, default="256", show_default=True,
              help=f"W or WxH pixels (at most {MAX_PREVIEW_SIZE} a side); the sphere fits the shorter side.")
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
    from matc.runtime.preview import PreviewSettings
    settings = PreviewSettings(size=size[0], height=size[1], samples=samples, output=label, precision=precision, cutaway=cutaway)
    options = api.ContextOptions(scene=scene, layers=layers, bitmaps=bitmaps, lights=lights, environment=environment,
                             time=time_, alternative=alternative)
    res = api.render_preview(file, out, settings=settings, material=material, context=options,
                             input_format=input_kind(input_format))
    show(res.diagnostics, color)
    raise SystemExit(res.exit_status())
