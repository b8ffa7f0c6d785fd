"""Parsing a file one top-level declaration at a time, with the result the
same as one parse of the whole text (matc.frontend.parser.parse).

A file is split where a line starts with ``material``, ``fn`` or ``import``.
Each piece (a "chunk", from one such line to the next) is parsed on its own,
its lines counted from the line it starts at, so its spans are those of the
whole file; a ChunkCache keeps each chunk's parse by (path, first
line, text), and an edit re-parses only the chunks it touched.

Why the result is the whole parse's: between two declarations the LALR
parser is always in the same state, so a chunk that parses cleanly on its
own, read from that state, is read the same way inside the file.  A chunk
with a syntax error is not: the recovery may run on into what follows (an
unclosed ``{`` is closed by the next ``material``).  Such a chunk is parsed
together with the chunks after it until one is reached that parses cleanly
on its own and starts a declaration in the joint parse too: from there the
two parses agree again.  Where nothing resynchronises, the rest of the file
(or, past RESYNC_TRIES chunks, the rest) is one piece; where a piece cannot be parsed at all (E109, an unrecoverable
error), the whole text is parsed as before.
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import Span
from matc.frontend import ast as A
from matc.frontend.parser import parse

# a keyword after a newline, found by its newline: the scan looks for a
# literal first character at C speed, where ``^`` in MULTILINE mode is tried
# at every character (0.9 -> 0.16 ms on the 5,000-line bench file)
_TOP = re.compile(r"\n(?=(?:material|fn|import)\b)")
#: How many chunks after a broken one are tried as the place where the parses
#: agree again (each try parses the run so far): past them, the rest of the
#: file is parsed as one piece, so a broken file costs at most one parse more.
RESYNC_TRIES = 4


@dataclass(frozen=True)
class Piece:
    """What the parse of one chunk (or one joint run of chunks) gave."""
    items: tuple
    comments: tuple
    diagnostics: tuple
    parsed: bool                    # False: the parser gave no module (E109, ...)


def chunk_starts(text: str) -> list[int]:
    """The offsets where chunks start: 0, then every top-level keyword at a
    line's start (the text before the first one belongs to the first chunk)."""
    return [0, *(m.end() for m in _TOP.finditer(text))]


class ChunkCache:
    """The chunks the last parse of each path used (while a parse runs, those
    of the one before too), so that memory stays about that of the open documents."""

    def __init__(self):
        self._now: dict[str, dict] = {}
        self._before: dict[str, dict] = {}
        self.parsed = 0                 # chunks (or joint runs) parsed, not found: for tests and benchmarks
        self.check = lambda: None       # raises to stop a parse between chunks (incremental.Session)

    def begin(self, path: str):
        self._before[path] = {**self._before.get(path, {}), **self._now.get(path, {})}
        self._now[path] = {}

    def end(self, path: str, finished: bool = True):
        """The parse is over: what it did not use is dropped, unless it was
        stopped half way (matc.frontend.incremental.Cancelled)."""
        before = self._before.pop(path, {})
        if not finished:
            self._now[path] = {**before, **self._now.get(path, {})}

    def piece(self, path: str, line: int, text: str) -> Piece:
        """The parse of ``text``, which starts at ``line``: kept, moved from
        another line (a chunk below an inserted line), or parsed."""
        now = self._now.setdefault(path, {})
        at = now.get(text) or self._before.get(path, {}).get(text) or {}
        got = at.get(line)
        if got is None and at:
            old, kept = next(iter(at.items()))
            got = moved_piece(kept, path, line - old)
        if got is None:
            self.check()
            self.parsed += 1
            module, diags = parse(text, path, line)
            got = Piece(tuple(module.items) if module else (), tuple(module.comments) if module else (),
                        tuple(diags), module is not None)
        now.setdefault(text, {})[line] = got
        return got

    def keep(self, path: str, line: int, text: str):
        """A chunk another process parses (a share of the file, see
        parse_share): its parse, where one is kept, stays kept (moved to
        ``line`` where it was elsewhere); none is made."""
        if text in self._now.get(path, {}) or text in self._before.get(path, {}):
            self.piece(path, line, text)

    def forget(self, path: str):
        self._now.pop(path, None)
        self._before.pop(path, None)


class Unshared(Exception):
    """A share of the file cannot be parsed apart from the rest (a chunk of
    it has a syntax error, whose recovery may read on into the next chunks):
    the whole file must be parsed in one process."""


def owner(text: str, start: int, n: int) -> int:
    """The share (of n) whose part of the text, cut in n equal parts, the
    offset ``start`` falls in."""
    return min(n - 1, n * start // max(1, len(text)))


def share_of(text: str, start: int, share: tuple[int, int]) -> bool:
    """Whether the chunk at offset ``start`` is in share ``share`` = (k, n) of
    the file: every chunk that is no material is in every share (each share
    needs the file's functions and imports); a material is in its owner's."""
    return not text.startswith("material", start) or owner(text, start, share[1]) == share[0]


def parse_chunked(text: str, path: str, cache: ChunkCache, share: Optional[tuple[int, int]] = None,
                  around: bool = False) -> tuple[Optional[A.Module], list]:
    """parse(text, path), from the chunks' parses kept in ``cache``; with
    ``share`` (k, n), only the declarations of that share (share_of): the
    materials of the others are left out, not parsed (and Unshared raised
    where a chunk of the share has a syntax error); ``around``: and the
    chunks either side of each chunk its owner (owner) (its layout reads
    where the declarations before and after it end: format_pieces)."""
    starts = chunk_starts(text)
    if len(starts) < 2 and share is None:
        return parse(text, path)
    bounds = starts + [len(text)]
    lines = [1]
    for k in range(1, len(starts)):
        lines.append(lines[-1] + text.count("\n", starts[k - 1], starts[k]))
    cache.begin(path)
    finished = False
    try:
        pieces = _pieces(text, path, cache, bounds, lines) if share is None else \
            _share_pieces(text, path, cache, bounds, lines, share, around)
        finished = True
    finally:
        cache.end(path, finished)
    if pieces is None:
        return parse(text, path)
    items, comments, diags = [], [], []
    for p in pieces:
        items += p.items
        comments += p.comments
        diags += p.diagnostics
    return A.Module(path, items, comments), diags


def _pieces(text, path, cache: ChunkCache, bounds, lines) -> Optional[list[Piece]]:
    n = len(bounds) - 1
    out, i = [], 0
    while i < n:
        alone = cache.piece(path, lines[i], text[bounds[i]:bounds[i + 1]])
        if not alone.parsed:
            return None
        if not alone.diagnostics:
            out.append(alone)
            i += 1
            continue
        j = _resync(text, path, cache, bounds, lines, i)
        joint = cache.piece(path, lines[i], text[bounds[i]:bounds[j]])
        if not joint.parsed:
            return None
        out.append(joint)
        i = j
    return out


def _share_pieces(text, path, cache: ChunkCache, bounds, lines, share, around: bool) -> list[Piece]:
    """The pieces of the share's chunks, each parsed alone (the parse of the
    whole file's where each parses cleanly: see the module's docstring)."""
    out, n = [], len(bounds) - 1
    owned = [owner(text, b, share[1]) == share[0] for b in bounds[:-1]] if around else None
    for i in range(n):
        chunk = text[bounds[i]:bounds[i + 1]]
        if not share_of(text, bounds[i], share) and not (around and any(owned[max(0, i - 1):i + 2])):
            cache.keep(path, lines[i], chunk)
            continue
        alone = cache.piece(path, lines[i], chunk)
        if not alone.parsed or alone.diagnostics or not _one_kind(chunk, alone.items):
            raise Unshared()
        out.append(alone)
    return out


def _one_kind(chunk: str, items) -> bool:
    """Whether a chunk holds what share_of takes it for: a material chunk
    that one material, any other no material (a declaration not at a line's
    start is in the chunk before it: a function there would be missed by the
    other shares, a material lowered by each)."""
    if chunk.startswith("material"):
        return len(items) == 1 and isinstance(items[0], A.MaterialDecl)
    return not any(isinstance(x, A.MaterialDecl) for x in items)


def _resync(text, path, cache: ChunkCache, bounds, lines, i: int) -> int:
    """The end (a chunk number) of the joint run that the broken chunk ``i``
    starts: the chunk after the first later one that parses cleanly alone
    and starts a declaration, the same ones, in the joint parse."""
    n = len(bounds) - 1
    for j in range(i + 1, min(n, i + 1 + RESYNC_TRIES)):
        alone = cache.piece(path, lines[j], text[bounds[j]:bounds[j + 1]])
        if not alone.parsed or alone.diagnostics or not alone.items:
            continue
        joint = cache.piece(path, lines[i], text[bounds[i]:bounds[j + 1]])
        if not joint.parsed:
            return n
        if _spans(joint.items[-len(alone.items):]) == _spans(alone.items):
            return j + 1
    return n


def _spans(items) -> list:
    return [(type(x).__name__, x.span) for x in items]


def moved_piece(p: Piece, path: str, shift: int) -> Piece:
    """The piece ``shift`` lines further down: copies of its nodes with moved spans."""
    return Piece(tuple(moved_tree(list(p.items), shift)), tuple(moved_tree(list(p.comments), shift)),
                 tuple(moved(list(p.diagnostics), path, shift)), p.parsed)


_FIELDS: dict = {}
_ATOMS = (str, int, float, bool, type(None))


def _fields(cls) -> tuple:
    """A syntax node class's fields (empty for anything else)."""
    got = _FIELDS.get(cls)
    if got is None:
        got = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls)) if dataclasses.is_dataclass(cls) else ()
    return got


def _span_moved(s: Span, shift: int) -> Span:
    # Span is frozen: its fields filled in as its own __init__ does (object-level),
    # at a third of the cost of calling it, for the 100,000 spans of a big file
    new = object.__new__(Span)
    d = new.__dict__
    d.update(s.__dict__)
    d["line"] += shift
    d["end_line"] += shift
    return new


def moved_tree(nodes: list, shift: int) -> list:
    """Copies of syntax trees with every span ``shift`` lines further down
    (an explicit stack: a 10,000-term sum is 10,000 deep)."""
    out = [None] * len(nodes)
    stack = [(x, out, i) for i, x in enumerate(nodes)]
    pop, push = stack.pop, stack.append
    while stack:
        v, box, k = pop()
        t = type(v)
        if t is list:
            new = [None] * len(v)
            for i, x in enumerate(v):
                if type(x) in _ATOMS:
                    new[i] = x
                else:
                    push((x, new, i))
            v = new
        elif t is Span:
            v = _span_moved(v, shift)
        elif t is tuple:        # (name, span) pairs, colours: no nodes inside
            v = tuple(_span_moved(x, shift) if type(x) is Span else x for x in v)
        elif t not in _ATOMS:
            new = object.__new__(t)
            for name in _fields(t):
                x = getattr(v, name)
                tx = type(x)
                if tx is Span:
                    setattr(new, name, _span_moved(x, shift))
                elif tx in _ATOMS:
                    setattr(new, name, x)
                else:
                    push((x, new, name))
            v = new
        if type(k) is str:
            setattr(box, k, v)
        else:
            box[k] = v
    return out


def _move(span, path: str, shift: int):
    if span is None or span.file != path:
        return span
    return _span_moved(span, shift)


def moved(diags: list, path: str, shift: int) -> list:
    """The diagnostics with their places in ``path`` ``shift`` lines further down."""
    if not shift:
        return list(diags)
    out = []
    for d in diags:
        notes = tuple(dataclasses.replace(n, span=_move(n.span, path, shift)) for n in d.notes)
        rep = d.replacement and dataclasses.replace(d.replacement, span=_move(d.replacement.span, path, shift))
        out.append(dataclasses.replace(d, span=_move(d.span, path, shift), notes=notes, replacement=rep))
    return out
