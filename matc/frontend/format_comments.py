"""Where each comment of a file goes, for matc fmt (matc.frontend.format).

The file is lexed again with its comments; every construct the layout places
(an item, a binding, an argument, a list entry, a ramp point) is anchored to
its tokens, and every bracketed container noted.  Each comment is then
attached to an anchor (above it, or after it on its line) or to a container
(after its opening bracket, or at its end), and what holds a comment is
marked as one that must be broken.  The methods at the end write those
comments back as lines."""
from __future__ import annotations

import bisect
import heapq
from typing import NamedTuple, Optional

from matc.diagnostics import new_span
from matc.frontend import ast as A


# A code token is the (type, text, line, column, end line, end column) tuple
# the lexer gives (matc.frontend.parser.lex_layout), kept as it is: a big file
# has a million, and a plain tuple of strings and numbers is one the garbage
# collector stops tracking (a NamedTuple, a subclass, it tracks for good: in
# a deep file the full collections walked every token again and again).
_TYPE, _VALUE, _LINE, _END_LINE = 0, 1, 2, 4


class _Anchor(NamedTuple):
    node: object
    start: int            # token index of the first token
    end: int              # token index of the last token (its comma included)
    depth: int


class _Box:
    """Comments attached to one anchor: made only for an anchor a comment is
    attached to (most have none: _NO_BOX stands for theirs)."""
    __slots__ = ("leading", "trailing")

    def __init__(self, leading=None):
        self.leading: list = [] if leading is None else leading   # (comment, blank_before)
        self.trailing: Optional[A.Comment] = None


_ATOMS = frozenset({A.Name, A.Number, A.HexColor, A.String})
_NO_BOX = _Box(())     # the box of every anchor without comments (a tuple: never added to)


def _with_comments(tokens: list, comments: list):
    """lex_layout(text, code=True)'s stream from a clean parse's tokens
    (the same matches: fast_build._tokens is lex_code's scan, with the
    nesting watch's retyping, whose types the layout does not read) and its
    comments, which the parse set aside, put back where they start."""
    k, n = 0, len(comments)
    for t in tokens:
        if len(t) == 1:             # ("$END",)
            break
        while k < n and (comments[k].span.line, comments[k].span.col) < (t[2], t[3]):
            yield _comment_token(comments[k])
            k += 1
        yield t
    for c in comments[k:]:
        yield _comment_token(c)


def _comment_token(c: A.Comment) -> tuple:
    s = c.span
    return "COMMENT", c.text, s.line, s.col, s.end_line, s.end_col


class CommentPlacement:
    """The tokens of one file, the anchors of its tree and its comments' places."""

    def __init__(self, text: str, module: A.Module, line: int = 1, lexed: Optional[list] = None):
        """``lexed``: the tokens a clean parse of ``text`` kept, lines
        counted from ``line`` (matc.frontend.parser.parse's ``kept``, or
        those of a file's lines that ``text`` holds), where the caller has
        them: the text's tokens need not be lexed again."""
        self.text = text
        self.module = module
        # the line the text starts at in its file: a declaration laid out
        # alone (matc.frontend.format_pieces) keeps its tree's spans, not a copy moved to line 1
        self.base = line
        self.lines = text.split("\n")
        self.toks: list[tuple] = []
        self.comment_toks: list[tuple[int, A.Comment]] = []   # (index of the next code token, comment)
        self.start_at: dict[tuple, int] = {}       # (line, column) -> index of the token starting there
        self.end_at: dict[tuple, int] = {}         # (end line, end column) -> index of the token ending there
        self._lex(lexed)
        self.anchors: list[_Anchor] = []
        # token index -> the anchor that starts (ends) there, the first of the
        # shallowest (the one a comment there goes with)
        self.starts: dict[int, _Anchor] = {}
        self.ends: dict[int, _Anchor] = {}
        self.openers: dict[int, tuple] = {}    # token index -> container key
        self.closers: dict[int, tuple] = {}
        self._boxes: dict[int, _Box] = {}       # id(anchor node) -> box, where it has comments
        self.header: dict[tuple, A.Comment] = {}
        self.footer: dict[tuple, list] = {}     # container key -> [(comment, blank_before)]
        self.forced: set = set()               # container keys that must be broken
        self.container_of: dict[int, tuple] = {}   # id(anchor node) -> its container key
        self.flat_cache: dict[int, Optional[str]] = {}
        self.start_of: dict[int, int] = {}
        self.match_of: Optional[dict[int, int]] = None   # bracket token index -> its closer
        self.comment_lines = sorted(c.span.line for _, c in self.comment_toks)

    # ------------------------------------------------------------------ tokens
    def _lex(self, lexed):
        from matc.frontend.parser import lex_layout
        pending: list[A.Comment] = []
        toks, start_at, end_at = self.toks, self.start_at, self.end_at
        stream = lex_layout(self.text, self.base, code=True) if lexed is None else \
            _with_comments(lexed, self.module.comments)
        for tok in stream:
            type_, value, line, col, end_line, end_col = tok
            if type_ == "COMMENT":
                pending.append(A.Comment(value.rstrip(), new_span("", line, col, end_line, end_col)))
                continue
            if pending:
                self.comment_toks += [(len(toks), c) for c in pending]
                pending = []
            start_at[line, col] = end_at[end_line, end_col] = len(toks)
            toks.append(tok)
        for c in pending:
            self.comment_toks.append((len(self.toks), c))

    def hosts(self, inner: list) -> list:
        """For each (prev, nxt, _) of ``inner`` (nxt never decreasing, and
        prev == nxt - 1), the deepest anchor that holds both tokens, the
        first of the deepest in self.anchors (None where none does): one
        sweep over the anchors by where they start, with the candidates in a
        heap (one that ends before nxt is out for good, nxt only growing),
        not every anchor for every comment (quadratic in a file full of
        comments inside operator chains)."""
        anchors = self.anchors
        order = sorted(range(len(anchors)), key=lambda i: anchors[i].start)
        heap: list = []
        k, out = 0, []
        for prev, nxt, _ in inner:
            while k < len(order) and anchors[order[k]].start <= prev:
                heapq.heappush(heap, (-anchors[order[k]].depth, order[k]))
                k += 1
            while heap and anchors[heap[0][1]].end < nxt:
                heapq.heappop(heap)
            out.append(anchors[heap[0][1]] if heap else None)
        return out

    def idx_start(self, span) -> int:
        return self.start_at[(span.line, span.col)]

    def idx_end(self, span) -> int:
        return self.end_at[(span.end_line, span.end_col)]

    def matching(self, i: int) -> int:
        """The index of the bracket that closes the one at token ``i``."""
        if self.match_of is None:
            self.match_of, open_at = {}, []
            for j, t in enumerate(self.toks):
                if t[_TYPE] == "STRING":
                    continue
                if t[_VALUE] in ("(", "[", "{"):
                    open_at.append(j)
                elif t[_VALUE] in (")", "]", "}"):
                    if not open_at:
                        raise AssertionError("unbalanced brackets")
                    self.match_of[open_at.pop()] = j
        if i not in self.match_of:
            raise AssertionError("unbalanced brackets")
        return self.match_of[i]

    # ------------------------------------------------------------------ the tree's anchors
    def anchor(self, node, start: int, end: int, depth: int, container: tuple):
        toks = self.toks
        if end + 1 < len(toks):
            after = toks[end + 1]
            if after[_VALUE] == "," and after[_TYPE] == "COMMA":
                end += 1
        a = tuple.__new__(_Anchor, (node, start, end, depth))
        self.anchors.append(a)
        got = self.starts.get(start)
        if got is None or depth < got.depth:
            self.starts[start] = a
        got = self.ends.get(end)
        if got is None or depth < got.depth:
            self.ends[end] = a
        i = id(node)
        self.start_of[i] = start
        self.container_of[i] = container

    def container(self, key: tuple, open_i: int, close_i: int):
        self.openers[open_i] = key
        self.closers[close_i] = key

    def collect(self):
        file_key = ("file",)
        for item in self.module.items:
            start = self.idx_start(item.span) - 1 if not isinstance(item, A.ImportDecl) else self.idx_start(item.span) - 1
            end = self.idx_end(item.span)
            self.anchor(item, start, end, 0, file_key)
            if isinstance(item, A.MaterialDecl):
                key = ("body", id(item))
                open_i = self.idx_start(item.name_span) + 1
                self.container(key, open_i, end)
                for m in item.members:
                    if isinstance(m, A.Binding):
                        self.anchor(m, self.idx_start(m.name_span), self.idx_end(m.span), 1, key)
                        self.expr(m.expr, 2)
                    else:
                        self.anchor(m, self.idx_start(m.label_span) - 1, self.idx_end(m.span), 1, key)
                        self.args(("args", id(m)), self.idx_start(m.label_span) + 1, m.args, 2)
            elif isinstance(item, A.FnDecl):
                self.expr(item.body, 1)

    def args(self, key, open_i, args, depth):
        close_i = self.matching(open_i)
        self.container(key, open_i, close_i)
        start_at, end_at = self.start_at, self.end_at
        for a in args:
            sp = a.span
            self.anchor(a, start_at[sp.line, sp.col], end_at[sp.end_line, sp.end_col], depth, key)
            if type(a.value) not in _ATOMS:     # (nothing in an atom to anchor)
                self.expr(a.value, depth + 1)

    def expr(self, e, depth):
        # Iterative over operator chains, which can be thousands deep.
        stack = [e]
        while stack:
            e = stack.pop()
            t = type(e)     # exact types: syntax nodes have no subclasses
            if t is A.BinOp:
                stack += [e.right, e.left]
            elif t is A.Neg:
                stack.append(e.operand)
            elif t is A.Paren:
                stack.append(e.inner)
            elif t is A.ListExpr:
                key = ("list", id(e))
                self.container(key, self.idx_start(e.span), self.idx_end(e.span))
                for x in e.items:
                    self.anchor(x, self.idx_start(x.span), self.idx_end(x.span), depth, key)
                    self.expr(x, depth + 1)
            elif t is A.Call:
                open_i = self.idx_start(e.func_span) + 1
                self.args(("args", id(e)), open_i, e.args, depth)
                if e.block is not None:
                    rpar = self.matching(open_i)
                    key = ("block", id(e))
                    self.container(key, rpar + 1, self.idx_end(e.span))
                    for p in e.block:
                        self.anchor(p, self.idx_start(p.span), self.idx_end(p.span), depth, key)
                        self.expr(p.pos, depth + 1)
                        self.expr(p.color, depth + 1)

    # ------------------------------------------------------------------ comments
    def attach(self):
        inner: list = []
        for nxt, c in self.comment_toks:
            prev = nxt - 1
            trailing = prev >= 0 and self.toks[prev][_END_LINE] == c.span.line
            if trailing:
                a = self.ends.get(prev)
                if a is not None:
                    b = self._box_for(a.node)
                    if b.trailing is None:
                        b.trailing = c
                        self.force_parent(a.node)
                        continue
                if prev in self.openers and self.openers[prev] not in self.header:
                    key = self.openers[prev]
                    self.header[key] = c
                    self.forced.add(key)
                    continue
            else:
                a = self.starts.get(nxt)
                if a is not None:
                    self._box_for(a.node).leading.append((c, self._blank(c, prev)))
                    self.force_parent(a.node)
                    continue
                if nxt in self.closers or nxt == len(self.toks):
                    key = self.closers.get(nxt, ("file",))
                    self.footer.setdefault(key, []).append((c, self._blank(c, prev)))
                    self.forced.add(key)
                    continue
            inner.append((prev, nxt, c))
        for (prev, nxt, c), host in zip(inner, self.hosts(inner)):
            if host is None:   # pragma: no cover - every token is inside some item
                self.footer.setdefault(("file",), []).append((c, False))
                continue
            self._box_for(host.node).leading.append((c, None))   # None: hoisted, placed last
            self.force_parent(host.node)

    def box(self, node) -> _Box:
        """The comments attached to anchor ``node`` (KeyError: not an anchor)."""
        i = id(node)
        got = self._boxes.get(i)
        if got is not None:
            return got
        if i not in self.start_of:
            raise KeyError(i)
        return _NO_BOX

    def _box_for(self, node) -> _Box:
        """``node``'s box, to attach a comment to."""
        got = self._boxes.get(id(node))
        if got is None:
            got = self._boxes[id(node)] = _Box()
        return got

    def _blank(self, c: A.Comment, prev: int) -> bool:
        """Whether an empty line separates comment ``c`` from what comes before it."""
        if prev < 0:
            k = bisect.bisect_left(self.comment_lines, c.span.line)
            return k > 0 and c.span.line - self.comment_lines[k - 1] > 1
        return c.span.line - self._last_line_before(self.toks[prev][_END_LINE], c.span.line) > 1

    def force_parent(self, node):
        self.forced.add(self.container_of[id(node)])

    def blank_before(self, node, start_line: int) -> bool:
        """Whether an empty line separates ``node`` from the comment or code before it."""
        prev = self.start_of[id(node)] - 1
        last = self._last_line_before(self.toks[prev][_END_LINE] if prev >= 0 else 0, start_line)
        return last > 0 and start_line - last > 1

    def _last_line_before(self, last: int, line: int) -> int:
        """The last line before ``line`` that holds code (``last``) or a comment."""
        k = bisect.bisect_left(self.comment_lines, line)
        if k > 0 and self.comment_lines[k - 1] > last:
            return self.comment_lines[k - 1]
        return last

    def start_line(self, node) -> int:
        """The line anchor ``node``'s first token is on."""
        return self.toks[self.start_of[id(node)]][_LINE]

    # ------------------------------------------------------------------ comment lines
    def leading(self, out: list, node, ind: str, first: bool, top: bool = False):
        """The comments above ``node``, then the blank line before it (if any)."""
        box = self.box(node)
        if first and not box.leading:
            return      # (what the rest does then, without the lists: most anchors have no comments)
        genuine = [(c, b) for c, b in box.leading if b is not None]
        hoisted = [c for c, b in box.leading if b is None]
        for j, (c, blank) in enumerate(genuine):
            if blank and not first and not (top and j == 0):
                out.append("")
            out.append(ind + c.text)
            first = False
        if not top or genuine:
            if not first and self.blank_before(node, self.start_line(node)) and not (top and not genuine):
                out.append("")
        for c in hoisted:
            out.append(ind + c.text)

    def trail(self, box: _Box) -> str:
        return f"  {box.trailing.text}" if box.trailing is not None else ""

    def header_text(self, key) -> str:
        c = self.header.get(key)
        return f"  {c.text}" if c is not None else ""

    def footer_lines(self, out, key, ind, had_children: bool):
        for j, (c, blank) in enumerate(self.footer.get(key, [])):
            if blank and (j > 0 or had_children):
                out.append("")
            out.append(ind + c.text)

    def src(self, span) -> str:
        """Source text of a one-line span, verbatim."""
        return self.lines[span.line - self.base][span.col - 1:span.end_col - 1]

