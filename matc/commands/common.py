"""What the subcommands share: showing diagnostics and writing outputs."""
from __future__ import annotations

import sys

import click

from ..atomic import write_atomic
from ..diagnostics import Diagnostic, Severity
from ..report import format_text

INPUT_KINDS = click.Choice(["auto", "mat", "json", "bytes", "vml"])


def input_kind(value: str):
    return None if value == "auto" else value


def use_color(choice: str, stream) -> bool:
    if choice == "always":
        return True
    if choice == "never":
        return False
    return hasattr(stream, "isatty") and stream.isatty()


def show(diags: list[Diagnostic], color: str = "auto", min_level: Severity = Severity.NOTE) -> None:
    shown = [d for d in diags if d.level >= min_level]
    if shown:
        sys.stderr.write(format_text(shown, color=use_color(color, sys.stderr)))
        sys.stderr.flush()


def trouble(diags: list[Diagnostic]) -> bool:
    """Whether matc could not do the job for a reason outside the inputs' text
    (exit status 2, not 1): an input that cannot be read at all (E112 without a
    location: missing, a directory, no permission), a usage problem (E901) or
    a scene file that cannot be used (E702)."""
    return any((d.code == "E112" and d.span is None) or d.code in ("E901", "E702") for d in diags)


def write_output(out: str | None, data: bytes, binary: bool = False) -> None:
    """To ``out`` atomically, or to stdout when ``out`` is None or "-"."""
    if out in (None, "-"):
        if binary and sys.stdout.isatty():
            raise click.UsageError("refusing to write binary output to a terminal; use -o FILE or a pipe")
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    try:
        write_atomic(out, data)
    except OSError as e:
        raise click.ClickException(f"cannot write {out}: {e.strerror or e}")


def color_option(f):
    return click.option("--color", type=click.Choice(["auto", "always", "never"]), default="auto",
                        show_default=True, help="Colour diagnostics.")(f)


def build_context(scene, layers, bitmaps, lights, environment, time_, alternative=None, base_bitmaps=None):
    """The bake context the options describe, on top of the scene's (MatcError E901
    on bad specs).  ``base_bitmaps`` (a VML input's own bitmap nodes) sit under
    the scene's and the command line's."""
    from .. import context as ctxmod
    ctx = scene.context() if scene else ctxmod.BakeContext()
    ch: dict = {}
    if layers:
        new = dict(ctx.layers)
        for spec in layers:
            name, src = ctxmod.parse_layer(spec)
            if src is None:
                new.pop(name, None)
            else:
                new[name] = src
        ch["layers"] = new
    if bitmaps or base_bitmaps:
        ch["bitmaps"] = {**(base_bitmaps or {}), **ctx.bitmaps,
                         **dict(ctxmod.parse_bitmap(b) for b in bitmaps)}
    if lights:
        ch["lights"] = tuple(l for l in (ctxmod.parse_light(s) for s in lights) if l is not None)
    if environment:
        ch["environment"] = ctxmod.parse_environment(environment)
    if alternative:
        ch["alternative"] = alternative
        ch["alternatives"] = {}
    if time_ is not None:
        ch["time"] = time_
    return ctx.replace(**ch)


def vml_bitmaps(file: str, input_format: str) -> dict:
    """The bitmap nodes of a VML input, as images the evaluator reads (the same
    pixels `matc import` writes out as EXR)."""
    from ..inputs import ReadError, read_file, sniff
    if file == "-" or input_format not in ("auto", "vml"):
        return {}
    try:
        data = read_file(file)
    except ReadError:           # reported when the materials are read
        return {}
    if input_format == "auto" and sniff(file, data) != "vml":
        return {}
    from ..evaluate import Image
    from ..frontend.vml import load_vml_scene
    out = {}
    for node, bm in sorted(load_vml_scene(data, file).bitmaps.items()):
        try:
            px, channels = bm.image(0)
        except (ValueError, IndexError, KeyError):   # an empty or ragged bitmap: reported by the reader
            continue
        out[node] = Image(f"{file}#n{node}", px, tuple(channels))
    return out
