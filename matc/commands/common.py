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
