"""The language server's formatting: the whole document, a range of it, or
the declaration a '}' was typed in, each matc fmt's layout of the whole text
(restricted to the range: matc.frontend.format_pieces).  An open document is
laid out by the lint process that linted it last (matc.lsp.lint_worker
laid_out), from the parse that lint made, and its pieces as laid out are
kept there: formatting after an edit lays out only the declarations the
edit touched.  A text that does not parse gets None, as matc fmt leaves
such a file as it is.  The edits replace only the declarations whose lines
change, so a formatted document gets none and an edit of one material one."""
from __future__ import annotations

from typing import Optional

from lsprotocol import types as T

from matc.frontend.format_pieces import PieceCache
from matc.lsp.index import DOCUMENTS
from matc.lsp.lint_worker import laid_out
from matc.project.fixes import line_starts

#: The open documents' pieces as laid out where no lint process formats them
#: (used on the server's worker thread).
PIECES = PieceCache()
#: What typed makes the server lay out the declaration it was typed in.
ON_TYPE = "}"


def in_server(st, lines: Optional[list]) -> Optional[list]:
    """laid_out of the state's text, on the server's worker thread (where no
    lint process can be started, or for a file that is not open)."""
    return laid_out(st.text, st.path, DOCUMENTS if st.kept else None, PIECES if st.kept else None, lines)


def lines_of(first: int, last: int) -> list:
    """The lines (0-based, as the protocol counts) as laid_out takes them."""
    return [first + 1, last + 1]


def edits(st, got: Optional[list]) -> Optional[list[T.TextEdit]]:
    """Edits of the pieces in ``got`` (laid_out's) whose text changes, each
    replacing the piece's lines with what the whole layout makes of them."""
    if got is None:
        return None
    starts = line_starts(st.text)
    end_of_text = st.lines.position(len(st.lines.lines), len(st.lines.lines[-1]) + 1)
    out = []
    for first_line, last_line, new in got:
        a = starts[first_line - 1]
        b = starts[last_line] if last_line < len(starts) else len(st.text)
        if st.text[a:b] != new:
            end = T.Position(last_line, 0) if last_line < len(starts) else end_of_text
            out.append(T.TextEdit(T.Range(T.Position(first_line - 1, 0), end), new))
    return out
