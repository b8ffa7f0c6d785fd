"""``matc fmt`` one top-level declaration at a time, with the result the
whole file's (matc.frontend.format.format_source), for an editor: a document
formatted again after an edit lays out only the declarations that changed,
and a range (or on-type) format lays out only the declarations it touches.

A file is cut into pieces, one per declaration: piece k runs from the line
after declaration k-1 ends to the line declaration k ends (the first from
the file's start, the last to its end).  So each piece holds its
declaration's own-line comments above it and its trailing comment, which is
what the layout attaches to it, and nothing the layout attaches elsewhere.
Laid out alone, a piece gives the lines the whole file's layout gives that
declaration (the layout of one item reads nothing outside its tokens and
the comments attached to it); between two pieces the whole layout puts one
blank line, except between two imports, which stay together unless the
second's piece starts with a blank line (matc.frontend.format: _item_blank).

Where a declaration starts on the line another ends (``} material b {``),
the file is not cut: it is laid out whole.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.frontend import ast as A

_BLANK = " \t\f\r"


@dataclass(frozen=True)
class Piece:
    start: int                  # offsets of its text in the file's
    end: int
    first_line: int             # 1-based
    last_line: int
    text: str
    after_import: bool          # it is an import, and so is the piece before it


def cut(text: str, module: A.Module) -> Optional[list[Piece]]:
    """The file's pieces (their texts make up ``text``), or None where it
    cannot be cut (a declaration starts on the line the one before ends)."""
    items = module.items
    if not items:
        return None
    starts, i = [0], text.find("\n")
    while i >= 0:
        starts.append(i + 1)
        i = text.find("\n", i + 1)
    out, line, prev = [], 1, None
    for k, item in enumerate(items):
        last = len(starts) if k == len(items) - 1 else item.span.end_line
        if k + 1 < len(items) and not _only_comment(text, starts, item.span):
            return None         # something after the declaration on its last line: the next one
        a, b = starts[line - 1], (starts[last] if last < len(starts) else len(text))
        out.append(Piece(a, b, line, last, text[a:b],
                         isinstance(item, A.ImportDecl) and isinstance(prev, A.ImportDecl)))
        line, prev = last + 1, item
    return out


def _only_comment(text: str, starts: list, span) -> bool:
    """Whether the rest of the line a declaration ends on is blank or a comment."""
    a = starts[span.end_line - 1] + span.end_col - 1
    b = starts[span.end_line] - 1 if span.end_line < len(starts) else len(text)
    rest = text[a:b].lstrip(_BLANK)
    return not rest or rest.startswith("#")


def separator(piece: Piece, k: int) -> str:
    """What the whole layout puts before piece ``k``'s lines."""
    if k == 0:
        return ""
    if piece.after_import:
        first = piece.text.split("\n", 1)[0]
        return "\n" if not first.strip(_BLANK) else ""
    return "\n"


class PieceCache:
    """Each document's pieces as laid out last time (the formatted text of
    each piece's text), so that memory stays about that of the open documents."""

    def __init__(self):
        self._kept: dict[str, dict[str, str]] = {}

    def laid_out(self, path: str, texts: list[str], layout) -> list[str]:
        """The layout of each text: kept, or ``layout(text)``."""
        old, new = self._kept.get(path, {}), {}
        for t in texts:
            if t not in new:
                new[t] = old[t] if t in old else layout(t)
        self._kept[path] = new
        return [new[t] for t in texts]

    def forget(self, path: str):
        self._kept.pop(path, None)


def format_pieces(text: str, path: str, chunks=None, cache: Optional[PieceCache] = None,
                  lines: Optional[tuple[int, int]] = None, share: Optional[tuple[int, int]] = None
                  ) -> list[tuple[Piece, str]]:
    """(piece, what the whole file's layout makes of it: the separator and
    its lines) for every piece, or those that hold a line in ``lines``
    (first, last: 1-based); one piece, the whole text, where the file cannot
    be cut.  ``chunks``: a matc.frontend.chunks.ChunkCache for the parse of
    ``text`` (the document's).  ``share`` (k, n): only the pieces of the
    declarations share k of n owns (matc.frontend.chunks.owner), from a parse
    of those and the chunks either side (Unshared where that cannot be).
    Raises MatcError as format_source does."""
    from matc.frontend.chunks import Unshared, owner
    from matc.frontend.format import format_source
    from matc.system.deep import run_deep_for
    text = text.replace("\r\n", "\n")
    kept: list = []     # the text's tokens, where a clean parse of it kept them
    module = run_deep_for(text, _parsed, text, path, chunks, share, kept)
    pieces = cut(text, module)
    if pieces is None and share is not None:
        raise Unshared()        # laid out whole, by one process
    if pieces is None:
        whole = Piece(0, len(text), 1, text.count("\n") + 1, text, False)
        return [(whole, format_source(text, path))]
    chosen = [(k, p) for k, p in enumerate(pieces)
              if (lines is None or (p.first_line <= lines[1] and lines[0] <= p.last_line))
              and (share is None or owner(text, _item_start(text, p, module.items[k]), share[1]) == share[0])]
    trees = {p.text: (module.items[k], p) for k, p in chosen}
    comment_lines = [c.span.line for c in module.comments]
    lexed = _Lexed(kept)
    laid = run_deep_for(text, (cache or PieceCache()).laid_out, path, [p.text for _, p in chosen],
                    lambda t: _laid_out(t, path, *_piece_module(module, comment_lines, *trees[t]), lexed))
    # the file's first piece is the one at its first line (a share's first may be another)
    return [(p, separator(p, k if share is None else int(p.first_line > 1)) + new) for (k, p), new in zip(chosen, laid)]


class _Lexed:
    """The file's tokens that its parse kept, by the lines they start on."""

    def __init__(self, kept: list):
        self.tokens, self.end = kept[:-1], kept[-1:]        # the end token apart
        self.lines = [t[2] for t in self.tokens]

    def lines_of(self, first: int, last: int) -> Optional[list]:
        """The tokens on lines ``first`` to ``last`` (a piece's: a piece is
        cut between lines, and no token spans two), then the end token; None
        where none were kept."""
        if not self.tokens:
            return None
        return self.tokens[bisect.bisect_left(self.lines, first):bisect.bisect_right(self.lines, last)] + self.end


def _item_start(text: str, piece: Piece, item) -> int:
    """The offset of the start of the line the piece's declaration starts on."""
    return piece.start + sum(len(x) + 1 for x in piece.text.split("\n")[:item.span.line - piece.first_line])


def _piece_module(module: A.Module, comment_lines: list, item, piece: Piece) -> tuple[A.Module, int, int]:
    """(the parse of the piece's text without its leading empty lines, the
    line that text starts at in the file), made from the file's (``comment_lines``:
    its comments' lines, in order): its
    declaration and the comments on its lines.  A piece's text parses alone
    to just that, spans aside, as the file is cut only between declarations,
    where the parser's state is the one a text starts in
    (matc.frontend.chunks); the layout reads its lines from where the text
    starts, so the tree is not copied to line 1 (that cost a quarter of the layout)."""
    first = piece.first_line + len(piece.text) - len(piece.text.lstrip("\n"))
    a, b = bisect.bisect_left(comment_lines, first), bisect.bisect_right(comment_lines, piece.last_line)
    return A.Module(module.path, [item], module.comments[a:b]), first, piece.last_line


def format_by_pieces(text: str, path: str = "<input>", chunks=None, cache: Optional[PieceCache] = None) -> str:
    """format_source(text, path), piece by piece (what ``cache`` kept is not laid out again)."""
    return "".join(new for _, new in format_pieces(text, path, chunks, cache))


def _parsed(text: str, path: str, chunks, share=None, kept: Optional[list] = None) -> A.Module:
    """The parse of ``text``; ``kept``: a list left holding its tokens where
    it parsed them cleanly at once (parser.parse's)."""
    from matc.frontend.chunks import ChunkCache, parse_chunked
    from matc.frontend.parser import parse
    if share is not None:
        module, diags = parse_chunked(text, path, chunks or ChunkCache(), share, around=True)
    else:
        module, diags = parse(text, path, kept=kept) if chunks is None else parse_chunked(text, path, chunks)
    if diags or module is None:
        raise MatcError(diags or [diag("E100", f"{path} cannot be parsed")])
    return module


def _laid_out(piece: str, path: str, module: A.Module, line: int, last: int, lexed: _Lexed) -> str:
    """One piece's layout, on the deep thread already running (format_source
    would start another); ``module``: the parse of the piece's text without
    its leading empty lines, which runs from ``line`` to ``last``; ``lexed``:
    the file's tokens, where its parse kept them (then the layout and its
    check need not lex the piece again)."""
    from matc.frontend.format import _format
    # Without its leading empty lines (the layout drops them: the separator
    # stands for them) a piece already laid out is its own layout, which
    # _format does not parse again to check.
    return _format(piece.lstrip("\n"), path, parsed=module, tree=False, line=line,
                   lexed=lexed.lines_of(line, last))[0]
