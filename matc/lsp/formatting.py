"""The language server's formatting: the whole document, a range of it, or
the declaration a '}' was typed in, each matc fmt's layout of the whole text
(restricted to the range: matc.frontend.format_pieces).  An open document's
pieces are laid out once and kept: formatting after an edit lays out only
the declarations the edit touched.  A text that does not parse gets None,
as matc fmt leaves such a file as it is."""
from __future__ import annotations

from typing import Optional

from lsprotocol import types as T

from matc.diagnostics import MatcError
from matc.frontend.format_pieces import PieceCache, format_pieces
from matc.lsp.index import DOCUMENTS
from matc.project.fixes import line_starts

#: The open documents' pieces as laid out (used on the server's worker thread).
PIECES = PieceCache()
#: What typed makes the server lay out the declaration it was typed in.
ON_TYPE = "}"


def _laid_out(st, lines: Optional[tuple[int, int]]):
    try:
        return format_pieces(st.text, st.path, DOCUMENTS if st.kept else None, PIECES if st.kept else None, lines)
    except MatcError:
        return None


def document_edits(st, whole: T.Range) -> Optional[list[T.TextEdit]]:
    """One edit of the whole text (``whole``), none if it is formatted already."""
    got = _laid_out(st, None)
    if got is None:
        return None
    new = "".join(text for _, text in got)
    return [] if new == st.text else [T.TextEdit(whole, new)]


def range_edits(st, first: int, last: int) -> Optional[list[T.TextEdit]]:
    """Edits of the declarations with a line in ``first``..``last`` (0-based),
    each replacing its piece's lines with what the whole layout makes of them."""
    got = _laid_out(st, (first + 1, last + 1))
    if got is None:
        return None
    starts = line_starts(st.text)
    end_of_text = st.lines.position(len(st.lines.lines), len(st.lines.lines[-1]) + 1)
    edits = []
    for piece, new in got:
        a = starts[piece.first_line - 1]
        b = starts[piece.last_line] if piece.last_line < len(starts) else len(st.text)
        if st.text[a:b] != new:
            end = T.Position(piece.last_line, 0) if piece.last_line < len(starts) else end_of_text
            edits.append(T.TextEdit(T.Range(T.Position(piece.first_line - 1, 0), end), new))
    return edits
