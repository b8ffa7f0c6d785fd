"""matc lint --fix / --diff: apply the fixes diagnostics carry (matc.project.fixes).

The files fixed are those lint reads as matc source: the FILEs and what a
directory FILE holds (walked as lint walks it), read as lint reads them
(``--input-format``, else by extension and content, so ``A.MAT`` too).  Each
is linted with its own settings, the command line's over its configuration
(matc.project.config.Configs), exactly as the report that follows.
"""
from __future__ import annotations

import difflib
import hashlib
import os
import re
import sys

import click

from matc.diagnostics import MatcError, dedupe
from matc.display import display_path
from matc.project.config import Configs, Overrides
from matc.project.fixes import fix_source
from matc.system.inputs import UTF8_BOM, ReadError, Source, decode_text, read_source, read_text, sniff


_IMPORT = re.compile(r"^[ \t]*import\b", re.M)
# What a terminal acts on: C0 but tab (a CR only where a CRLF line ends), DEL, C1.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]|\r(?!\n)")


def _print_diff(path: str, text: str, new: str) -> None:
    """A unified diff of one fix on standard output, or, when a line of it
    holds a control character, a line saying so (as git says "Binary files
    differ"): a patch cannot be shown with the character escaped and still
    apply, and raw it would reach the terminal (README "Exit status")."""
    lines = list(difflib.unified_diff(text.splitlines(True), new.splitlines(True),
                                      display_path(path), f"{display_path(path)} (fixed)"))
    bad = next((m for line in lines[2:] if (m := _CONTROL.search(line))), None)
    if bad is None:
        sys.stdout.writelines(lines)
        return
    sys.stdout.write(f"--- {display_path(path)}\n+++ {display_path(path)} (fixed)\n"
                     f"@@ diff not shown: it holds the control character U+{ord(bad.group()[0]):04X}; "
                     f"matc lint --fix applies it @@\n")


def _lint_text(path: str, input_format, overrides: Overrides):
    from matc.compiler import lint_inputs
    return lambda text: lint_inputs([Source(text, path)], kind=input_format, overrides=overrides).diagnostics


def fixable(paths, input_format=None):
    """(path, its bytes) of each input that lint reads as matc source, and the
    diagnostics of those that cannot be read; standard input and other kinds
    are left out."""
    from matc.limits import MAX_TEXT_BYTES
    out, trouble = [], []
    for path in paths:
        if not isinstance(path, str) or path == "-":
            continue
        try:
            data = read_source(path, MAX_TEXT_BYTES)
        except ReadError:
            trouble += read_text(path)[1]       # says why, as lint would
            continue
        if (input_format or sniff(path, data)) == "mat":
            out.append((path, data))
    return out, trouble


def fix_files(files, *, show_diff: bool, input_format=None, overrides: Overrides = Overrides()) -> tuple[bool, list]:
    """Fix each source file in place (``show_diff``: print a unified diff
    instead and change nothing).  Returns whether anything changed (or would)
    and the diagnostics of what could not be read or written (a file changed
    by someone else while it was being fixed is left as they saved it).

    Files that import each other are fixed together: each is linted with the
    others' fixed texts (loader.unsaved_texts), round after round until no
    file changes, so that fixing again changes nothing."""
    from matc.project.walk import expand_inputs
    try:
        configs = Configs(overrides)
        paths, trouble = expand_inputs([str(f) if not isinstance(f, str) else f for f in files], configs)
    except MatcError as e:          # a broken configuration (E902)
        return False, list(e.diagnostics)
    found, unreadable = fixable(paths, input_format)
    trouble += unreadable
    read: dict[str, bytes] = {}
    texts: dict[str, str] = {}
    seen: set[str] = set()
    for path, data in found:
        text, errors = decode_text(data, path)
        if text is None:
            trouble += errors
        elif os.path.realpath(path) not in seen:     # one file named twice is fixed once
            seen.add(os.path.realpath(path))
            read[path], texts[path] = data, text
    made = _fix_together(texts, input_format, overrides, trouble)
    changed = False
    for path, data in read.items():
        # fixed without the byte-order mark (positions after it), written back with it
        bom = "\ufeff" if data.startswith(UTF8_BOM) else ""
        text, new = data.decode("utf-8"), bom + texts[path]
        if new == text:
            continue
        changed = True
        if show_diff:
            _print_diff(path, text, new)
            continue
        from matc.commands.common import write_file
        try:
            write_file(path, new, in_place=True, unchanged=hashlib.sha256(data).digest())
        except MatcError as e:
            trouble += e.diagnostics
            continue
        n = made[path]
        click.echo(f"fixed {n} finding{'s' if n != 1 else ''} in {display_path(path)}", err=True)
    return changed, dedupe(trouble)          # files under one broken configuration: said once


def _fix_together(texts: dict[str, str], input_format, overrides: Overrides, trouble: list) -> dict[str, int]:
    """Fix ``texts`` (path -> text) in place, as one set; returns how many
    fixes each file took."""
    from matc.frontend.loader import unsaved_texts
    from matc.project.fixes import MAX_ROUNDS
    made = dict.fromkeys(texts, 0)
    broken: set[str] = set()
    # Only a file that imports can lint differently once another is fixed: the others take one round.
    importing = {p for p, t in texts.items() if _IMPORT.search(t)}
    for round_ in range(MAX_ROUNDS):
        again = False
        with unsaved_texts({os.path.realpath(p): t for p, t in texts.items()}):
            for path, text in texts.items():
                if path in broken or (round_ > 0 and path not in importing):
                    continue
                try:
                    new, fixes = fix_source(text, path, _lint_text(path, input_format, overrides))
                except MatcError as e:      # its configuration is broken: reported once, left alone
                    trouble += e.diagnostics
                    broken.add(path)
                    continue
                if new != text:
                    texts[path] = new
                    made[path] += len(fixes)
                    again = True
        if not again or not importing:
            break
    return made
