"""Source text -> syntax tree, with Lark's LALR parser.

The tree is built by an inline transformer during parsing (``transformer=`` in
LALR mode), so no recursive walk ever runs over Lark's tree: 10,000 nested
parentheses parse without touching Python's recursion limit.

Syntax errors are recovered from, so that ``matc lint`` can report all of them:
at an unexpected token, the parser first tries inserting one closing token
that would let it go on (a forgotten ``)``).  Before that, a token that starts
a binding (``name =``), an output, a material, a function or an import ends
what was broken: the parser closes it with a placeholder operand (ERROR_NAME,
which lowering takes for an error already reported), a missing '=' and the
closing brackets it lacks, and goes on from there.  Otherwise the token is
dropped.  An error
within a few tokens of the previous one is taken for a consequence of it and
not reported.
"""
from __future__ import annotations

import re
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import sys

# Lark uses the third-party `regex` module when it is installed, which costs
# ~30 ms of start-up for nothing this grammar needs; the stdlib `re` is enough.
if "regex" not in sys.modules:
    sys.modules["regex"] = None  # makes `import regex` fail fast inside lark
    try:
        import lark  # noqa: F401
    finally:
        del sys.modules["regex"]

from lark import Lark, Token, Transformer
from lark.lexer import LexerThread
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken
from lark.parsers.lalr_analysis import Shift

from matc.diagnostics import Diagnostic, diag, new_span
from matc.ir.fragments import Span
from matc.limits import MAX_NESTING
from matc.frontend import ast as A
from matc.frontend.ast import ERROR_NAME
from matc.frontend.fast_build import TooDeep, parse_clean
from matc.frontend.fast_parse import Unclean, forget
from matc.srgb import hex_to_linear

GRAMMAR_NAME = "matc.lark"


def grammar_path() -> Path:
    """The grammar, package data in matc/data/grammar/ (its one copy)."""
    p = Path(__file__).resolve().parent.parent / "data" / "grammar" / GRAMMAR_NAME
    if not p.exists():
        raise FileNotFoundError(GRAMMAR_NAME)
    return p


# Human names for terminals in "expected ..." messages.
TOKEN_NAMES = {
    "NAME": "a name", "NUMBER": "a number", "STRING": "a string", "HEXCOLOR": "a #rrggbb colour",
    "PLUS": "'+'", "MINUS": "'-'", "STAR": "'*'", "SLASH": "'/'", "LPAR": "'('", "RPAR": "')'",
    "LSQB": "'['", "RSQB": "']'", "RBRACE": "'}'", "LBRACE": "'{'", "COMMA": "','", "PAREN_AFTER_SPACE": "'('",
    "COLON": "':'", "EQUAL": "'='", "$END": "end of file", "IMPORT": "'import'", "FN": "'fn'",
    "MATERIAL": "'material'", "OUTPUT": "'output'",
}
# Tokens worth inserting to recover, most likely first.
# A NUMBER stands in for a missing operand, as in "(1 + )".
_INSERTABLE = ("RPAR", "RSQB", "RBRACE", "COMMA", "NUMBER", "STRING")
_FILLER = {"NUMBER": "0", "STRING": '""'}


class _Build(Transformer):
    """Builds matc.frontend.ast nodes; ``file`` is set before each parse
    (each _Parser has one of its own)."""

    file = "<input>"

    def _sp(self, tok) -> Span:
        return new_span(self.file, tok.line, tok.column, tok.end_line, tok.end_column)

    def span_of(self, x) -> Span:
        return x.span if hasattr(x, "span") else self._sp(x)

    def _join(self, first, last) -> Span:
        return A.join(self.span_of(first), self.span_of(last))

    # -- declarations
    def start(self, items):
        return list(items)

    def import_decl(self, c):
        s = c[0]
        return A.ImportDecl(_unquote(s), self._sp(s))

    def fn_decl(self, c):
        name, *rest = c
        body = rest[-1]
        params = [(str(p), self._sp(p)) for p in rest[:-1] if p is not None]
        return A.FnDecl(str(name), self._sp(name), params, body, self._join(name, body))

    def material_decl(self, c):
        name, *members, rbrace = c
        return A.MaterialDecl(str(name), self._sp(name), members, self._join(name, rbrace))

    def binding(self, c):
        name, expr = c
        return A.Binding(str(name), self._sp(name), expr, self._join(name, expr))

    def output_decl(self, c):
        label, *args, rpar = c
        return A.OutputDecl(str(label), self._sp(label), [a for a in args if a is not None],
                            self._join(label, rpar))

    # -- expressions
    def binop(self, c):
        left, op, right = c
        return A.BinOp(str(op), left, right, self._join(left, right), self._sp(op))

    def neg(self, c):
        op, operand = c
        return A.Neg(operand, self._join(op, operand))

    def number(self, c):
        t = c[0]
        return A.Number(float(t), str(t), self._sp(t))

    def hexcolor(self, c):
        t = c[0]
        return A.HexColor(hex_to_linear(str(t)[1:]), str(t), self._sp(t))

    def string(self, c):
        return A.String(_unquote(c[0]), self._sp(c[0]))

    def name(self, c):
        return A.Name(str(c[0]), self._sp(c[0]))

    def paren(self, c):
        lpar, inner, rpar = c
        return A.Paren(inner, self._join(lpar, rpar))

    def list(self, c):
        lsqb, *items, rsqb = c
        return A.ListExpr([i for i in items if i is not None], self._join(lsqb, rsqb))

    def call(self, c):
        name, lpar, *rest = c
        block = rest.pop() if rest and (rest[-1] is None or isinstance(rest[-1], tuple)) else None
        rpar = rest.pop()
        args = [a for a in rest if a is not None]
        end = block[1] if block else rpar
        return A.Call(str(name), self._sp(name), args, block[0] if block else None, self._join(name, end))

    def arg(self, c):
        return A.Arg(None, c[0], self.span_of(c[0]))

    def kwarg(self, c):
        kw, value = c
        return A.Arg(str(kw), value, self._join(kw, value), self._sp(kw))

    def ramp_block(self, c):
        *points, rbrace = c
        return (points, rbrace)

    def ramp_point(self, c):
        pos, color = c
        return A.RampPointExpr(pos, color, self._join(pos, color))


def _unquote(tok) -> str:
    s = str(tok)[1:-1]
    return s.replace('\\"', '"').replace("\\\\", "\\")


class _TooDeep(Exception):
    """Raised from the lexer at the token that nests past MAX_NESTING."""

    def __init__(self, tok):
        super().__init__(tok)
        self.tok = tok


class _Nesting:
    """How deep the tokens lexed so far nest: open brackets of every kind plus
    the run of minus signs just before the current token.  Only these grow
    the parser's stack (an operator chain is reduced as it goes), so checking
    them as each token is lexed bounds the parse's memory and refuses a too
    deep input (E109) before any tree is built.  Active only inside parse()
    (each _Parser has one of its own).

    It also tells a ramp point's parenthesised position from a call: directly
    inside a ramp block, a '(' after a name with white space (or a comment)
    between is lexed as PAREN_AFTER_SPACE, which starts a parenthesised
    expression and never a call, so in ``{ -2: inf (-1): 0.25 }`` the second
    point is (-1), not an argument of inf (the manual recommends exactly this
    spelling for a negative position).  Everywhere else, and in a point
    written ``inf(-1)``, a name before '(' calls it, as it always did."""

    OPEN = frozenset({"LPAR", "LSQB", "LBRACE"})
    CLOSE = frozenset({"RPAR", "RSQB", "RBRACE"})
    RAMP = "ramp"               # an open brace right after ')': a ramp block
    # What may lie between a call's ')' and its ramp block's '{'.
    _BLANK = re.compile(r"(?:\s|#[^\n]*)*")

    def __init__(self):
        self.active = False
        self.open: list = []    # the kinds of the brackets open now, innermost last
        self.minus = 0
        self.prev = None        # the previous token watched
        self.text = ""

    def start(self, text: str = ""):     # text: what is parsed (no ramp points told apart without)
        self.active, self.open, self.minus, self.prev, self.text = True, [], 0, None, text

    def starts_point_at(self, text: str, prev_type, prev_end: int, at: int) -> bool:
        """Whether the '(' at ``at``, directly in a ramp block, opens the next
        point's position: it follows ``: NAME`` and white space (a point's
        colour is that name), and what it opens is followed by ':'.  So
        ``0: rgb (1, 0, 0)`` still calls rgb.  ``prev_type``, ``prev_end``:
        the previous token watched (matc.frontend.fast_build asks too)."""
        if prev_type != "COLON" or not _NAME_THEN_SPACE.fullmatch(text, prev_end, at):
            return False
        end = _after_closing(text, at)
        if end is None:
            return False
        end = self._BLANK.match(text, end).end()
        return text[end:end + 1] == ":"

    def blank_between(self, text: str, start: int, end: int) -> bool:
        """Whether only white space and comments lie between ``start`` and
        ``end``: a brace there after a call's ')' opens its ramp block."""
        return self._BLANK.fullmatch(text, start, end) is not None

    def watch(self, tok):
        # Lark calls this for every terminal of _WATCHED but NAME and the
        # keywords (its lexer_callbacks chain them to the last type only), so
        # what comes before a token is read from the text, not from self.prev.
        if not self.active:
            return tok
        t, prev = tok.type, self.prev
        if t == "LPAR" and self.open and self.open[-1] == self.RAMP and prev is not None and \
                self.starts_point_at(self.text, prev.type, prev.end_pos, tok.start_pos):
            tok = Token.new_borrow_pos("PAREN_AFTER_SPACE", tok.value, tok)
        self.prev = tok
        if t == "MINUS":
            self.minus += 1
        else:
            self.minus = 0
            if t in self.OPEN:
                ramp = t == "LBRACE" and prev is not None and prev.type == "RPAR" and \
                    self.blank_between(self.text, prev.end_pos, tok.start_pos)
                self.open.append(self.RAMP if ramp else t)
            elif t in self.CLOSE and self.open:
                self.open.pop()
        if len(self.open) + self.minus > MAX_NESTING:
            raise _TooDeep(tok)
        return tok


_NAME_THEN_SPACE = re.compile(r"\s*[A-Za-z_][A-Za-z0-9_]*(?:\s|#[^\n]*)+")
_HEX_AT = re.compile(r"#[0-9a-fA-F]{6}(?![0-9a-zA-Z_])")


def _after_closing(text: str, at: int):
    """The index after the ')' that closes the bracket opened at ``at``
    (strings, comments and colours skipped as the lexer reads them); None when
    nothing closes it on the way."""
    depth, i, n = 0, at, len(text)
    while i < n:
        c = text[i]
        if c in "([{":
            depth += 1
        elif c in ")]}":
            depth -= 1
            if depth == 0:
                return i + 1 if c == ")" else None
        elif c == '"':
            i += 1
            while i < n and text[i] not in '"\n':
                i += 2 if text[i] == "\\" else 1
        elif c == "#":
            m = _HEX_AT.match(text, i)
            if m:
                i = m.end()
                continue
            eol = text.find("\n", i)
            i = n if eol < 0 else eol
            continue
        i += 1
    return None


# Every terminal but COMMENT (which does not end a run of minus signs).
_WATCHED = ("NAME", "NUMBER", "STRING", "HEXCOLOR", "PLUS", "MINUS", "STAR", "SLASH", "LPAR", "RPAR",
            "LSQB", "RSQB", "LBRACE", "RBRACE", "COMMA", "COLON", "EQUAL", "IMPORT", "FN", "MATERIAL",
            "OUTPUT")
#: How the grammar is analysed into its LALR table.  The table is generated
#: into the package with these (matc/frontend/parser_table.py).
TABLE_OPTIONS = {"parser": "lalr", "lexer": "basic", "maybe_placeholders": True}
TABLE_PATH = Path(__file__).with_name("lalr_table.json")


class _Lines(LexerThread):
    """Lark's lexer thread, with lines counted from ``first_line`` (set by
    parse before each parse, on the subclass of its own that each _Parser
    gives Lark): a declaration parsed on its own gets the line numbers it has
    in its file (matc.frontend.chunks)."""

    first_line = 1

    @classmethod
    def from_text(cls, lexer, text):
        thread = super().from_text(lexer, text)
        thread.state.line_ctr.line = cls.first_line
        return thread


class _Parser:
    """A Lark parser and what its callbacks keep during one parse: the tree
    builder's file, the nesting watch, the comments the lexer skips, the
    first line.  Lark calls them from inside its loop, so they are this
    object's, not the module's: a parse uses a _Parser nobody else is using
    (_in_use), and two threads, or a parse within a parse, never share one.
    The callbacks are bound when Lark is built, so a parse reads no
    context variable per token: as quick as one module-wide parser was."""

    def __init__(self, analyse: bool = False):
        self.builder = _Build()
        self.nesting = _Nesting()
        self.comments: list = []
        self.lines = type("_Lines", (_Lines,), {})
        self.fast = None            # what matc.frontend.fast_build reads of self.lark, once
        comments = self.comments

        def keep_comment(tok):      # a closure, not a bound method: no cycle through self
            comments.append(tok)
            return tok
        self.keep_comment = keep_comment
        kw = dict(transformer=self.builder, propagate_positions=False, _plugins={"LexerThread": self.lines},
                  lexer_callbacks={"COMMENT": keep_comment, **{t: self.nesting.watch for t in _WATCHED}})
        text = grammar_path().read_text(encoding="utf-8")
        self.lark = (None if analyse else _from_table(text, kw)) or Lark(text, **TABLE_OPTIONS, **kw)

    def start(self, text: str, file: str, first_line: int) -> None:
        self.builder.file = file
        self.lines.first_line = first_line
        self.comments.clear()
        self.nesting.start(text)

    def done(self) -> None:
        self.nesting.active = False
        self.comments.clear()       # nothing of this parse stays behind in it


#: The parsers no parse is using now (a few: one per parse running at once,
#: at most _MOST_IDLE kept).  Not state of any parse: each is reset before
#: its next (_Parser.start), so what one parse leaves in it no other reads.
_IDLE: list = []
_MOST_IDLE = 4


@contextmanager
def _in_use():
    """A _Parser for this caller alone, given back afterwards.  list.pop and
    list.append are atomic, so two threads never take the same one; a parse
    that finds none idle builds one (from the packaged table: milliseconds)."""
    try:
        p = _IDLE.pop()
    except IndexError:
        p = _Parser()
    try:
        yield p
    finally:
        p.done()
        if len(_IDLE) < _MOST_IDLE:
            _IDLE.append(p)
        else:
            forget(p.lark)


def lex(text: str, *, partial: bool = False) -> list:
    """Every token of ``text`` as Lark's lexer gives them, white space and
    comments included, lines counted from 1 (the formatter's and the
    language server's tokens).  Raises lark's UnexpectedInput at a character
    no token starts with; ``partial``: the tokens before it instead."""
    from lark.exceptions import UnexpectedInput as Unlexable
    from matc.frontend.fast_parse import lex_all
    with _in_use() as p:
        try:
            return lex_all(p.lark, text)
        except Unclean:
            toks: list = []
            try:
                toks.extend(p.lark.lex(text, dont_ignore=True))
            except Unlexable:
                if not partial:
                    raise
            return toks


def lex_layout(text: str, line: int = 1, code: bool = False) -> list:
    """Every token of ``text`` as lex() gives them, as (type, text, line,
    column, end line, end column) tuples: the formatter's, without a lark
    Token each; lines counted from ``line`` (where the text starts in its file);
    ``code``: all but the white space (comments kept).
    Raises lark's UnexpectedInput as lex() does."""
    from matc.frontend.fast_build import lex_clean, lex_code
    with _in_use() as p:
        try:
            return (lex_code if code else lex_clean)(p, text, line)
        except Unclean:
            d = line - 1
            return [(t.type, str(t), t.line + d, t.column, t.end_line + d, t.end_column)
                    for t in p.lark.lex(text, dont_ignore=True) if not (code and t.type == "WS")]


def same_code(text: str, other: str, commas: bool = False, lexed=None) -> bool:
    """Whether ``other`` holds the tokens ``text`` does, as the parser reads
    them (their types, the nesting watch's retyping included, and their
    texts, in order), and the same comments (trailing blanks aside), ``text``
    parsing cleanly: then ``other`` parses cleanly to the same tree as
    ``text``, positions aside (the parse is a function of that sequence).
    False where that cannot be told this way.  ``commas``: also where they
    differ only by trailing commas of argument lists, parameters and lists
    (which the grammar reads to the same tree: fast_build._same_but_trailing_commas).
    ``lexed``: (the tokens parse kept of ``text``, its module's comments),
    which saves lexing ``text`` again."""
    from matc.frontend.fast_build import same_code as same
    if not commas and text.count(",") != other.count(","):
        return False        # told at once: a layout that adds or drops trailing commas
    with _in_use() as p:
        try:
            return same(p, text, other, commas, lexed)
        except Unclean:
            return False


def _from_table(text: str, kw: dict) -> Optional[Lark]:
    """The parser from the table generated into the package, which saves the
    grammar's analysis at every start (matc/frontend/parser_table.py); None
    when the table is not of this grammar (an edited checkout) or was made by
    another Lark.  Nothing is read from a cache directory: a pickle there
    could be anyone's code, and this table is JSON, read as data."""
    import json
    import lark
    try:
        table = json.loads(TABLE_PATH.read_bytes())
        if table.get("grammar") != text or table.get("lark") != lark.__version__:
            return None
        # JSON keys are strings; Lark numbers its memo entries, tokens and states.
        memo = _int_keyed(table["memo"])
        parse_table = table["data"]["parser"]["parser"]
        parse_table["tokens"] = _int_keyed(parse_table["tokens"])
        parse_table["states"] = {int(s): _int_keyed(a) for s, a in parse_table["states"].items()}
        return Lark._load_from_dict(table["data"], memo, **kw)
    except Exception:       # no table, or a damaged one: the grammar is analysed instead
        return None


def _int_keyed(d: dict) -> dict:
    return {int(k): v for k, v in d.items()}


def _expected(names) -> str:
    names = set(names)
    if {"NAME", "NUMBER", "LPAR"} <= names:   # everything that starts an expression
        names -= {"NAME", "NUMBER", "LPAR", "MINUS", "HEXCOLOR", "STRING", "LSQB", "PAREN_AFTER_SPACE"}
        names.add("an expression")
    names = sorted({TOKEN_NAMES.get(n, n if n == "an expression" else n.lower())
                    for n in names if not n.startswith("__")})
    if not names:
        return ""
    if len(names) > 6:
        return ""
    return "; expected " + (names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1])


def _viable(ip, types) -> bool:
    """Whether the parser would take the tokens ``types`` in turn, found by
    running the LALR table on a view of the state stack: reductions pop from
    the real stack's index and push onto a small overlay, so nothing is copied.
    (lark's ``accepts()`` copies the whole stack per terminal: recovering from
    errors 80,000 brackets deep took minutes.)"""
    conf = ip.parser_state.parse_conf
    states, end_state, stack = conf.states, conf.end_state, ip.parser_state.state_stack
    base, overlay = len(stack), []

    def top():
        return overlay[-1] if overlay else stack[base - 1]

    for t in types:
        while True:
            action = states[top()].get(t)
            if action is None:
                return False
            kind, arg = action
            if kind is Shift:
                overlay.append(arg)
                break
            popped = min(len(arg.expansion), len(overlay))
            del overlay[len(overlay) - popped:]
            base -= len(arg.expansion) - popped
            overlay.append(states[top()][arg.origin.name][1])
            if t == "$END" and overlay[-1] == end_state:
                return True
    return True


def _accepts(ip) -> set[str]:
    """The terminals the parser can take next (as ``accepts()``, without copies)."""
    return {t for t in ip.choices() if t.isupper() and _viable(ip, (t,))}


_STARTS_ITEM = frozenset({"OUTPUT", "MATERIAL", "FN", "IMPORT"})
_CLOSERS = ("RPAR", "RSQB", "RBRACE")
_MOST_FILLERS = 64      # bounds the work per error (brackets nest deeper only in garbage)


def _starts_binding(tok: Token, text: str) -> bool:
    """Whether ``tok`` is a name followed by '=' (comments and blanks between)."""
    if tok.type != "NAME" or tok.end_pos is None:
        return False
    i = tok.end_pos
    while i < len(text):
        if text[i].isspace():
            i += 1
        elif text[i] == "#":
            eol = text.find("\n", i)
            i = len(text) if eol < 0 else eol
        else:
            return text[i] == "="
    return False


def _dry_copy(ip):
    """A copy of the interactive parser to change, without copying the syntax
    tree built so far and without running the tree builder, so the copy shares
    nothing that it could change."""
    import copy as _copy
    trial = ip.copy(deepcopy_values=False)
    conf = _copy.copy(trial.parser_state.parse_conf)
    conf.callbacks = {}
    trial.parser_state.parse_conf = conf
    return trial


def _feeds(ip, tokens) -> bool:
    """Whether ``ip`` takes ``tokens`` now (asked of the table: no copy)."""
    return _viable(ip, [tok.type for tok in tokens])


def _resync(ip, tok: Token, text: str) -> bool:
    """At a token that starts a new binding, output or item, close what is
    broken (see the module's doc) and go on from ``tok``; False (``ip``
    untouched) where that cannot be done."""
    resume = [tok]
    top = ip.parser_state.value_stack
    name_before = tok.type == "EQUAL" and top and isinstance(top[-1], Token) and top[-1].type == "NAME"
    if not name_before and not (tok.type in _STARTS_ITEM or _starts_binding(tok, text)):
        return False                # checked before copying: most errors end here
    trial = _dry_copy(ip)
    stack = trial.parser_state.value_stack
    if name_before:
        # "a = (1 +  b = 2": the name before '=' starts the next binding.
        resume.insert(0, stack[-1])
        trial.parser_state.state_stack.pop()
        stack.pop()
    states = trial.parser_state.parse_conf.parse_table.states
    fillers = []
    for _ in range(_MOST_FILLERS):
        if _feeds(trial, resume):
            break
        here = states[trial.parser_state.position]
        # No placeholder where a member or an item starts: it would read as a new one.
        candidates = ([] if {"OUTPUT", "MATERIAL"} & here.keys() else ["NAME", "EQUAL"]) + list(_CLOSERS)
        for kind in candidates:
            filler = Token.new_borrow_pos(kind, ERROR_NAME if kind == "NAME" else "", resume[0])
            if kind in here and _feeds(trial, [filler]):
                trial.feed_token(filler)
                fillers.append(filler)
                break
        else:
            return False
    else:
        return False
    if tok is not resume[0]:
        ip.parser_state.state_stack.pop()
        ip.parser_state.value_stack.pop()
    for t in fillers + resume:
        ip.feed_token(t)
    return True


def _close_all(ip, at: Span) -> bool:
    """At end of file, insert closing tokens until the parse can finish."""
    # Only what decides is asked of the table ($END, then the fillers in turn
    # up to the first taken), not _accepts' every terminal: 60,000 unclosed
    # brackets asked it 21 times each.
    for _ in range(2 * MAX_NESTING + 10):     # each filler closes a bracket or ends an item
        choices = ip.choices()
        if "$END" in choices and _viable(ip, ("$END",)):
            return True
        for ins in _INSERTABLE:
            if ins != "COMMA" and ins in choices and _viable(ip, (ins,)):
                ip.feed_token(Token(ins, _FILLER.get(ins, ""), 0, at.line, at.col, at.line, at.col))
                break
        else:
            return False
    return False


def _describe(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    return f"'{tok}'"


def _tok_span(file: str, tok: Token, text: str, first_line: int) -> Span:
    if tok.type == "$END" or tok.line is None:
        last = text.count("\n") + first_line
        end = len(text) - text.rfind("\n")
        return Span(file, last, end, last, end + 1)
    return Span(file, tok.line, tok.column, tok.end_line, tok.end_column)


class _Recovery:
    """lark's on_error callback for one parse: reports a syntax error (one
    per spot: errors within 3 characters of the last are one mistake) and
    says whether the parse can go on, after the recovery that lets it."""

    def __init__(self, text: str, file: str, diags: list, first_line: int):
        self.text = text
        self.file = file
        self.diags = diags
        self.first_line = first_line
        self.last_err_pos = -10

    def span(self, tok: Token) -> Span:
        return _tok_span(self.file, tok, self.text, self.first_line)

    def __call__(self, e: UnexpectedInput) -> bool:
        if isinstance(e, UnexpectedCharacters):
            return self.bad_character(e)
        if not isinstance(e, UnexpectedToken):
            return False
        return self.bad_token(e)

    def bad_character(self, e: UnexpectedCharacters) -> bool:
        text, file = self.text, self.file
        ch = text[e.pos_in_stream] if e.pos_in_stream < len(text) else ""
        sp = Span(file, e.line, e.column, e.line, e.column + 1)
        if ch == '"':
            self.diags.append(diag("E102", "unterminated string", sp))
            # Skip to the end of the line: the rest of it is inside the string.
            eol = text.find("\n", e.pos_in_stream)
            eol = len(text) if eol < 0 else eol
            e.interactive_parser.lexer_thread.state.line_ctr.feed(text[e.pos_in_stream:eol])
            ip = e.interactive_parser
            if "STRING" in _accepts(ip):
                ip.feed_token(Token("STRING", '""', e.pos_in_stream, e.line, e.column, e.line, e.column + 1))
            return True
        self.diags.append(diag("E101", f"unexpected character {ch!r}", sp))
        return True

    def bad_token(self, e: UnexpectedToken) -> bool:
        text = self.text
        tok = e.token
        pos = tok.start_pos if tok.start_pos is not None else len(text)
        ip = e.interactive_parser
        close = pos - self.last_err_pos < 3 and tok.type != "$END"
        if not close or not self.diags:     # (what it accepts is asked only for the message)
            self.diags.append(diag("E100", f"unexpected {_describe(tok)}{_expected(_accepts(ip))}", self.span(tok)))
        self.last_err_pos = pos + len(str(tok)) if tok.type != "$END" else pos
        if tok.type == "$END":
            return _close_all(ip, self.span(tok))
        # Recovery 1: at a token that starts a binding or an item, close what is broken.
        if _resync(ip, tok, text):
            return True
        # Recovery 2: insert the one closing token that makes the parse go on
        # (one the table takes, and then tok: what _accepts would have said of it first).
        choices = ip.choices()
        for ins in _INSERTABLE:
            if ins in choices:
                if _viable(ip, (ins, tok.type)):
                    ip.feed_token(Token.new_borrow_pos(ins, _FILLER.get(ins, ""), tok))
                    if tok.type == "$END":
                        return True
                    ip.feed_token(tok)
                    return True
        if tok.type == "$END":
            return False
        return True  # Recovery 3: drop the token.


def parse(text: str, file: str = "<input>", first_line: int = 1,
          kept: Optional[list] = None) -> tuple[Optional[A.Module], list[Diagnostic]]:
    """Parse ``text``; returns the module (None if nothing could be recovered)
    and the syntax diagnostics, in source order.  ``first_line``: the line
    the text starts at in its file (a declaration parsed on its own).
    ``kept``: a list left holding the tokens of a clean parse, for
    same_code's ``lexed`` (left empty where Lark parsed the text).
    Re-entrant and thread-safe: every parse has a _Parser of its own."""
    diags: list[Diagnostic] = []
    with _in_use() as p:
        try:
            items, comments = parse_clean(p, text, file, first_line, kept)
        except TooDeep as e:
            # every token before this one parsed without an error: Lark's
            # parse would stop here with E109 alone, after parsing it all again
            if kept is not None:
                kept.clear()
            return None, [_too_deep(Span(file, *e.at))]
        except Unclean:     # a syntax error: Lark parses it, with the recovery
            if kept is not None:
                kept.clear()
            items = _items(p, text, file, first_line, diags)
            if items is None:
                return None, sorted(diags, key=lambda d: (d.span.line, d.span.col))
            comments = [A.Comment(str(tok), Span(file, tok.line, tok.column, tok.line, tok.column + len(tok)))
                        for tok in p.comments]
    return A.Module(file, items or [], comments), sorted(diags, key=lambda d: (d.span.line, d.span.col))


def _too_deep(span: Span) -> Diagnostic:
    return diag("E109", f"nested more than {MAX_NESTING} levels deep (brackets and minus signs)", span)


def _items(p: _Parser, text: str, file: str, first_line: int, diags: list) -> Optional[list]:
    """The declarations of ``text`` parsed by Lark with ``p`` (its comments left in
    ``p.comments``), the syntax errors in ``diags``; None when nothing could
    be recovered."""
    p.start(text, file, first_line)
    try:
        return p.lark.parse(text, on_error=_Recovery(text, file, diags, first_line))
    except _TooDeep as e:
        diags.append(_too_deep(_tok_span(file, e.tok, text, first_line)))
    except UnexpectedInput as e:
        if not diags:
            tok = getattr(e, "token", None)
            sp = _tok_span(file, tok, text, first_line) if tok is not None else \
                Span(file, e.line, e.column, e.line, e.column + 1)
            end = isinstance(e, UnexpectedEOF) or (tok is not None and tok.type == "$END")
            diags.append(diag("E100", "unexpected end of file" if end else "syntax error", sp))
    finally:
        p.nesting.active = False
    return None
