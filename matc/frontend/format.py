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
of returning anything.  (Where the result holds the text's tokens but for
white space and trailing commas the grammar reads to the same tree, that is
told from the tokens, without parsing the result: parser.same_code.)
"""
from __future__ import annotations

from matc.diagnostics import MatcError, diag
from matc.frontend import ast as A
from matc.frontend.format_expr import INDENT, MATRIX_ITEMS, WIDTH, ExprLayout

__all__ = ["INDENT", "MATRIX_ITEMS", "WIDTH", "format_source"]


class _Layout(ExprLayout):
    """A whole file: its items, a material's members, the comments between them."""

    def render(self) -> str:
        out: list[str] = []
        items = self.module.items
        for k, item in enumerate(items):
            box = self.box(item)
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
        box = self.box(item)
        genuine = [b for _, b in box.leading if b is not None]
        if genuine:
            return genuine[0]
        return self.blank_before(item, self.start_line(item))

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
            out.append(text + self.trail(self.box(mem)))
        self.footer_lines(out, key, INDENT, bool(m.members))
        out.append("}")
        return "\n".join(out)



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


def _format(text: str, path: str, chunks=None, parsed=None, tree: bool = True, line: int = 1, lexed=None):
    """(the layout, its parse); ``parsed``: the parse of ``text``, where the
    caller has it, its lines counted from ``line`` (where the text starts
    in its file; a parse of the layout counts from 1), and ``lexed``, where
    the caller has them, the tokens a clean parse kept of the lines ``text``
    holds; ``tree``: False where the caller does not need the
    layout's parse (then it may be None)."""
    from matc.frontend.parser import parse, same_code
    from matc.frontend.chunks import parse_chunked

    def parse_of(t: str, cache, kept=None):
        return parse(t, path, kept=kept) if cache is None else parse_chunked(t, path, cache)
    kept: list = []     # the text's tokens, which same_code then need not lex again
    module, diags = parse_of(text, chunks and chunks[0], kept) if parsed is None else (parsed, [])
    if diags or module is None:
        raise MatcError(diags or [diag("E100", f"{path} cannot be parsed")])
    kept = kept if kept and line == 1 else lexed     # a parse here counted lines from 1
    try:
        lay = _Layout(text, module, line, kept or None)
        lay.collect()
        lay.attach()
        result = lay.render()
    except (KeyError, AssertionError, IndexError):
        # The tree and the token stream disagree about where something is (the
        # parser's contextual lexer splits what the plain lexer reads as one token).
        raise MatcError([diag("E901", f"matc fmt cannot lay out {path}: its tokens are ambiguous "
                                      "(is a keyword run together with a name?); the file is left as it is")])
    if result == text:
        # what was given is its own layout (most of an edited document is): the
        # layout parses to the same tree and comments, being the same text
        return result, module
    if not tree and same_code(text, result, commas=True, lexed=(kept, module.comments) if kept else None):
        # the layout holds the same tokens as the text (only white space
        # moved, and trailing commas that the grammar reads to the same
        # tree): it parses to the same tree, and lexing it is cheaper than
        # parsing it and comparing the trees
        return result, None
    module2, diags2 = parse_of(result, chunks and chunks[1])
    same = (not diags2 and module2 is not None
            and _shape(module.items, []) == _shape(module2.items, [])
            and sorted(c.text.rstrip() for c in module.comments) == sorted(c.text for c in module2.comments))
    if not same:
        raise MatcError([diag("E901", f"matc fmt could not lay out {path} without changing it; "
                                      "the file is left as it is (please report this)")])
    return result, module2


def format_source(text: str, path: str = "<input>", chunks=None) -> str:
    """``text`` in the canonical layout.  Raises MatcError (with the syntax
    diagnostics) when it does not parse: fmt never guesses.  ``chunks``: two
    matc.frontend.chunks.ChunkCache, for the text and for the result (an
    editor's document formatted again after an edit re-parses only what changed)."""
    from matc.system.deep import run_deep_for
    text = text.replace("\r\n", "\n")
    return run_deep_for(text, _format, text, path, chunks, tree=False)[0]


def format_parsed(text: str, path: str = "<input>", chunks=None):
    """(``text`` in the canonical layout, the parse of that layout): the
    formatter checks its layout by parsing it, and a caller that goes on to
    compile the layout (matc import) lowers that parse instead of a third."""
    from matc.system.deep import run_deep_for
    text = text.replace("\r\n", "\n")
    return run_deep_for(text, _format, text, path, chunks)
