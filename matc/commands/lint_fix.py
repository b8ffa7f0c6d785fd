"""matc lint --fix / --diff: apply the fixes diagnostics carry (matc.project.fixes)."""
from __future__ import annotations

import difflib
import sys

import click

from matc import api
from matc.diagnostics import MatcError
from matc.display import display_path
from matc.project.fixes import fix_source
from matc.system.inputs import Source, read_text, split_bom


def _lint_text(path: str, input_format):
    return lambda text: api.lint(Source(text, path), input_format=input_format).diagnostics


def fix_files(files, *, show_diff: bool, input_format=None) -> tuple[bool, list]:
    """Fix each source file in place (``show_diff``: print a unified diff
    instead and change nothing).  Returns whether anything changed (or would)
    and the diagnostics of what could not be read or written; standard input
    and non-source inputs are left alone."""
    changed, trouble = False, []
    for path in files:
        if path == "-" or not str(path).endswith(".mat"):
            continue
        text, errors = read_text(path, keep_bom=True)
        if text is None:
            trouble += errors
            continue
        bom, body = split_bom(text)       # fixed as read (positions after it), written back with it
        new, made = fix_source(body, path, _lint_text(path, input_format))
        new = bom + new
        if new == text:
            continue
        changed = True
        if show_diff:
            sys.stdout.writelines(difflib.unified_diff(text.splitlines(True), new.splitlines(True),
                                                       path, f"{path} (fixed)"))
            continue
        from matc.commands.common import write_file
        try:
            write_file(path, new, in_place=True)
        except MatcError as e:
            trouble += e.diagnostics
            continue
        click.echo(f"fixed {len(made)} finding{'s' if len(made) != 1 else ''} in {display_path(path)}", err=True)
    return changed, trouble
