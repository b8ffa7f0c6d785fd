"""The click option types and option groups that several subcommands share."""
from __future__ import annotations

import math

import click

INPUT_KINDS = click.Choice(["auto", "mat", "json", "bytes", "vml"])


def input_kind(value: str):
    """--input-format as the library takes it: None for auto."""
    return None if value == "auto" else value


def color_option(f):
    return click.option("--color", type=click.Choice(["auto", "always", "never"]), default="auto",
                        show_default=True, help="Colour diagnostics.")(f)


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
