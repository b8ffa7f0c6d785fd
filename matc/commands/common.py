"""What the subcommands share: showing diagnostics and writing outputs
(option types are in matc.commands.options)."""
from __future__ import annotations

import sys

import click

from matc.diagnostics import Diagnostic, Severity
from matc.report import format_text


def use_color(choice: str, stream) -> bool:
    """--color always/never decide; with auto, a non-empty NO_COLOR turns colour
    off (no-color.org) and then a non-empty FORCE_COLOR turns it on
    (force-color.org), else a terminal gets colour: an opt-out beats an opt-in."""
    import os
    if choice == "always":
        return True
    if choice == "never":
        return False
    if os.environ.get("NO_COLOR"):
        return False
    if os.environ.get("FORCE_COLOR"):
        return True
    return hasattr(stream, "isatty") and stream.isatty()


def show(diags: list[Diagnostic], color: str = "auto", min_level: Severity = Severity.NOTE) -> None:
    shown = [d for d in diags if d.level >= min_level]
    if shown:
        sys.stderr.write(format_text(shown, color=use_color(color, sys.stderr)))
        sys.stderr.flush()


def guard_outputs(outputs, inputs) -> None:
    """Refuse (E900, before any work) an output that is an input of this run or
    another output; ``inputs`` may hold "-" and None (skipped)."""
    from matc.system.atomic import guard_outputs as guard
    guard(outputs, inputs)


def encode_text(text: str) -> bytes:
    """A report or source as UTF-8; a file name that was not UTF-8 (surrogate
    escapes) is written as backslash escapes instead of failing."""
    return text.encode("utf-8", "backslashreplace")


def write_file(path: str, data: bytes | str, *, in_place: bool = False, unchanged: bytes | None = None) -> None:
    """To the file ``path`` (never standard output), atomically; ``in_place``:
    rewrite an input (matc fmt), keeping its mode, owner and group, and a
    symlink a symlink; ``unchanged``: the SHA-256 of what was read from it,
    which it must still hold (else E900, nothing written).  E900 as write_output."""
    from matc.system.atomic import write_atomic
    write_atomic(path, encode_text(data) if isinstance(data, str) else data, in_place=in_place,
                 unchanged=unchanged)


def write_output(out: str | None, data: bytes | str, binary: bool = False) -> None:
    """To ``out`` (see matc.system.atomic: atomically for a regular file, through for
    a device or FIFO), or to stdout when ``out`` is None or "-".  A failure is a
    MatcError E900 naming the file."""
    from matc.system.atomic import write_atomic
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
        from matc.system import streams
        from matc.diagnostics import MatcError, diag
        streams.silence_stdout()      # reported here, once: not again by the last flush
        raise MatcError([diag("E900", f"cannot write standard output: {e.strerror or e}")]) from e
