"""Laying out expressions for matc fmt (matc.frontend.format): a node on one
line where it fits in WIDTH columns and holds no comment, else broken one
argument, entry or ramp point per line."""
from __future__ import annotations

from typing import Optional

from matc.frontend import ast as A
from matc.frontend.format_comments import CommentPlacement

WIDTH = 100
MATRIX_ITEMS = 16
INDENT = "    "
_UNKNOWN = object()     # a node's flat width not yet known (None: it has none)


class ExprLayout(CommentPlacement):
    """Expressions, argument lists, lists and ramp blocks written into a _Writer."""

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
        got = memo.get(id(e), _UNKNOWN)
        if got is not _UNKNOWN:
            return got
        # (node, None) on first sight, (node, its children) once they are pushed;
        # exact types, not isinstance chains: this runs for every node of a file
        stack: list = [(e, None)]
        pop, push = stack.pop, stack.append
        while stack:
            x, kids = pop()
            if kids is not None:
                memo[id(x)] = self._len_of(x, [memo[id(k)] for k in kids])
                continue
            t = type(x)
            if t is A.Name:
                memo[id(x)] = len(x.id)
            elif t is A.Number or t is A.HexColor:
                memo[id(x)] = len(x.text)
            elif t is A.String:
                memo[id(x)] = x.span.end_col - x.span.col
            elif id(x) not in memo:
                kids = self._flat_kids(x, t)
                if kids is None:
                    memo[id(x)] = None
                    continue
                push((x, kids))
                for k in kids:
                    if id(k) not in memo:
                        push((k, None))
        return memo[id(e)]

    def _breakable(self, e) -> bool:
        """Whether ``e`` can never be written on one line."""
        if isinstance(e, A.ListExpr):
            return ("list", id(e)) in self.forced or len(e.items) == MATRIX_ITEMS
        if isinstance(e, A.Call):
            return ("args", id(e)) in self.forced or (
                e.block is not None and (bool(e.block) or ("block", id(e)) in self.forced))
        return False

    def _flat_kids(self, e, t):
        """The children of ``e`` (of type ``t``, not an atom) its flat width
        is made of; None where it can never be on one line."""
        if t is A.BinOp:
            return (e.left, e.right)
        if t is A.Paren:
            return (e.inner,)
        if t is A.Neg:
            return (e.operand,)
        if t is not A.ListExpr and t is not A.Call:
            raise AssertionError(t)
        if self._breakable(e):
            return None
        return e.items if t is A.ListExpr else [a.value for a in e.args]

    @staticmethod
    def _len_of(e, kids: list) -> Optional[int]:
        """flat_len of ``e``, from its children's (``kids``)."""
        if None in kids:
            return None
        t = type(e)
        if t is A.BinOp:
            return kids[0] + kids[1] + len(e.op) + 2
        if t is A.Paren:
            return kids[0] + 2
        if t is A.Neg:
            return kids[0] + 1
        commas = 2 * max(len(kids) - 1, 0)
        if t is A.ListExpr:
            return 2 + sum(kids) + commas
        keywords = sum(len(a.keyword) + 2 for a in e.args if a.keyword)
        return len(e.func) + 2 + sum(kids) + commas + keywords + (3 if e.block is not None else 0)

    def arg_flat_len(self, a: A.Arg) -> Optional[int]:
        n = self.flat_len(a.value)
        return None if n is None else n + (len(a.keyword) + 2 if a.keyword else 0)

    def flat(self, e) -> str:
        """``e`` on one line (flat_len(e) must not be None), in one pass."""
        out: list[str] = []
        stack: list = [e]
        pop, push, write = stack.pop, stack.append, out.append
        while stack:
            x = pop()
            t = type(x)
            if t is str:
                write(x)
            elif t is A.Name:
                write(x.id)
            elif t is A.Number or t is A.HexColor:
                write(x.text)
            elif t is A.BinOp:
                stack += [x.right, f" {x.op} ", x.left]
            elif t is A.Arg:
                push(x.value)
                if x.keyword:
                    push(f"{x.keyword}: ")
            elif t is A.String:
                write(self.src(x.span))
            elif t is A.Paren:
                stack += [")", x.inner, "("]
            elif t is A.Neg:
                stack += [x.operand, "-"]
            else:
                self._push_items(x, stack)
        return "".join(out)

    @staticmethod
    def _push_items(x, stack: list):
        """A list's or call's brackets and items, onto flat's stack (last first)."""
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
        n = self.flat_cache.get(id(e), _UNKNOWN)
        if n is _UNKNOWN:
            n = self.flat_len(e)
        t = type(e)     # exact types: syntax nodes have no subclasses
        if n is not None and w.col + n <= WIDTH:
            w.write(self.flat(e))
        elif t is A.Call:
            w.write(e.func)
            self.write_args(("args", id(e)), e.args, ind, w)
            if e.block is not None:
                w.write(" ")
                self.write_block(e, ind, w)
        elif t is A.Paren:
            w.write("(")
            self.write_expr(e.inner, ind, w)
            w.write(")")
        elif t is A.Neg:
            w.write("-")
            self.write_expr(e.operand, ind, w)
        elif t is A.BinOp:
            spine, x = [], e
            while isinstance(x, A.BinOp):
                spine.append(x)
                x = x.left
            self.write_expr(x, ind, w)
            for b in reversed(spine):
                w.write(f" {b.op} ")
                self.write_expr(b.right, ind, w)
        elif t is A.ListExpr:
            self.write_list(e, ind, w)
        else:
            w.write(self.flat(e))   # atoms always have a flat form

    def write_args(self, key, args, ind: str, w: "_Writer"):
        if key not in self.forced and self._fits_flat(args, w.col):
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
            box = self.box(a)
            if box.leading:     # (most have no comments: no lines to ask for)
                w.lines(self.leading, a, inner, first=True)
            w.newline(inner + f"{a.keyword}: " if a.keyword else inner)
            self.write_expr(a.value, inner, w)
            w.write("," + self.trail(box))
        if key in self.footer:
            w.lines(self.footer_lines, key, inner, False)
        w.newline(ind + ")")

    def _fits_flat(self, args, col: int) -> bool:
        """Whether ``(args)`` fits on one line from column ``col``."""
        room = WIDTH - col - 2 - 2 * max(len(args) - 1, 0)
        for a in args:
            n = self.arg_flat_len(a)
            if n is None:
                return False
            room -= n
            if room < 0:
                return False    # (the rest need not be measured)
        return True

    def hug(self, key, args, ind: str, w: "_Writer") -> bool:
        """``f(a, [`` rows ``])``: a call whose last argument is a list, with
        everything else on the first line.  Whether it wrote that."""
        if not args:
            return False
        last = args[-1]
        if key in self.forced or not isinstance(last.value, A.ListExpr) \
                or self.box(last).leading or self.box(last).trailing:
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
        has_comments = any(self.box(x).leading or self.box(x).trailing for x in e.items)
        flat = [self.flat_len(x) is not None for x in e.items]
        if len(e.items) == MATRIX_ITEMS and not has_comments and all(flat):
            for r in range(4):
                w.newline(inner + ", ".join(self.flat(x) for x in e.items[4 * r:4 * r + 4]) + ",")
        else:
            for x in e.items:
                box = self.box(x)
                if box.leading:
                    w.lines(self.leading, x, inner, first=True)
                w.newline(inner)
                self.write_expr(x, inner, w)
                w.write("," + self.trail(box))
        if key in self.footer:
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
            w.write(self.trail(self.box(p)))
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
