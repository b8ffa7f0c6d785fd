"""matc preview: a material on a lit, cut-away sphere over a checker, as a
picture (PNG, animated GIF) or linear EXR; --sheet: a library's contact sheet."""
from __future__ import annotations

import math

import click

from matc import api
from matc.limits import MAX_PREVIEW_FRAMES, MAX_PREVIEW_SIZE, MAX_SAMPLES, MAX_SHEET_WIDTH
from matc.run import DEFAULT_CONFIG, DEFAULT_DISPLAY, DEFAULT_VIEW
from matc.commands.common import show
from matc.commands.options import (FINITE, INPUT_KINDS, LABEL_RENAMES, SIZE, RenamedOptions, color_option,
                                   approx_error_option, context_options, input_kind)



class Span(click.ParamType):
    """START:END, two finite times."""
    name = "START:END"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        a, colon, b = str(value).partition(":")
        try:
            start, end = float(a), float(b)
        except ValueError:
            self.fail(f"'{value}' is not START:END (two numbers, e.g. 0:2)", param, ctx)
        if not colon or not (math.isfinite(start) and math.isfinite(end)) or end <= start:
            self.fail(f"'{value}' is not a time range: give START:END with finite START < END", param, ctx)
        return start, end


@click.command("preview", cls=RenamedOptions, renamed=LABEL_RENAMES)
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False),
              help="The image to write: .png (8-bit, through the display transform), .gif (the same, "
                   "animated with --animate) or .exr (linear half).")
@click.option("--sheet", type=click.Path(dir_okay=False),
              help="Instead of -o: a contact sheet (.png) of every material of FILES (files or directories), "
                   "each tile labelled with its name.")
@click.option("--columns", type=click.IntRange(1, 256),
              help=f"Tiles across a --sheet (default: a square grid; at most the tiles, and {MAX_SHEET_WIDTH} "
                   "pixels across).")
@click.option("-m", "--material", help="Which material of FILE (needed when it has several).")
@click.option("--label", "label", default="color", show_default=True, help="Output label to show.")
@click.option("--size", type=SIZE, default="256", show_default=True,
              help=f"W or WxH pixels (at most {MAX_PREVIEW_SIZE} a side); the sphere fits the shorter side. "
                   "With --sheet, each tile's size.")
@click.option("--samples", type=click.IntRange(1, MAX_SAMPLES), default=4, show_default=True,
              help="Samples per pixel, a square (1, 4, 9, 16...): a stratified grid, box-filtered.")
@click.option("--precision", type=click.Choice(["float32", "float64"]), default="float32", show_default=True)
@click.option("--cutaway", type=click.Choice(["auto", "always", "never"]), default="auto", show_default=True,
              help="Cut the sphere open to show the back side: auto does when the output has both sides.")
@click.option("--alternative", type=click.Choice(["a", "b"]), help="Which path every alternative takes (default a).")
@click.option("--view", default=DEFAULT_VIEW, show_default=True,
              help="The OpenColorIO view of the display transform (Un-tone-mapped: the plain sRGB curve).")
@click.option("--display", "display_", default=DEFAULT_DISPLAY, show_default=True, help="The OpenColorIO display.")
@click.option("--ocio-config", default=DEFAULT_CONFIG, show_default=True,
              help="The OpenColorIO configuration: a built-in one (ocio://...) or a config file.")
@click.option("--exposure", type=FINITE, default=0.0, show_default=True,
              help="Stops of exposure applied to the linear light before the display transform.")
@click.option("--animate", type=Span(), help="An animated GIF over the times START:END (the end excluded).")
@click.option("--frames", type=click.IntRange(1, MAX_PREVIEW_FRAMES), default=24, show_default=True,
              help="Frames of --animate, played in real time.")
@context_options
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True)
@approx_error_option
@color_option
def command(files, out, sheet, columns, material, label, size, samples, precision, cutaway, alternative, view,
            display_, ocio_config, exposure, animate, frames, scene, layers, bitmaps, lights, environment, time_,
            input_format, color, approx_error=None):
    """Render FILE's material on a sphere to an image: lit by the studio
    environment (or --environment) and lights, cut open where the material
    has a back side, over a checker that transparency sees through, and
    tone-mapped by an OpenColorIO display transform.

    matc preview --sheet OUT.png FILES... draws every material of FILES
    (files or directories of .mat files) on one labelled contact sheet.

    Exit status: 0 written, 1 the material has errors or reads what the
    context lacks, 2 usage or I/O trouble.  No partial file is left behind.
    """
    usage = _usage(files, out, sheet, animate, columns)
    if usage:
        raise click.UsageError(usage)
    settings = api.PreviewSettings(size=size[0], height=size[1], samples=samples, label=label, precision=precision,
                               cutaway=cutaway, display=api.DisplayTransform(ocio_config, display_, view, exposure),
                               animate=api.TimeRange(animate[0], animate[1], frames) if animate else None)
    options = api.ContextOptions(scene=scene, layers=layers, bitmaps=bitmaps, lights=lights, environment=environment,
                                 time=time_, alternative=alternative, approx_error=approx_error)
    if sheet:
        res = api.render_sheet(list(files), sheet, settings=settings, context=options,
                               input_format=input_kind(input_format), columns=columns)
    else:
        res = api.render_preview(files[0], out, settings=settings, material=material, context=options,
                                 input_format=input_kind(input_format), pixels=False)
    show(res.diagnostics, color)
    raise SystemExit(res.exit_status())


def _usage(files, out, sheet, animate, columns):
    """What is wrong with the combination of options, or None."""
    if (out is None) == (sheet is None):
        return "give either -o OUT (one material's preview) or --sheet OUT (a contact sheet of FILES)"
    if sheet is None and len(files) != 1:
        return f"a preview is of one FILE, not {len(files)}; draw several with --sheet OUT.png FILES..."
    if sheet is not None and animate is not None:
        return "a contact sheet is one picture: --animate works with -o OUT.gif"
    if sheet is None and columns is not None:
        return "--columns is for --sheet"
    return None
