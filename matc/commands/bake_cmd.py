"""matc bake: a material's output baked to an EXR or PNG texture."""
from __future__ import annotations

import sys

import click

from matc import api
from matc.runtime import engines as _engines
from matc.diagnostics import Severity
from matc.limits import MAX_SAMPLES
from matc.commands.common import show
from matc.commands.options import (FINITE, INPUT_KINDS, SAMPLES, SIZE, LABEL_RENAMES, Renamed, RenamedOptions,
                                   color_option, input_kind)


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
               renamed=LABEL_RENAMES + (Renamed("--format", "--pixel-type", why="--format is a report's format"),))
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-o", "--output", "out", required=True, type=click.Path(dir_okay=False),
              help="The texture to write: .exr (half/float, zip) or .png (8-bit).")
@click.option("-m", "--material", help="Which material of FILE (needed when it has several).")
@click.option("--label", "label", default="color", show_default=True,
              help="Output label to bake: color, displacement (a one-channel height), or another label.")
@click.option("--side", type=click.Choice(["front", "back"]), default="front", show_default=True)
@click.option("--size", type=SIZE, default="1024", show_default=True, help="W or WxH pixels.")
@click.option("--samples", type=SAMPLES, default="auto", show_default=True,
              help=f"Samples per pixel: a square (1, 4, 9, 16... up to {MAX_SAMPLES}), a stratified grid, "
                   "box-filtered; auto: the fewest whose error, measured against 256 on probe tiles, is below "
                   "half a step of the output's encoding.")
@click.option("--precision", type=click.Choice(["float32", "float64"]), default="float32", show_default=True,
              help="float32: fast path; float64: the reference path.")
@click.option("--pixel-type", "fmt", type=click.Choice(["half", "float"]), default="half", show_default=True,
              help="EXR pixel type.")
@click.option("--engine", default="auto", show_default=True, help=_engines.help_text())
@click.option("--scene", type=click.Path(dir_okay=False), help="A scene file (JSON): see matc-bake(1).")
@click.option("--layer", "layers", multiple=True, metavar="NAME=SOURCE",
              help="A geometry layer of the bake plane: SOURCE is u, v, x, y, z, position, normal, a number, "
                   "r,g,b, or none (repeatable).")
@click.option("--bitmap", "bitmaps", multiple=True, metavar="NODE=FILE",
              help="The image a bitmap node reads (any format OpenImageIO reads; repeatable); "
                   "default: bitmaps/NODE.png beside the material, if there is one.")
@click.option("--light", "lights", multiple=True, metavar="SPEC",
              help="directional:X,Y,Z[:R,G,B], point:X,Y,Z[:R,G,B] or none; replaces the default light "
                   "(repeatable).")
@click.option("--environment", metavar="SPEC", help="uniform:R,G,B, sky:R,G,B:R,G,B (zenith:ground) or image:FILE.")
@click.option("--normal", metavar="X,Y,Z", help="The plane's normal (default 0,0,1).")
@click.option("--view", metavar="X,Y,Z", help="Direction from the plane to the viewer (default 0,0,1).")
@click.option("--alternative", type=click.Choice(["a", "b"]), help="Which path every alternative takes (default a).")
@click.option("--time", "time_", type=FINITE, help="The value of animation fragments (default 0).")
@click.option("--tileable", is_flag=True,
              help="Opposite edges meet: noise over u and v becomes periodic (W710 names what cannot tile).")
@click.option("--shrink-constant", is_flag=True, help="Write a bake whose pixels are all equal as 1x1.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no notes.")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True)
@color_option
def command(file, out, material, label, side, size, samples, precision, fmt, engine, scene, layers, bitmaps,
            lights, environment, normal, view, alternative, time_, shrink_constant, quiet, input_format, color,
            tileable):
    """Bake FILE's material to a texture: its OUTPUT on the bake plane (the unit
    square, u right, v up, viewed head-on), lit by the bake context.

    Exit status: 0 baked, 1 the material has errors or reads what the context
    lacks, 2 usage or I/O trouble.  No partial file is ever left behind.
    """
    from matc.runtime.bake import BakeSettings
    width, height = size
    settings = BakeSettings(output=label, side=side, width=width, height=height, samples=samples,
                            precision=precision, format=fmt, engine=engine, shrink_constant=shrink_constant,
                            tileable=tileable)
    options = api.ContextOptions(scene=scene, layers=layers, bitmaps=bitmaps, lights=lights,
                                 environment=environment, time=time_, alternative=alternative)
    bar = _Progress(not quiet and sys.stderr.isatty(), f"{width}x{height}")
    try:
        res = api.bake_texture(file, out, settings=settings, material=material, context=options, normal=normal,
                               view=view, input_format=input_kind(input_format), progress=bar)
    finally:
        bar.end()
    show(res.diagnostics, color, Severity.WARNING if quiet else Severity.NOTE)
    if res.sampling is not None and not quiet and res.result is not None:
        click.echo(f"matc bake: {res.sampling.describe()}", err=True)
    baked = res.result
    if baked is not None and baked.constant is not None and not quiet:
        vals = ", ".join(f"{v:.9g}" for v in baked.constant)
        what = "written as 1x1" if (baked.width, baked.height) == (1, 1) and (width, height) != (1, 1) \
            else "--shrink-constant writes it as 1x1"
        click.echo(f"matc bake: the bake is constant ({vals}); {what}", err=True)
    raise SystemExit(res.exit_status())
