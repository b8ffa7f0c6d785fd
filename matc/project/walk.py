"""The files ``matc lint DIR`` reads: those below DIR whose extension names
an input kind, in a deterministic order.

Hidden files and directories (a name starting with ".") and what the
configuration excludes (matc.project.config: ``exclude``, ``extend-exclude``,
``--exclude``; each directory by its own closest configuration) are skipped.
Symbolic links to directories are not followed, so a walk never leaves the
tree or loops; a symbolic link to a file is read like the file.  Only regular files are
read (a FIFO or a device found here is an E112, never waited on).  A file named
on the command line is always read, excluded or not.
"""
from __future__ import annotations

import os

from matc.project.config import Configs
from matc.diagnostics import diag
from matc.display import display_path
from matc.system.inputs import not_regular

WALKED_SUFFIXES = (".mat", ".vml", ".json", ".bin")


def expand_inputs(inputs, configs: Configs) -> tuple[list, list]:
    """``inputs`` with each directory replaced by the files it holds (sorted
    by path, a directory's files before its subdirectories'), and an E112 for
    each directory that could not be listed."""
    out, errors = [], []
    for p in inputs:
        if isinstance(p, (str, os.PathLike)) and os.fspath(p) != "-" and os.path.isdir(p):
            out += walk_dir(os.fspath(p), configs, errors)
        else:
            out.append(p)
    return out, errors


def walk_dir(top: str, configs: Configs, errors: list) -> list[str]:
    found = []
    for d, dirs, files in _walk(top, errors):
        settings = configs.for_dir(os.path.abspath(d))
        dirs[:] = [x for x in dirs if not x.startswith(".") and not settings.excluded(os.path.join(d, x))]
        for name in files:
            path = os.path.normpath(os.path.join(d, name))
            if (name.startswith(".") or os.path.splitext(name)[1].lower() not in WALKED_SUFFIXES
                    or settings.excluded(path)):
                continue
            refused = not_regular(path)     # a FIFO found here is not waited for
            if refused:
                errors.append(diag("E112", refused))
            else:
                found.append(path)
    return found


def _walk(top: str, errors: list):
    """os.walk's top-down order (names sorted, links to directories not
    followed) without its recursion: on Python 3.11 os.walk recurses once per
    level, so a tree 1,000 directories deep was an internal RecursionError.
    The caller may prune ``dirs`` in place, as with os.walk."""
    stack = [top]
    while stack:
        d = stack.pop()
        try:
            with os.scandir(d) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError as e:
            errors.append(diag("E112", f"cannot list directory {display_path(d)}: {e.strerror or e}"))
            continue
        dirs, files = [], []
        for e in entries:
            try:
                if e.is_symlink() and e.is_dir():
                    continue            # a link to a directory is not followed
                is_dir = e.is_dir(follow_symlinks=False)
            except OSError:
                is_dir = False
            (dirs if is_dir else files).append(e.name)
        yield d, dirs, files
        stack.extend(os.path.join(d, x) for x in reversed(dirs))
