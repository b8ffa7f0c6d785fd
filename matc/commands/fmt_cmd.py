"""matc fmt: rewrite matc source in the canonical layout."""
from __future__ import annotations

import difflib
import sys

import click

from ..diagnostics import MatcError, diag
from ..display import display_path
from .common import color_option, show


@click.command("fmt")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("--check", is_flag=True, help="Change nothing; list the files that would change and exit 1 if any.")
@click.option("--diff", "show_diff", is_flag=True, help="Change nothing; print a unified diff of what would change.")
@color_option
def command(files, check, show_diff, color):
    """Lay out FILEs in the one canonical layout of the matc language, in place
    (atomically); "-" formats standard input to standard output.  Comments are
    kept, the compiled graph never changes, and formatting twice changes
    nothing more.  A file with syntax errors is left as it is.

    Exit status: 0 done (or, with --check, nothing would change), 1 a file has
    syntax errors (or, with --check, would change), 2 usage or I/O trouble.
    """
    from ..format import format_source
    from ..inputs import read_text

    changed, failed, trouble = [], False, False
    for path in files:
        name = "<stdin>" if path == "-" else path
        text, errs = read_text(path)
        if text is None:
            show(errs, color)
            trouble = trouble or any(d.span is None for d in errs)
            failed = failed or any(d.span is not None for d in errs)
            continue
        from ..report import remember_source
        remember_source(name, text)
        try:
            new = format_source(text, name)
        except MatcError as e:
            show(list(e.diagnostics), color)
            failed = True
            continue
        if path == "-" and not (check or show_diff):
            sys.stdout.write(new)
            sys.stdout.flush()
            continue
        if new == text:
            continue
        changed.append(name)
        if show_diff:
            sys.stdout.writelines(difflib.unified_diff(text.splitlines(True), new.splitlines(True),
                                                       f"{name}", f"{name} (formatted)"))
        elif check:
            click.echo(f"would reformat {display_path(name)}")
        else:
            try:
                _replace(path, new.encode("utf-8"))
            except MatcError as e:      # E900: not a regular file, or it cannot be written
                show(list(e.diagnostics), color)
                trouble = True
                continue
            click.echo(f"reformatted {display_path(name)}", err=True)
    if trouble:
        raise SystemExit(2)
    if failed or (check and changed):
        raise SystemExit(1)
    raise SystemExit(0)


def _replace(path: str, data: bytes) -> None:
    """Write ``data`` over ``path`` atomically, keeping the file's mode, owner
    and group, and a symlink a symlink; only a regular file is rewritten."""
    from ..atomic import write_atomic
    write_atomic(path, data, in_place=True)
