"""The click option types and option groups that several subcommands share."""
from __future__ import annotations

import math
from dataclasses import dataclass

import click

from matc.display import display

INPUT_KINDS = click.Choice(["auto", "mat", "json", "bytes", "vml"])


def input_kind(value: str):
    """--input-format as the library takes it: None for auto."""
    return None if value == "auto" else value


class ApproxError(click.ParamType):
    """--approx-error: a number or a fraction in (0, 1] (``1/1024``, ``0.001``)."""
    name = "ERROR"

    def convert(self, value, param, ctx):
        from matc.frontend.approximate import parse_approx_error
        if isinstance(value, float):
            return value
        try:
            return parse_approx_error(value)
        except ValueError as e:
            self.fail(display(str(e)), param, ctx)


def approx_error_option(f):
    return click.option("--approx-error", type=ApproxError(), default=None,
                        help="The largest error of a built-in lowered to ramps (sin, pow, ...) over its "
                             "argument's range (default: the configuration's approx-error, else 1/1024).")(f)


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
                     help="The image a bitmap node reads (any format OpenImageIO reads; repeatable); "
                          "default: bitmaps/NODE.png beside the material, if there is one."),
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


class Size(click.ParamType):
    """W or WxH pixels (``1024``, ``2048x1024``), as every command that makes
    an image takes it; the settings check the bounds."""
    name = "WxH"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        w, x, h = str(value).lower().partition("x")
        try:
            width = int(w)
            height = int(h) if x else width
        except ValueError:
            self.fail(f"'{display(str(value))}' is not W or WxH (e.g. 256 or 300x200)", param, ctx)
        if width < 1 or height < 1:
            self.fail(f"'{display(str(value))}' is not a size: both sides must be at least 1", param, ctx)
        return width, height


SIZE = Size()


class Samples(click.ParamType):
    """``auto`` or a whole number of samples per pixel (the settings check it
    is a square in range)."""
    name = "N|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, int) or value == "auto":
            return value
        try:
            n = int(str(value))
        except ValueError:
            self.fail(f"'{display(str(value))}' is not auto or a number of samples (1, 4, 9, 16, ...)", param, ctx)
        if n < 1:
            self.fail(f"'{n}' is not a number of samples: at least 1", param, ctx)
        return n


SAMPLES = Samples()


@dataclass(frozen=True)
class Renamed:
    """An option that has a new name; the old one still works, with a warning.
    ``only_with``: the old name is the deprecated one only when one of these
    options is given too (bake's --output was the label while -o/--out named
    the file; alone, --output is now the file)."""
    old: str
    new: str
    only_with: tuple[str, ...] = ()
    why: str = ""
    #: the old name is the deprecated one only with one of these values (bake's
    #: --format half|float is --pixel-type; --format json is the report's format)
    only_values: tuple[str, ...] = ()


def _given(args: list[str]) -> set[str]:
    names = set()
    for a in args:
        if a.startswith("--"):
            names.add(a.partition("=")[0])
        elif a.startswith("-") and len(a) > 1:
            names.update("-" + ch for ch in a[1:])
    return names


def rewrite_renamed(args: list[str], renamed: tuple[Renamed, ...]) -> tuple[list[str], list[Renamed]]:
    """``args`` with each old option name replaced by its new one, and the
    renames that were used (in order, once each).  Nothing after ``--``."""
    cut = args.index("--") if "--" in args else len(args)
    given = _given(args[:cut])
    out, used = [], []
    for i, a in enumerate(args[:cut]):
        name, eq, value = a.partition("=") if a.startswith("--") else (a, "", "")
        given_value = value if eq else (args[i + 1] if i + 1 < cut else "")
        rule = next((r for r in renamed if r.old == name and (not r.only_with or given & set(r.only_with))
                     and (not r.only_values or given_value in r.only_values)), None)
        if rule is None:
            out.append(a)
            continue
        out.append(rule.new + eq + value)
        if rule not in used:
            used.append(rule)
    return out + args[cut:], used


class RenamedOptions(click.Command):
    """A command that still takes the old names of its renamed options, and
    says on stderr which to use instead."""

    def __init__(self, *args, renamed: tuple[Renamed, ...] = (), **kwargs):
        super().__init__(*args, **kwargs)
        self.renamed = renamed

    def parse_args(self, ctx, args):
        args, used = rewrite_renamed(list(args), self.renamed)
        for r in used:
            click.echo(f"matc {self.name}: warning: {r.old} is deprecated; use {r.new.replace('=', ' ')}"
                       + (f" ({r.why})" if r.why else ""), err=True)
        return super().parse_args(ctx, args)


#: bake and preview: -o/--output is the file to write (--out its old name);
#: the output label is --label (--output's old meaning, still read so when
#: -o or --out names the file).
LABEL_RENAMES = (
    Renamed("--output", "--label", only_with=("-o", "--out"), why="-o/--output is the file to write"),
    Renamed("--out", "--output"),
)
