"""Analysis kept from one version of a file to the next: while a Session is
active (``with session.active():``), the front end parses by chunks
(matc.frontend.chunks) and reuses, for a material whose text and whose
file's functions and imports are unchanged, its lowering and lint findings
of an earlier version, moved to its new line.

The language server's lint process keeps one Session, so an edit re-parses
only the declarations it touched and re-lints only the materials that
changed, or all of them when a function or an import did (what a material
means depends on those alone, matc.lsp.features.focus).  Without a Session
nothing is kept: the command line is unchanged.

A material's findings are moved only when each place in this file that they
name lies inside the material, and each "L:C" in their messages is a
fragment's "at L:C" (matc.ir.printer.describe) of this file: a finding that
points elsewhere (into a function's body, another file) is reused only at the
same line.
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import itertools
import operator
import os
import re
from dataclasses import dataclass
from typing import Optional

from matc.frontend import ast as A
from matc.frontend.chunks import ChunkCache, moved as moved_spans, parse_chunked
from matc.frontend.parser import parse

_AT = re.compile(r"\bat (\d+):(\d+)\b")
_LINE_COL = re.compile(r"\d:\d")
_ACTIVE: contextvars.ContextVar[Optional["Session"]] = contextvars.ContextVar("matc_incremental", default=None)


class Cancelled(Exception):
    """The work of a Session was cancelled (Session.cancel) before it ended."""


@dataclass
class _Kept:
    """One material's analysis, as of the version it was made from."""
    line: int                   # the material's first and last lines then
    end_line: int
    material: object            # its ir.Material (spans of that version), or None
    lowering: list              # the diagnostics its lowering added
    used_imports: set
    findings: Optional[list] = None     # graph_findings(material), once asked
    #: whether it may be used at another line (_movable), told when first
    #: asked or between jobs (Session.settle): an open asks it of no
    #: material (~1.5 % of a big file's lint)
    movable: Optional[bool] = None


class Session:
    def __init__(self):
        self.chunks = ChunkCache()
        self.chunks.check = self.check
        self._kept: dict[str, dict] = {}        # path -> {(material text, context): _Kept}
        self._seen: dict[str, dict] = {}        # what this run used, by path
        self._now: dict[int, tuple] = {}        # id(material) -> (_Kept, line shift, path), this run's
        self.cancelled = False
        self.share: Optional[tuple] = None      # (path, k, n): parse only share k of n of that file (chunks.share_of)
        self.lowered = 0                        # materials lowered, not reused: for tests and benchmarks
        self._unsettled = False                 # kept materials settle() may not have told yet

    @contextlib.contextmanager
    def active(self):
        token = _ACTIVE.set(self)
        self.cancelled = False
        done = False
        try:
            yield self
            done = True
        finally:
            _ACTIVE.reset(token)
            for path, used in self._seen.items():   # a cancelled run keeps what it had too
                self._kept[path] = used if done else {**self._kept.get(path, {}), **used}
            self._unsettled = self._unsettled or bool(self._seen)
            self._seen.clear()
            self._now.clear()

    def cancel(self):
        """Stop the work at its next declaration (from another thread)."""
        self.cancelled = True

    def check(self):
        if self.cancelled:
            raise Cancelled()

    def forget(self, path: str):
        self._kept.pop(path, None)
        self.chunks.forget(path)

    def settle(self, busy) -> None:
        """Tell what an edit that moves lines will ask of each kept material
        (_movable), until ``busy()`` says work came: a process with nothing
        to do does it between jobs, not in the lint that first needs it."""
        if not self._unsettled:
            return
        for path, kept in list(self._kept.items()):
            for k in list(kept.values()):
                if busy():
                    return
                if k.movable is None and k.findings is not None:
                    _movable(k, path)
        self._unsettled = False

    def lower(self, item, path: str, key: tuple, diags: list, scope, run):
        """The lowering of the material ``item`` (``run()`` makes it), kept
        by ``key`` (its text and what else it depends on): its diagnostics
        go to ``diags`` and the imports it uses to ``scope``, as run() does."""
        self.check()
        seen = self._seen.setdefault(path, {})
        kept = self._kept.get(path, {}).get(key) or seen.get(key)
        line = item.span.line
        if kept is not None and (kept.line == line or kept.findings is not None and _movable(kept, path)):
            seen[key] = kept
            self._now[id(kept.material)] = (kept, line - kept.line, path)
            diags += moved(kept.lowering, path, line - kept.line, kept.line, kept.end_line)
            scope.used_imports |= kept.used_imports
            return kept.material
        self.lowered += 1
        before, outer = len(diags), scope.used_imports
        scope.used_imports = set()
        try:
            material = run()
        finally:
            used, scope.used_imports = scope.used_imports, outer | scope.used_imports
        kept = _Kept(line, item.span.end_line, material, diags[before:], used)
        seen[key] = kept
        self._now[id(material)] = (kept, 0, path)
        return material

    def findings(self, material, compute) -> list:
        """``compute()`` (graph_findings of the material), kept with its lowering."""
        got = self._now.get(id(material))
        if got is None:
            return compute()
        kept, shift, path = got
        if kept.findings is None:
            self.check()
            kept.findings = compute()       # of the material as lowered, at kept.line
        return moved(kept.findings, path, shift, kept.line, kept.end_line)


def lower_material(item, path: str, key, diags: list, scope, run):
    """run() (the lowering of the material ``item``), or its kept result
    while a Session is active (``key``: see Session.lower)."""
    s = _ACTIVE.get()
    if s is None or key is None:
        return run()
    return s.lower(item, path, key, diags, scope, run)


def findings(material, compute) -> list:
    s = _ACTIVE.get()
    return compute() if s is None else s.findings(material, compute)


_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def material_keys(text: str, module, imported: list, approx_error):
    """What an earlier lowering of a material is kept by (Session.lower), as
    a function of the material, or None without a Session: the material's
    lines, and what it can depend on beside them: the text and lines of the
    file's functions it names (and those they name), every function's name
    (a misspelt call is told the closest), the imports and the files they
    read (size and change time: matc.frontend.loader reads them again), the
    target error."""
    if _ACTIVE.get() is None:
        return None
    # each line's start: its length and newline summed in C, not a find a line (~0.5 ms of 5,000 lines)
    starts = list(itertools.accumulate(map(operator.add, map(len, text.split("\n")), itertools.repeat(1)),
                                       initial=0))[:-1]

    def lines(item) -> str:
        a, b = item.span.line - 1, item.span.end_line
        return text[starts[a]:starts[b] if b < len(starts) else len(text)]
    fns: dict[str, list] = {}
    for item in module.items:
        if isinstance(item, A.FnDecl):
            fns.setdefault(item.name, []).append((lines(item), item.span.line))
    around = (approx_error, tuple(sorted(fns)), tuple((lines(i), i.span.line) for i in module.items
                                                      if isinstance(i, A.ImportDecl)),
              tuple(file_stamp(v) for v in imported))

    def key(item):
        own = lines(item)
        return own, around, tuple((name, tuple(fns[name])) for name in _named(own, fns))
    return key


def _named(text: str, fns: dict) -> list:
    """The file's functions that ``text`` names, and those that they name, sorted."""
    words = _words(text)
    # through the fewer: a material has tens of words, a file often one function or none
    todo = [w for w in fns if w in words] if len(fns) < len(words) else [w for w in words if w in fns]
    seen = set(todo)
    while todo:
        for body, _ in fns[todo.pop()]:
            for w in _words(body):
                if w in fns and w not in seen:
                    seen.add(w)
                    todo.append(w)
    return sorted(seen)


@functools.lru_cache(maxsize=4096)
def _words(text: str) -> frozenset:
    """The words of a declaration's text, by its text: after an edit the
    unchanged materials are not scanned again (a scan of each of a 5,000-line
    file's 278 materials was ~3 ms of every lint of it)."""
    return frozenset(_WORD.findall(text))


def current() -> Optional[Session]:
    return _ACTIVE.get()


def parse_source(text: str, path: str):
    """parse(text, path), by chunks kept in the active Session if there is one."""
    s = _ACTIVE.get()
    if s is None:
        return parse(text, path)
    s.check()
    share = s.share[1:] if s.share is not None and s.share[0] == path else None
    return parse_chunked(text, path, s.chunks, share)


def file_stamp(real: str) -> tuple:
    """What says an imported file is unchanged: its size and change time."""
    try:
        st = os.stat(real)
    except OSError:
        return (real, None)
    return (real, st.st_size, st.st_mtime_ns)


def _movable(kept: _Kept, path: str) -> bool:
    """Whether the material's lowering and findings (made) may be moved to
    another line with it: each place they name is inside it (_inside)."""
    if kept.movable is None:
        kept.movable = _inside(kept.lowering, path, kept) and _inside(kept.findings, path, kept)
    return kept.movable


def _inside(diags, path: str, kept: _Kept) -> bool:
    """Whether every place in ``path`` that ``diags`` name lies within the
    material's lines, and each place their messages name is one that
    ``moved`` moves with them."""
    lo, hi = kept.line, kept.end_line
    own = None
    for d in diags:
        for s in _spans(d):
            if s.file == path and not (lo <= s.line and s.end_line <= hi):
                return False
        if _LINE_COL.search(d.message):
            if own is None:     # an "at L:C" of another file's fragment would be taken for this one's
                own = _fragments_in(kept.material, path)
            if not own or _LINE_COL.search(_AT.sub("", d.message)):
                return False
    return True


def _fragments_in(material, path: str) -> bool:
    """Whether every fragment of the material with a place is in ``path``."""
    frags = getattr(material, "fragments", None)
    if frags is None:
        return False
    return all(getattr(f, "span", None) is None or f.span.file == path for f in frags.values())


def moved(diags: list, path: str, shift: int, lo: int = 0, hi: int = 0) -> list:
    """The diagnostics with their places in ``path`` ``shift`` lines further
    down, the "at L:C" of their messages too where L is in lines lo..hi."""
    out = moved_spans(diags, path, shift)
    if not shift:
        return out

    def at(m):
        line = int(m[1])
        return f"at {line + shift}:{m[2]}" if lo <= line <= hi else m[0]
    return [dataclasses.replace(d, message=_AT.sub(at, d.message)) if "at " in d.message else d for d in out]


def _spans(d):
    if d.span is not None:
        yield d.span
    for n in d.notes:
        if n.span is not None:
            yield n.span
    if d.replacement is not None:
        yield d.replacement.span
