"""What the subcommands share: showing diagnostics and writing outputs."""
from __future__ import annotations

import sys

import click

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


def exit_status(diags) -> int:
    """For diagnostics that stopped a command: 2 for usage, I/O and context
    trouble (E900, E901, E702, E703, an unreadable input), else 1."""
    from ..diagnostics import has_errors
    io = trouble(diags) or any(d.code in ("E900", "E703") for d in diags)
    return 1 if has_errors(diags) and not io else 2


def guard_outputs(outputs, inputs) -> None:
    """Refuse (E900, before any work) an output that is an input of this run or
    another output; ``inputs`` may hold "-" and None (skipped)."""
    from ..atomic import guard_outputs as guard
    guard(outputs, inputs)


def option_files(specs, sep: str = "=") -> list[str]:
    """The file names in NODE=FILE options (--bitmap)."""
    return [spec.partition(sep)[2] for spec in specs or () if sep in spec]


def environment_file(spec) -> str | None:
    """The image an --environment image:FILE reads."""
    return spec[len("image:"):] if spec and spec.startswith("image:") else None


def encode_text(text: str) -> bytes:
    """A report or source as UTF-8; a file name that was not UTF-8 (surrogate
    escapes) is written as backslash escapes instead of failing."""
    return text.encode("utf-8", "backslashreplace")


def write_output(out: str | None, data: bytes | str, binary: bool = False) -> None:
    """To ``out`` (see matc.atomic: atomically for a regular file, through for
    a device or FIFO), or to stdout when ``out`` is None or "-".  A failure is a
    MatcError E900 naming the file."""
    from ..atomic import write_atomic
    if isinstance(data, str):
        data = encode_text(data)
    if out not in (None, "-"):
        write_atomic(out, data)
        return
    if binary and sys.stdout.isatty():
        raise click.UsageError("refusing to write binary output to a terminal; use -o FILE or a pipe")
    try:
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
    except BrokenPipeError:
        raise
    except OSError as e:
        from .. import streams
        from ..diagnostics import MatcError, diag
        streams.silence_stdout()      # reported here, once: not again by the last flush
        raise MatcError([diag("E900", f"cannot write standard output: {e.strerror or e}")]) from e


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
