"""The canonical layout of matc source (``matc fmt``).

Works from the parse tree, so that the layout is the same whatever the input's
was, and keeps every comment.  The rules:

* four spaces per level, up to 16 levels (deeper stays at 64 columns, so the
  output is linear in the input); one blank line between top-level items (imports stay
  together); within a material or ramp block a blank line in the source
  survives as one blank line, more collapse to one;
* ``a = b + c``, ``f(x, k: v)``: one space around binary operators and ``=``,
  after commas and colons, none inside brackets;
* a call (or output, or list) that does not fit in 100 columns, or that has
  a comment inside it, is broken one argument per line with a trailing comma;
  a broken 16-number list (a matrix) is written as four rows of four;
* a ramp block always has one point per line;
* token texts (numbers, colours, strings, parentheses) are kept as written,
  so the compiled graph cannot change.

Comments: an own-line comment goes with the construct that follows it (or, at
the end of a block, stays at the end of the block); a comment after code on
the same line stays after that construct.  A comment inside something that
is never broken (an operator chain, a parameter list) moves to its own line
above the enclosing binding, argument or point.  All of this is idempotent.

``format_source`` checks its own work: the result must parse to the same tree
(ignoring positions) with the same comments, or it raises MatcError instead
of returning anything.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.frontend import ast as A

WIDTH = 100
MATRIX_ITEMS = 16
INDENT = "    "


@dataclass
class _Tok:
    value: str
    type: str
    line: int
    col: int
    end_line: int
    end_col: int


@dataclass
class _Anchor:
    node: object
    start: int            # token index of the first token
    end: int              # token index of the last token (its comma included)
    depth: int


@dataclass
class _Box:
    """Comments attached to one anchor or container."""
    leading: list = field(default_factory=list)    # (comment, blank_before)
    trailing: Optional[A.Comment] = None
    blank_before: bool = False


class _Layout:
    def __init__(self, text: str, module: A.Module):
        self.text = text
        self.module = module
        self.lines = text.split("\n")
        self.toks: list[_Tok] = []
        self.comment_toks: list[tuple[int, A.Comment]] = []   # (index of the next code token, comment)
        self._lex()
        self.start_at = {(t.line, t.col): i for i, t in enumerate(self.toks)}
        self.end_at = {(t.end_line, t.end_col): i for i, t in enumerate(self.toks)}
        self.anchors: list[_Anchor] = []
        self.starts: dict[int, list] = {}
        self.ends: dict[int, list] = {}
        self.openers: dict[int, tuple] = {}    # token index -> container key
        self.closers: dict[int, tuple] = {}
        self.box: dict[int, _Box] = {}          # id(anchor node) -> box
        self.header: dict[tuple, A.Comment] = {}
        self.footer: dict[tuple, list] = {}     # container key -> [(comment, blank_before)]
        self.forced: set = set()               # container keys that must be broken
        self.children: dict[tuple, list] = {}   # container key -> child nodes, in order
        self.container_of: dict[int, tuple] = {}   # id(anchor node) -> its container key
        self.flat_cache: dict[int, Optional[str]] = {}
        self.start_of: dict[int, int] = {}
        self.match_of: Optional[dict[int, int]] = None   # bracket token index -> its closer
        self.comment_lines = sorted(c.span.line for _, c in self.comment_toks)

    # ------------------------------------------------------------------ tokens
    def _lex(self):
        from matc.frontend.parser import _parser
        pending: list[A.Comment] = []
        for tok in _parser().lex(self.text, dont_ignore=True):
            if tok.type == "WS":
                continue
            if tok.type == "COMMENT":
                pending.append(A.Comment(str(tok).rstrip(), _span(tok)))
                continue
            for c in pending:
                self.comment_toks.append((len(self.toks), c))
            pending = []
            self.toks.append(_Tok(str(tok), tok.type, tok.line, tok.column, tok.end_line, tok.end_column))
        for c in pending:
            self.comment_toks.append((len(self.toks), c))

    def idx_start(self, span) -> int:
        return self.start_at[(span.line, span.col)]

    def idx_end(self, span) -> int:
        return self.end_at[(span.end_line, span.end_col)]

    def matching(self, i: int) -> int:
        """The index of the bracket that closes the one at token ``i``."""
        if self.match_of is None:
            self.match_of, open_at = {}, []
            for j, t in enumerate(self.toks):
                if t.type == "STRING":
                    continue
                if t.value in ("(", "[", "{"):
                    open_at.append(j)
                elif t.value in (")", "]", "}"):
                    if not open_at:
                        raise AssertionError("unbalanced brackets")
                    self.match_of[open_at.pop()] = j
        if i not in self.match_of:
            raise AssertionError("unbalanced brackets")
        return self.match_of[i]

    # ------------------------------------------------------------------ the tree's anchors
    def anchor(self, node, start: int, end: int, depth: int, container: tuple):
        if end + 1 < len(self.toks) and self.toks[end + 1].value == "," and self.toks[end + 1].type == "COMMA":
            end += 1
        a = _Anchor(node, start, end, depth)
        self.anchors.append(a)
        self.starts.setdefault(start, []).append(a)
        self.ends.setdefault(end, []).append(a)
        self.box[id(node)] = _Box()
        self.start_of[id(node)] = start
        self.container_of[id(node)] = container
        self.children.setdefault(container, []).append(node)

    def container(self, key: tuple, open_i: int, close_i: int):
        self.openers[open_i] = key
        self.closers[close_i] = key
        self.children.setdefault(key, [])

    def collect(self):
        file_key = ("file",)
        self.children[file_key] = []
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
        for a in args:
            self.anchor(a, self.idx_start(a.span), self.idx_end(a.span), depth, key)
            self.expr(a.value, depth + 1)

    def expr(self, e, depth):
        # Iterative over operator chains, which can be thousands deep.
        stack = [e]
        while stack:
            e = stack.pop()
            if isinstance(e, A.BinOp):
                stack += [e.right, e.left]
            elif isinstance(e, A.Neg):
                stack.append(e.operand)
            elif isinstance(e, A.Paren):
                stack.append(e.inner)
            elif isinstance(e, A.ListExpr):
                key = ("list", id(e))
                self.container(key, self.idx_start(e.span), self.idx_end(e.span))
                for x in e.items:
                    self.anchor(x, self.idx_start(x.span), self.idx_end(x.span), depth, key)
                    self.expr(x, depth + 1)
            elif isinstance(e, A.Call):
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
            trailing = prev >= 0 and self.toks[prev].end_line == c.span.line
            if trailing:
                got = self.ends.get(prev)
                if got:
                    a = min(got, key=lambda a: a.depth)
                    b = self.box[id(a.node)]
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
                got = self.starts.get(nxt)
                if got:
                    a = min(got, key=lambda a: a.depth)
                    self.box[id(a.node)].leading.append((c, self._blank(c, prev)))
                    self.force_parent(a.node)
                    continue
                if nxt in self.closers or nxt == len(self.toks):
                    key = self.closers.get(nxt, ("file",))
                    self.footer.setdefault(key, []).append((c, self._blank(c, prev)))
                    self.forced.add(key)
                    continue
            inner.append((prev, nxt, c))
        for prev, nxt, c in inner:
            host = None
            for a in self.anchors:
                if a.start <= prev and nxt <= a.end and (host is None or a.depth > host.depth):
                    host = a
            if host is None:   # pragma: no cover - every token is inside some item
                self.footer.setdefault(("file",), []).append((c, False))
                continue
            self.box[id(host.node)].leading.append((c, None))   # None: hoisted, placed last
            self.force_parent(host.node)

    def _blank(self, c: A.Comment, prev: int) -> bool:
        """Whether an empty line separates comment ``c`` from what comes before it."""
        if prev < 0:
            k = bisect.bisect_left(self.comment_lines, c.span.line)
            return k > 0 and c.span.line - self.comment_lines[k - 1] > 1
        return c.span.line - self._last_line_before(self.toks[prev].end_line, c.span.line) > 1

    def force_parent(self, node):
        self.forced.add(self.container_of[id(node)])

    def blank_before(self, node, start_line: int) -> bool:
        """Whether an empty line separates ``node`` from the comment or code before it."""
        prev = self.start_of[id(node)] - 1
        last = self._last_line_before(self.toks[prev].end_line if prev >= 0 else 0, start_line)
        return last > 0 and start_line - last > 1

    def _last_line_before(self, last: int, line: int) -> int:
        """The last line before ``line`` that holds code (``last``) or a comment."""
        k = bisect.bisect_left(self.comment_lines, line)
        if k > 0 and self.comment_lines[k - 1] > last:
            return self.comment_lines[k - 1]
        return last

    def _start_idx(self, node) -> int:
        return self.start_of[id(node)]

    # ------------------------------------------------------------------ rendering
    def render(self) -> str:
        out: list[str] = []
        items = self.module.items
        for k, item in enumerate(items):
            box = self.box[id(item)]
            if k > 0:
                both_imports = isinstance(item, A.ImportDecl) and isinstance(items[k - 1], A.ImportDecl)
                if not both_imports or self._item_blank(item):
                    out.append("")
            self.leading(out, item, "", first=(k == 0), top=True)
            text = self.item(item)
            out.append(text + self.trail(box))
        for j, (c, blank) in enumerate(self.footer.get(("file",), [])):
            if blank and out and (j > 0 or items):
                out.append("")
            out.append(c.text)
        return "\n".join(out).rstrip("\n") + "\n" if out else ""

    def _item_blank(self, item) -> bool:
        box = self.box[id(item)]
        genuine = [b for _, b in box.leading if b is not None]
        if genuine:
            return genuine[0]
        tok = self.toks[self._start_idx(item)]
        return self.blank_before(item, tok.line)

    def leading(self, out: list, node, ind: str, first: bool, top: bool = False):
        """The comments above ``node``, then the blank line before it (if any)."""
        box = self.box[id(node)]
        genuine = [(c, b) for c, b in box.leading if b is not None]
        hoisted = [c for c, b in box.leading if b is None]
        for j, (c, blank) in enumerate(genuine):
            if blank and not first and not (top and j == 0):
                out.append("")
            out.append(ind + c.text)
            first = False
        if not top or genuine:
            tok = self.toks[self._start_idx(node)]
            if not first and self.blank_before(node, tok.line) and not (top and not genuine):
                out.append("")
        for c in hoisted:
            out.append(ind + c.text)

    def trail(self, box: _Box) -> str:
        return f"  {box.trailing.text}" if box.trailing is not None else ""

    def item(self, item) -> str:
        if isinstance(item, A.ImportDecl):
            return f"import {self.src(item.span)}"
        if isinstance(item, A.FnDecl):
            head = f"fn {item.name}({', '.join(n for n, _ in item.params)}) = "
            return head + self.expr_text(item.body, "", len(head))
        return self.material(item)

    def material(self, m: A.MaterialDecl) -> str:
        key = ("body", id(m))
        head = f"material {m.name} {{"
        if not m.members and key not in self.forced:
            return head + "}"
        out = [head + self.header_text(key)]
        for k, mem in enumerate(m.members):
            self.leading(out, mem, INDENT, first=(k == 0))
            if isinstance(mem, A.Binding):
                prefix = f"{mem.name} = "
                text = INDENT + prefix + self.expr_text(mem.expr, INDENT, len(INDENT) + len(prefix))
            else:
                prefix = f"output {mem.label}"
                text = INDENT + prefix + self.args_text(("args", id(mem)), mem.args, INDENT,
                                                         len(INDENT) + len(prefix))
            out.append(text + self.trail(self.box[id(mem)]))
        self.footer_lines(out, key, INDENT, bool(m.members))
        out.append("}")
        return "\n".join(out)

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
        return self.lines[span.line - 1][span.col - 1:span.end_col - 1]

    # -- expressions
    # Linear in the input, however deep it nests: flat widths are computed once
    # per node, bottom-up and without recursion; a node's flat text is built
    # only where it is written, by one pass over its subtree; and everything is
    # written into one _Writer, so no text is ever copied into its parent's.
    # Indentation stops growing at MAX_INDENT, so the output is linear too
    # (1,000 levels at four spaces each would otherwise be 2 MB of spaces).

    def flat_len(self, e) -> Optional[int]:
        """The width of ``e`` on one line, or None where it cannot be on one
        line (a comment inside, a ramp block with points, a matrix)."""
        memo = self.flat_cache
        if id(e) in memo:
            return memo[id(e)]
        stack = [(e, False)]
        while stack:
            x, kids_done = stack.pop()
            if id(x) in memo:
                continue
            if kids_done:
                memo[id(x)] = self._len_of(x)
                continue
            stack.append((x, True))
            stack.extend((k, False) for k in self._flat_kids(x) if id(k) not in memo)
        return memo[id(e)]

    def _breakable(self, e) -> bool:
        """Whether ``e`` can never be written on one line."""
        if isinstance(e, A.ListExpr):
            return ("list", id(e)) in self.forced or len(e.items) == MATRIX_ITEMS
        if isinstance(e, A.Call):
            return ("args", id(e)) in self.forced or (
                e.block is not None and (bool(e.block) or ("block", id(e)) in self.forced))
        return False

    def _flat_kids(self, e) -> list:
        if isinstance(e, A.Paren):
            return [e.inner]
        if isinstance(e, A.Neg):
            return [e.operand]
        if isinstance(e, A.BinOp):
            return [e.left, e.right]
        if self._breakable(e):
            return []
        if isinstance(e, A.ListExpr):
            return e.items
        if isinstance(e, A.Call):
            return [a.value for a in e.args]
        return []

    def _len_of(self, e) -> Optional[int]:
        """flat_len of ``e``, its children's already known."""
        memo = self.flat_cache
        if isinstance(e, (A.Number, A.HexColor)):
            return len(e.text)
        if isinstance(e, A.String):
            return e.span.end_col - e.span.col
        if isinstance(e, A.Name):
            return len(e.id)
        if self._breakable(e):
            return None
        if isinstance(e, (A.Paren, A.Neg, A.BinOp, A.ListExpr, A.Call)):
            kids = [memo[id(k)] for k in self._flat_kids(e)]
            if any(k is None for k in kids):
                return None
            if isinstance(e, A.Paren):
                return kids[0] + 2
            if isinstance(e, A.Neg):
                return kids[0] + 1
            if isinstance(e, A.BinOp):
                return kids[0] + kids[1] + len(e.op) + 2
            commas = 2 * max(len(kids) - 1, 0)
            if isinstance(e, A.ListExpr):
                return 2 + sum(kids) + commas
            keywords = sum(len(a.keyword) + 2 for a in e.args if a.keyword)
            return len(e.func) + 2 + sum(kids) + commas + keywords + (3 if e.block is not None else 0)
        raise AssertionError(type(e))

    def arg_flat_len(self, a: A.Arg) -> Optional[int]:
        n = self.flat_len(a.value)
        return None if n is None else n + (len(a.keyword) + 2 if a.keyword else 0)

    def flat(self, e) -> str:
        """``e`` on one line (flat_len(e) must not be None), in one pass."""
        out: list[str] = []
        stack: list = [e]
        while stack:
            x = stack.pop()
            if isinstance(x, str):
                out.append(x)
            elif isinstance(x, (A.Number, A.HexColor)):
                out.append(x.text)
            elif isinstance(x, A.String):
                out.append(self.src(x.span))
            elif isinstance(x, A.Name):
                out.append(x.id)
            elif isinstance(x, A.Paren):
                stack += [")", x.inner, "("]
            elif isinstance(x, A.Neg):
                stack += [x.operand, "-"]
            elif isinstance(x, A.BinOp):
                stack += [x.right, f" {x.op} ", x.left]
            elif isinstance(x, A.Arg):
                stack.append(x.value)
                if x.keyword:
                    stack.append(f"{x.keyword}: ")
            else:
                items = x.items if isinstance(x, A.ListExpr) else x.args
                opener, closer = ("[", "]") if isinstance(x, A.ListExpr) else (x.func + "(", ")")
                if isinstance(x, A.Call) and x.block is not None:
                    closer += " {}"
                stack.append(closer)
                for k in range(len(items) - 1, -1, -1):
                    stack.append(items[k])
                    if k:
                        stack.append(", ")
                stack.append(opener)
        return "".join(out)

    def arg_flat(self, a: A.Arg) -> str:
        return self.flat(a)

    def expr_text(self, e, ind: str, col: int) -> str:
        """``e`` laid out from column ``col``, continuation lines indented from ``ind``."""
        w = _Writer(col)
        self.write_expr(e, ind, w)
        return w.text()

    def args_text(self, key, args, ind: str, col: int) -> str:
        w = _Writer(col)
        self.write_args(key, args, ind, w)
        return w.text()

    def write_expr(self, e, ind: str, w: "_Writer"):
        n = self.flat_len(e)
        if n is not None and w.col + n <= WIDTH:
            w.write(self.flat(e))
        elif isinstance(e, A.Paren):
            w.write("(")
            self.write_expr(e.inner, ind, w)
            w.write(")")
        elif isinstance(e, A.Neg):
            w.write("-")
            self.write_expr(e.operand, ind, w)
        elif isinstance(e, A.BinOp):
            spine, x = [], e
            while isinstance(x, A.BinOp):
                spine.append(x)
                x = x.left
            self.write_expr(x, ind, w)
            for b in reversed(spine):
                w.write(f" {b.op} ")
                self.write_expr(b.right, ind, w)
        elif isinstance(e, A.ListExpr):
            self.write_list(e, ind, w)
        elif isinstance(e, A.Call):
            w.write(e.func)
            self.write_args(("args", id(e)), e.args, ind, w)
            if e.block is not None:
                w.write(" ")
                self.write_block(e, ind, w)
        else:
            w.write(self.flat(e))   # atoms always have a flat form

    def write_args(self, key, args, ind: str, w: "_Writer"):
        if key not in self.forced:
            lens = [self.arg_flat_len(a) for a in args]
            if all(n is not None for n in lens) and w.col + 2 + sum(lens) + 2 * max(len(args) - 1, 0) <= WIDTH:
                w.write("(" + ", ".join(self.arg_flat(a) for a in args) + ")")
                return
        if not args and key not in self.header and not self.footer.get(key):
            w.write("()")
            return
        if self.hug(key, args, ind, w):
            return
        inner = _deeper(ind)
        w.write("(" + self.header_text(key))
        for a in args:
            w.lines(self.leading, a, inner, first=True)
            prefix = f"{a.keyword}: " if a.keyword else ""
            w.newline(inner + prefix)
            self.write_expr(a.value, inner, w)
            w.write("," + self.trail(self.box[id(a)]))
        w.lines(self.footer_lines, key, inner, False)
        w.newline(ind + ")")

    def hug(self, key, args, ind: str, w: "_Writer") -> bool:
        """``f(a, [`` rows ``])``: a call whose last argument is a list, with
        everything else on the first line.  Whether it wrote that."""
        if not args:
            return False
        last = args[-1]
        if key in self.forced or not isinstance(last.value, A.ListExpr) \
                or self.box[id(last)].leading or self.box[id(last)].trailing:
            return False
        lens = [self.arg_flat_len(a) for a in args[:-1]]
        if any(n is None for n in lens):
            return False
        kw = f"{last.keyword}: " if last.keyword else ""
        if w.col + 1 + sum(n + 2 for n in lens) + len(kw) + 1 > WIDTH:
            return False
        w.write("(" + "".join(self.arg_flat(a) + ", " for a in args[:-1]) + kw)
        self.write_list(last.value, ind, w)
        w.write(")")
        return True

    def write_list(self, e: A.ListExpr, ind: str, w: "_Writer"):
        key = ("list", id(e))
        inner = _deeper(ind)
        w.write("[" + self.header_text(key))
        has_comments = any(self.box[id(x)].leading or self.box[id(x)].trailing for x in e.items)
        flat = [self.flat_len(x) is not None for x in e.items]
        if len(e.items) == MATRIX_ITEMS and not has_comments and all(flat):
            for r in range(4):
                w.newline(inner + ", ".join(self.flat(x) for x in e.items[4 * r:4 * r + 4]) + ",")
        else:
            for x in e.items:
                w.lines(self.leading, x, inner, first=True)
                w.newline(inner)
                self.write_expr(x, inner, w)
                w.write("," + self.trail(self.box[id(x)]))
        w.lines(self.footer_lines, key, inner, False)
        w.newline(ind + "]")

    def write_block(self, e: A.Call, ind: str, w: "_Writer"):
        key = ("block", id(e))
        if not e.block and key not in self.forced:
            w.write("{}")
            return
        inner = _deeper(ind)
        w.write("{" + self.header_text(key))
        for k, p in enumerate(e.block):
            w.lines(self.leading, p, inner, first=(k == 0))
            w.newline(inner)
            self.write_expr(p.pos, inner, w)
            w.write(": ")
            self.write_expr(p.color, inner, w)
            w.write(self.trail(self.box[id(p)]))
        w.lines(self.footer_lines, key, inner, bool(e.block))
        w.newline(ind + "}")


# Indentation deeper than this (16 levels) is not indented further.
MAX_INDENT = 16 * len(INDENT)


def _deeper(ind: str) -> str:
    return ind + INDENT if len(ind) < MAX_INDENT else ind


class _Writer:
    """Text written piece by piece, knowing the column it has reached."""

    def __init__(self, col: int):
        self.parts: list[str] = []
        self.col = col

    def write(self, s: str):
        self.parts.append(s)
        nl = s.rfind("\n")
        self.col = self.col + len(s) if nl < 0 else len(s) - nl - 1

    def newline(self, s: str = ""):
        self.parts.append("\n" + s)
        self.col = len(s)

    def lines(self, fill, *args, **kw):
        """Each line that ``fill(out, *args)`` appends to a list, as its own line."""
        out: list[str] = []
        fill(out, *args, **kw)
        for line in out:
            self.newline(line)

    def text(self) -> str:
        return "".join(self.parts)


def _span(tok):
    from matc.ir.fragments import Span
    return Span("", tok.line, tok.column, tok.end_line, tok.end_column)


# --------------------------------------------------------------------------- checking


def _shape(e, out: list):
    """A flat, position-free description of a tree, for comparing two parses."""
    stack = [e]
    while stack:
        x = stack.pop()
        if isinstance(x, list):
            out.append(("list", len(x)))
            stack.extend(reversed(x))
            continue
        if x is None:
            out.append(None)
            continue
        t = type(x).__name__
        if isinstance(x, A.Number):
            out.append((t, x.text))
        elif isinstance(x, A.HexColor):
            out.append((t, x.text))
        elif isinstance(x, A.String):
            out.append((t, x.value))
        elif isinstance(x, A.Name):
            out.append((t, x.id))
        elif isinstance(x, A.BinOp):
            out.append((t, x.op))
            stack += [x.right, x.left]
        elif isinstance(x, (A.Neg,)):
            out.append((t,))
            stack.append(x.operand)
        elif isinstance(x, A.Paren):
            out.append((t,))
            stack.append(x.inner)
        elif isinstance(x, A.ListExpr):
            out.append((t,))
            stack.append(x.items)
        elif isinstance(x, A.Call):
            out.append((t, x.func, x.block is None))
            stack += [x.block or [], x.args]
        elif isinstance(x, A.Arg):
            out.append((t, x.keyword))
            stack.append(x.value)
        elif isinstance(x, A.RampPointExpr):
            out.append((t,))
            stack += [x.color, x.pos]
        elif isinstance(x, A.Binding):
            out.append((t, x.name))
            stack.append(x.expr)
        elif isinstance(x, A.OutputDecl):
            out.append((t, x.label))
            stack.append(x.args)
        elif isinstance(x, A.MaterialDecl):
            out.append((t, x.name))
            stack.append(x.members)
        elif isinstance(x, A.FnDecl):
            out.append((t, x.name, tuple(n for n, _ in x.params)))
            stack.append(x.body)
        elif isinstance(x, A.ImportDecl):
            out.append((t, x.path))
        else:   # pragma: no cover
            raise AssertionError(t)
    return out


def _format(text: str, path: str) -> str:
    from matc.frontend.parser import parse
    module, diags = parse(text, path)
    if diags or module is None:
        raise MatcError(diags or [diag("E100", f"{path} cannot be parsed")])
    try:
        lay = _Layout(text, module)
        lay.collect()
        lay.attach()
        result = lay.render()
    except (KeyError, AssertionError, IndexError):
        # The tree and the token stream disagree about where something is (the
        # parser's contextual lexer splits what the plain lexer reads as one token).
        raise MatcError([diag("E901", f"matc fmt cannot lay out {path}: its tokens are ambiguous "
                                      "(is a keyword run together with a name?); the file is left as it is")])
    module2, diags2 = parse(result, path)
    same = (not diags2 and module2 is not None
            and _shape(module.items, []) == _shape(module2.items, [])
            and sorted(c.text.rstrip() for c in module.comments) == sorted(c.text for c in module2.comments))
    if not same:
        raise MatcError([diag("E901", f"matc fmt could not lay out {path} without changing it; "
                                      "the file is left as it is (please report this)")])
    return result


def format_source(text: str, path: str = "<input>") -> str:
    """``text`` in the canonical layout.  Raises MatcError (with the syntax
    diagnostics) when it does not parse: fmt never guesses."""
    from matc.system.deep import run_deep
    text = text.replace("\r\n", "\n")
    return run_deep(_format, text, path)
