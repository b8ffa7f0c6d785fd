"""matc fmt: rewrite matc source in the canonical layout."""
from __future__ import annotations

import difflib
import hashlib
import sys

import click

from matc import api
from matc.diagnostics import MatcError, exit_status
from matc.display import display_path
from matc.commands.common import show, write_file
from matc.commands.options import color_option
from matc.system.inputs import not_rewritable


#: Past this many line pairs difflib's matching takes minutes (20,000 lines
#: against 40,000: 61 s): the diff is then one hunk, the whole file.
MAX_DIFF_PAIRS = 50_000_000


def _diff(old: list, new: list, name: str):
    """A unified diff of ``old`` -> ``new`` (lists of lines), in bounded time."""
    if len(old) * len(new) <= MAX_DIFF_PAIRS:
        return difflib.unified_diff(old, new, f"{name}", f"{name} (formatted)")
    return [f"--- {name}\n", f"+++ {name} (formatted)\n", f"@@ -1,{len(old)} +1,{len(new)} @@\n",
            *_marked("-", old), *_marked("+", new)]


def _marked(sign: str, lines: list):
    for line in lines:
        yield sign + line if line.endswith("\n") else f"{sign}{line}\n\\ No newline at end of file\n"


@click.command("fmt")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("--check", is_flag=True, help="Change nothing; list the files that would change and exit 1 if any.")
@click.option("--diff", "show_diff", is_flag=True,
              help="Change nothing; print a unified diff of what would change and exit 1 if anything would.")
@color_option
def command(files, check, show_diff, color):
    """Lay out FILEs in the one canonical layout of the matc language, in place
    (atomically); "-" formats standard input to standard output.  Comments are
    kept, the compiled graph never changes, and formatting twice changes
    nothing more.  A file with syntax errors is left as it is.  A pipe (a
    FIFO, <(git show HEAD:a.mat)) is read with --check or --diff only.

    Exit status: 0 done (or, with --check, nothing would change), 1 a file has
    syntax errors (or, with --check or --diff, would change), 2 usage or I/O
    trouble.
    """
    changed, diags = [], []
    for path in files:
        refused = None if check or show_diff or path == "-" else not_rewritable(path)
        if refused:     # a pipe fmt could read but never rewrite: refused before its writer is waited on
            show([refused], color)
            diags.append(refused)
            continue
        res = api.fmt(path)
        show(res.diagnostics, color)
        diags += res.diagnostics
        if res.text is None:
            continue
        name, new = res.name, res.text
        if path == "-" and not (check or show_diff):
            sys.stdout.write(new)
            sys.stdout.flush()
            continue
        if not res.changed:
            continue
        changed.append(name)
        if show_diff:
            sys.stdout.writelines(_diff(res.original.splitlines(True), new.splitlines(True), name))
        elif check:
            click.echo(f"would reformat {display_path(name)}")
        else:
            try:
                # only a regular file is rewritten, and only while it holds what was formatted
                write_file(path, new, in_place=True, unchanged=hashlib.sha256(res.original.encode("utf-8")).digest())
            except MatcError as e:      # E900: not a regular file, or it cannot be written
                show(list(e.diagnostics), color)
                diags += e.diagnostics
                continue
            click.echo(f"reformatted {display_path(name)}", err=True)
    raise SystemExit(exit_status(diags, findings=(check or show_diff) and bool(changed)))
