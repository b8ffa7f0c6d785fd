"""The syntax tree of a text without a syntax error, built in one tight loop.

Lark's own parse runs its LALR table with Lark's tokens and its tree
callbacks (matc.frontend.parser._Build); this module runs the same table
with the same terminals (the lexer's one compiled regular expression, its keywords, its
line and column counting) but builds matc.frontend.ast nodes directly: a
token is a plain tuple, not a lark Token; a reduction filters its children
by the plan Lark's own tree builder holds for that rule (which children it
keeps, which it splices in, where it puts a placeholder None) and calls the
node's builder here, which mirrors matc.frontend.parser._Build field for
field.  The grammar stays the one definition of the language: the table,
the terminals, the keywords and each rule's plan are read from the Lark
object, and a parser whose shape this loop does not know (a callback it
cannot read) is never run here.

The lexer callbacks matc.frontend.parser gives Lark are mirrored too: the
comments are kept, and the nesting watch (_Nesting.watch: E109's depth, a
ramp point's PAREN_AFTER_SPACE) runs on exactly the tokens Lark runs it on.
A text this loop does not parse the way Lark would (a character no
terminal takes, a token the table has no action for) raises Unclean, and
the caller parses it with Lark and its error recovery, from the start; one
that nests too deep (E109) raises TooDeep, which says where, as Lark would.
tests/test_incremental.py checks that both give the same tree, comments
and diagnostics.
"""
from __future__ import annotations

from functools import partial
from itertools import zip_longest

from lark import Token
from lark.lexer import CallChain, UnlessCallback
from lark.parse_tree_builder import ChildFilterLALR, ChildFilterLALR_NoPlaceholders, ExpandSingleChild
from lark.parsers.lalr_analysis import Shift

from matc.diagnostics import Span, new_span
from matc.frontend import ast as A
from matc.frontend.fast_parse import Unclean
from matc.limits import MAX_NESTING
from matc.srgb import hex_to_linear

# What the lexer does with a token of each type: these four, or a keyword
# table (a NAME that may be a keyword, watched or not by its final type).
_SKIP, _COMMENT, _PLAIN, _WATCHED = range(4)
_RAMP = "ramp"                  # as _Nesting.RAMP: an open brace right after ')'
_OPEN = frozenset({"LPAR", "LSQB", "LBRACE"})
_CLOSE = frozenset({"RPAR", "RSQB", "RBRACE"})
_STRUCTURAL = _OPEN | _CLOSE | {"MINUS"}      # the tokens the nesting watch does more with than note them


class _Inline(list):
    """The children of an inlined rule (``_args``, a ``*`` repetition), which
    the rule holding it splices into its own, as Lark's tree builder does
    with the Tree it makes for one."""

    __slots__ = ()


class TooDeep(Unclean):
    """E109: the token at ``at`` (line, column, end line, end column) nests
    past MAX_NESTING.  Every token before it was read as Lark reads it, with
    no syntax error, so Lark's parse would stop at the same token with E109
    alone (matc.frontend.parser._TooDeep): the caller reports it without
    parsing the text again."""

    def __init__(self, at: tuple = ()):
        super().__init__(at)
        self.at = at


class _Ramp(tuple):
    """What ramp_block gives call: (the points, the closing brace)."""

    __slots__ = ()


def _compiled_of(p) -> "_Compiled":
    """What this module reads of the Lark parser of ``p`` (a _Parser), made
    once and kept on it; Unclean where its shape is not one this loop runs."""
    if p.fast is None:
        p.fast = _compile(p) or False
    if p.fast is False:
        raise Unclean()
    return p.fast


def parse_clean(p, text: str, file: str, first_line: int = 1, kept: list | None = None):
    """(the declarations, the comments) of ``text`` as matc.frontend.parser
    builds them with the Lark parser of ``p`` (a _Parser), lines counted
    from ``first_line``; raises Unclean where Lark must parse it.  ``kept``:
    a list the tokens are read into first (same_code's stream of ``text``,
    which the formatter then need not lex again)."""
    c = _compiled_of(p)
    comments: list = []
    try:
        tokens = _tokens(c, p.nesting, text, file, first_line, comments)
        if kept is not None:
            try:
                kept += tokens
                tokens = kept
            except TooDeep as e:    # lexed before any token was parsed: those before it must parse first
                tokens = _then_raise(kept, e)
        return _run(c, tokens, file), comments
    except Unclean:
        raise
    except Exception as e:          # a builder's: Lark's parse raises it again, where it belongs
        raise Unclean() from e


def _then_raise(tokens: list, error: Exception):
    """``tokens``, then ``error`` raised where the next would come."""
    yield from tokens
    raise error


class _Compiled:
    """What the loop reads of one Lark parser (see _compile)."""

    def __init__(self, match, kinds, keywords, watched_names, newline_types, states, start, end):
        self.match, self.kinds, self.keywords, self.watched_names = match, kinds, keywords, watched_names
        self.newline_types, self.states, self.start, self.end = newline_types, states, start, end
        self.match_code = match         # the match the parse's lexer runs (see _skipping)
        self.scan = partial(_matches, match)    # its matches one after another (_tokens)
        #: state below * width + state -> {token type: where its run of one-child reductions ends} (_unit_chain)
        self.chains: dict = {}
        self.width = max(states) + 1
        #: the types _tokens yields as they are, noted by the watch: watched, on no
        #: newline, nesting nothing (a NUMBER, a COMMA, ...)
        self.plain = frozenset(t for t, k in kinds.items()
                               if k is _WATCHED and t not in newline_types and t not in _STRUCTURAL)
        #: "NAME" where a NAME that is no keyword is yielded as it is (plain,
        #: not watched, on no newline; the string as the match's lastgroup gives it: told by ``is``)
        self.names = next((t for t in kinds if t == "NAME"), None) \
            if kinds.get("NAME") is _PLAIN and "NAME" not in newline_types and "NAME" not in watched_names else None


def _matches(match, text: str):
    """Each token's match where the last one ended (Unclean at a character no terminal takes)."""
    pos, n = 0, len(text)
    while pos < n:
        m = match(text, pos)
        if m is None:
            raise Unclean()
        yield m
        pos = m.end()


def _skipping(mre, lexer, kinds):
    """The lexer's regular expression with the white space before a token
    (the ignored terminals without a callback) taken in the same match, or
    None where that might lex otherwise: Lark's alternation takes the first
    terminal that matches, so this is its lexing only where no terminal
    before the white space's own can start with a character the white space
    starts with (told from the patterns' parse, and where unsure, not done).
    A token's match then skips what Lark skips one token at a time."""
    import re
    from re import _parser as sre
    patterns = {t.name: t.pattern.to_regexp() for t in lexer.terminals}
    order = list(mre.groupindex)
    skip = [t for t in order if kinds.get(t) == _SKIP]
    if not skip or any(t not in patterns for t in order):
        return None
    starts = set()
    for t in skip:
        got = _literal_starts(list(sre.parse(patterns[t])))
        if got is None:
            return None
        starts |= got
    for t in order[:max(order.index(t) for t in skip)]:
        if t not in skip and any(_may_start(list(sre.parse(patterns[t])), c) for c in starts):
            return None
    ws = "|".join(f"(?:{patterns[t]})" for t in skip)
    return re.compile(f"(?:{ws})*+(?:{mre.pattern})?", mre.flags).match


def _literal_starts(items):
    """The characters a pattern can start with, where it starts with a
    repeated (at least once) set of literal characters or one literal; else None."""
    from re import _constants as sc
    op, av = items[0] if items else (None, None)
    if op is sc.MAX_REPEAT and av[0] >= 1:
        return _literal_starts(list(av[2]))
    if op is sc.LITERAL:
        return {chr(av)}
    if op is sc.IN and all(k is sc.LITERAL for k, _ in av):
        return {chr(v) for _, v in av}
    return None


def _may_start(items, c: str) -> bool:
    """Whether a pattern (its parse) might match a text starting with ``c``
    (True where not sure)."""
    from re import _constants as sc
    if not items:
        return True
    op, av = items[0]
    if op is sc.LITERAL:
        return ord(c) == av
    if op is sc.IN:
        hit, neg = False, False
        for k, v in av:
            if k is sc.NEGATE:
                neg = True
            elif k is sc.LITERAL:
                hit |= ord(c) == v
            elif k is sc.RANGE:
                hit |= v[0] <= ord(c) <= v[1]
            elif k is sc.CATEGORY and v in (sc.CATEGORY_DIGIT, sc.CATEGORY_WORD):
                hit |= c.isdigit() if v is sc.CATEGORY_DIGIT else (c.isalnum() or c == "_")
            else:
                return True
        return hit != neg
    if op is sc.SUBPATTERN:
        return _may_start(list(av[3]), c)
    if op is sc.BRANCH:
        return any(_may_start(list(b), c) for b in av[1])
    if op in (sc.MAX_REPEAT, sc.MIN_REPEAT) and av[0] >= 1:
        return _may_start(list(av[2]), c)
    return True


def _compile(p):
    """What the loop needs of ``p.lark``, or None where it is not the shape
    this loop knows (then Lark parses every text)."""
    lark = p.lark
    lexer = lark.parser.lexer
    mres = lexer.scanner._mres          # builds the lexer's callbacks too
    if len(mres) != 1 or lark.options.lexer != "basic" or len(lark.options.start) != 1:
        return None
    kinds, keywords, watched_names = {}, {}, frozenset()
    for type_ in mres[0].groupindex:
        kind = _kind(lexer.callback.get(type_), type_ in lexer.ignore_types, p)
        if kind is None:
            return None
        if isinstance(kind, tuple):     # a NAME: the keywords it may be, and which final types are watched
            kind, keywords, watched_names = _PLAIN, kind[0], kind[1]
        kinds[type_] = kind
    lalr = lark.parser.parser.parser
    if any(isinstance(k, str) for k in lalr.callbacks):
        return None                     # a transformer method for a terminal: not _Build's
    reductions = {}
    for rule, cb in lalr.callbacks.items():
        got = _reduction(rule, cb, p.builder)
        if got is None:
            return None
        reductions[id(rule)] = got
    table = lalr.parse_table
    states = {state: {t: (None, arg) if kind is Shift else reductions[id(arg)] for t, (kind, arg) in acts.items()}
              for state, acts in table.states.items()}
    start = lark.options.start[0]
    c = _Compiled(mres[0].match, kinds, keywords, watched_names, lexer.newline_types, states,
                  table.start_states[start], table.end_states[start])
    skipping = _skipping(mres[0], lexer, kinds)
    if skipping is not None:
        # it matches at every place (white space alone, or nothing, at worst):
        # its search finds each match where the last ended, as a match there would
        c.match_code, c.scan = skipping, skipping.__self__.finditer
    return c


def _kind(cb, ignored: bool, p):
    """What the lexer does with a terminal whose Lark callback is ``cb``."""
    if cb is None:
        return _SKIP if ignored else _PLAIN
    if cb is p.keep_comment and ignored:
        return _COMMENT
    if ignored:
        return None
    if cb == p.nesting.watch:
        return _WATCHED
    if isinstance(cb, CallChain) and isinstance(cb.callback1, UnlessCallback) and cb.callback2 == p.nesting.watch:
        scanner = cb.callback1.scanner
        if scanner.g_regex_flags or any(t.pattern.type != "str" or t.pattern.flags for t in scanner.terminals):
            return None
        keywords = {t.pattern.value: t.name for t in scanner.terminals}
        # Lark calls the watch after the keyword's retyping only where its
        # condition holds (it holds for one type only: see _Nesting.watch)
        watched = frozenset(t for t in ("NAME", *keywords.values()) if cb.cond(Token(t, "")))
        return keywords, watched
    return None


def _reduction(rule, cb, builder):
    """(size, the rule's name, how its value is made) for one rule: None for
    a one-symbol rule whose value is its child itself (Lark's
    ExpandSingleChild), else a function of the children and the file."""
    size = len(rule.expansion)
    plan = None
    if type(cb) in (ChildFilterLALR, ChildFilterLALR_NoPlaceholders):
        plan = [(i, bool(expand), (rest[0] if rest else 0)) for i, expand, *rest in cb.to_include]
        plan = (plan, getattr(cb, "append_none", 0) or 0)
        cb = cb.node_builder
    single = type(cb) is ExpandSingleChild
    if single:
        cb = cb.node_builder
    if single and size == 1 and plan in (None, ([(0, False, 0)], 0)):
        return size, rule.origin.name, None
    if isinstance(cb, partial) and getattr(cb.func, "__name__", "") == "default_callback" and cb.args:
        if not cb.args[0].startswith("_"):
            return None                 # a Tree Lark would keep: no node of ours
        make = _inline
    elif getattr(cb, "__self__", None) is builder and cb.__name__ in _BUILDERS:
        make = _BUILDERS[cb.__name__]
    else:
        return None
    return size, rule.origin.name, _with_plan(plan, make, single)


def _with_plan(plan, make, single: bool):
    """The reduction's function: Lark's child filter ``plan`` (None: every
    child), then ``make`` (or, for ExpandSingleChild, a lone child itself).
    A plan's steps are written out as the function's own code (_plan_code),
    and a rule that keeps its children as they are is its builder itself: a
    loop over the plan and a call less for each of the 42,000 reductions of
    the 5,000-line bench file (its parse 95.2 -> 90.7 CPU ms, interleaved)."""
    if plan is None:
        if not single:
            return make             # the children as they are: no function between
        def run(s, file):
            return s[0] if len(s) == 1 else make(s, file)
        return run
    scope = {"make": make}
    exec(_plan_code(plan, single), scope)   # code made here, of the grammar's plan alone
    return scope["run"]


def _plan_code(plan, single: bool) -> str:
    """The source of ``run(s, file)``: Lark's child filter (ChildFilterLALR:
    each kept child appended, an inlined one's children spliced in, the one
    a list starts with taken in place, as Lark's left recursion grows it;
    placeholders None), step for step, then make (or a lone child itself)."""
    include, append_none = plan
    body, items = [], []            # items: what is appended next, as one list display
    f = "none"                      # what is known of the list: "none" made yet, "some" in it, or not known

    def flush():
        nonlocal f
        if items:
            body.append(f"    f = [{', '.join(items)}]" if f == "none" else f"    f += ({', '.join(items)},)")
            items.clear()
            f = "some"
    for i, expand, add_none in include:
        items += ["None"] * add_none
        if not expand:
            items.append(f"s[{i}]")
            continue
        flush()
        if f == "none":             # the child's list itself, grown in place from here
            body.append(f"    f = s[{i}]")
        elif f == "some":
            body.append(f"    f += s[{i}]")
        else:                       # an empty list so far is left for this one, as Lark's builder does
            body.append(f"    if f:\n        f += s[{i}]\n    else:\n        f = s[{i}]")
        f = "any"
    items += ["None"] * append_none
    flush()
    if f == "none":
        body.append("    f = []")
    body.append("    return f[0] if len(f) == 1 else make(f, file)" if single else "    return make(f, file)")
    return "def run(s, file):\n" + "\n".join(body) + "\n"


def _inline(c, file):
    return c if type(c) is _Inline else _Inline(c)


def _tokens(c: _Compiled, nesting, text: str, file: str, first_line: int, comments: list):
    """Lark's basic lexer, as the fast path needs it: (type, text, line,
    column, end line, end column) a token, then ("$END",); comments into
    ``comments``; the nesting watch on the tokens Lark gives it, raising
    Unclean where it would raise (E109)."""
    kinds, keywords, watched_names, newline_types = c.kinds, c.keywords, c.watched_names, c.newline_types
    plain, names = c.plain, c.names
    line, line_start, pos, n = first_line, 0, 0, len(text)
    watch = _Watch(nesting, text)
    # one match a token, each where the last ended: a match of no token (white
    # space alone, or nothing) is the text's end or a character no terminal takes
    for m in c.scan(text):
        type_, end = m.lastgroup, m.end()
        if type_ is None:           # white space alone: at the end, or before a character no terminal takes
            if end < n:
                raise Unclean()
            break
        value = m.group(type_)
        start = end - len(value)
        if start != pos:            # white space skipped in the same match: its lines counted
            k = text.rfind("\n", pos, start)
            if k >= 0:
                line += text.count("\n", pos, k + 1)
                line_start = k + 1
            pos = start
        # the commonest first, as the general case below does them: a token
        # the watch only notes (the watch's step written here: a call less a
        # token), a NAME that is no keyword
        if type_ in plain:
            watch.prev_type, watch.prev_end, watch.minus = type_, end, 0
            yield type_, value, line, pos - line_start + 1, line, end - line_start + 1
            pos = end
            continue
        if type_ is names and value not in keywords:
            yield type_, value, line, pos - line_start + 1, line, end - line_start + 1
            pos = end
            continue
        kind = kinds[type_]
        line0, col0 = line, pos - line_start + 1
        if type_ in newline_types:
            k = value.rfind("\n")
            if k >= 0:
                line += value.count("\n")
                line_start = pos + k + 1
        if kind is _COMMENT:
            comments.append(A.Comment(value, new_span(file, line0, col0, line0, col0 + len(value))))
        elif kind is not _SKIP:
            if keywords and type_ == "NAME":
                type_ = keywords.get(value, type_)
                kind = _WATCHED if type_ in watched_names else _PLAIN
            if kind is _WATCHED:
                try:
                    type_ = watch(type_, pos, end)
                except TooDeep as e:        # the watch knows offsets, the lexer where they are
                    e.at = (line0, col0, line, end - line_start + 1)
                    raise
            yield type_, value, line0, col0, line, end - line_start + 1
        pos = end
    yield ("$END",)


def same_code(p, text: str, other: str, commas: bool = False, lexed=None) -> bool:
    """Whether ``other`` holds the tokens ``text`` does, as the parser reads
    them (types, the nesting watch's retyping included, and texts, in
    order) and the same comments (trailing blanks aside); read in step, so
    the first difference ends it; ``commas``: trailing commas aside
    (_same_but_trailing_commas); ``lexed``: (the tokens, the comments) of
    ``text`` where a clean parse kept them (parse_clean's ``kept``).
    Raises Unclean where parse_clean would."""
    c = _compiled_of(p)
    cb: list = []
    if lexed is None:
        ca: list = []
        xs = _tokens(c, p.nesting, text, "", 1, ca)
    else:
        xs, ca = iter(lexed[0]), lexed[1]
    ys = _tokens(c, p.nesting, other, "", 1, cb)
    if commas:
        if not _same_but_trailing_commas(xs, ys):
            return False
    else:
        for x, y in zip_longest(xs, ys):
            if x is None or y is None or x[:2] != y[:2]:
                return False
    return sorted(x.text.rstrip() for x in ca) == sorted(x.text for x in cb)


_OPENERS = frozenset({"LPAR", "PAREN_AFTER_SPACE", "LSQB", "LBRACE"})
_ITEM_CLOSERS = ("RPAR", "RSQB")


def _same_but_trailing_commas(xs, ys) -> bool:
    """Whether token streams ``xs`` and ``ys`` are the same but for trailing
    commas: a COMMA in one, not in the other, right before the closing
    bracket of an argument list, a function's parameters or a list, after an
    item (not after the opening bracket, nor after another comma).  The
    grammar reads such a comma or none to the same tree (``_args``'s,
    fn_decl's and the list's ``[","]``), and only in those brackets: a ``(``
    right after a NAME (a call's, an output's, fn's parameters: the parser
    reads NAME ``(`` as a call also in a ramp block, where a point's
    parenthesis after a space is PAREN_AFTER_SPACE) and a ``[``; never a
    grouping parenthesis (``(a,)`` does not parse) nor an empty list."""
    takes = []              # for each bracket open: whether it takes a trailing comma
    last = None             # the type of the last token both have
    skipped = False         # a comma was just left out (the closer must follow)
    x, y = next(xs, None), next(ys, None)
    while x is not None and y is not None:
        if x[:2] == y[:2]:
            t = x[0]
            if t in _OPENERS:
                takes.append(t == "LSQB" or (t == "LPAR" and last == "NAME"))
            elif t in _CLOSE and takes:
                takes.pop()
            last, skipped = t, False
            x, y = next(xs, None), next(ys, None)
            continue
        if skipped or not takes or not takes[-1] or last == "COMMA" or last in _OPENERS:
            return False
        if x[0] == "COMMA" and y[0] in _ITEM_CLOSERS:
            x = next(xs, None)
        elif y[0] == "COMMA" and x[0] in _ITEM_CLOSERS:
            y = next(ys, None)
        else:
            return False
        skipped = True
    return x is None and y is None


def lex_clean(p, text: str, line: int = 1) -> list:
    """Every token of ``text``, white space and comments included, as
    (type, text, line, column, end line, end column): what
    ``Lark.lex(text, dont_ignore=True)`` gives outside a parse (keywords
    retyped, no nesting watch), for the formatter; lines counted from
    ``line``.  Raises Unclean at a character no terminal takes."""
    c = _compiled_of(p)
    match, keywords, newline_types = c.match, c.keywords, c.newline_types
    line_start, pos, n, out = 0, 0, len(text), []
    while pos < n:
        m = match(text, pos)
        if m is None:
            raise Unclean()
        type_, end, value = m.lastgroup, m.end(), m.group()
        line0, col0 = line, pos - line_start + 1
        if type_ in newline_types:
            k = value.rfind("\n")
            if k >= 0:
                line += value.count("\n")
                line_start = pos + k + 1
        if keywords and type_ == "NAME":
            type_ = keywords.get(value, type_)
        out.append((type_, value, line0, col0, line, end - line_start + 1))
        pos = end
    return out


def lex_code(p, text: str, line: int = 1) -> list:
    """lex_clean's tokens but its white space (the formatter's: a fifth of
    a file's tokens are white space), with the white space before a token
    taken in the token's match (_skipping) where that lexes as Lark does.
    Raises Unclean at a character no terminal takes.  Its scan is _tokens'
    written again: _tokens reading this one's tuples through a shared
    generator parsed the 5,000-line bench file 5 % slower (0.223-0.231 ->
    0.233-0.248 CPU s, interleaved), and the parse is half of a lint."""
    c = _compiled_of(p)
    match, kinds, keywords, newline_types = c.match_code, c.kinds, c.keywords, c.newline_types
    line_start, pos, n, out = 0, 0, len(text), []
    while pos < n:
        m = match(text, pos)
        if m is None:
            raise Unclean()
        type_, end = m.lastgroup, m.end()
        value = m.group(type_) if type_ is not None else ""
        if end - len(value) != pos:     # white space skipped in the same match: its lines counted
            k = text.rfind("\n", pos, end - len(value))
            if k >= 0:
                line += text.count("\n", pos, k + 1)
                line_start = k + 1
            pos = end - len(value)
        if type_ is None:
            if end < n:
                raise Unclean()
            break
        line0, col0 = line, pos - line_start + 1
        if type_ in newline_types:
            k = value.rfind("\n")
            if k >= 0:
                line += value.count("\n")
                line_start = pos + k + 1
        if kinds[type_] is not _SKIP:
            if keywords and type_ == "NAME":
                type_ = keywords.get(value, type_)
            out.append((type_, value, line0, col0, line, end - line_start + 1))
        pos = end
    return out


class _Watch:
    """matc.frontend.parser._Nesting.watch on (type, start, end) instead of a
    Token, step for step: the same open brackets, minus run and previous
    token, the same retyping of a ramp point's '(' and the same limit."""

    __slots__ = ("nesting", "text", "open", "minus", "prev_type", "prev_end")

    def __init__(self, nesting, text: str):
        self.nesting, self.text, self.open, self.minus, self.prev_type, self.prev_end = \
            nesting, text, [], 0, None, 0

    def __call__(self, t: str, start: int, end: int) -> str:
        if t not in _STRUCTURAL:        # it ends a run of minus signs and nests nothing: what is open stays in bounds
            self.prev_type, self.prev_end, self.minus = t, end, 0
            return t
        opened, prev_type, prev_end = self.open, self.prev_type, self.prev_end
        final = t
        if t == "LPAR" and opened and opened[-1] == _RAMP and \
                self.nesting.starts_point_at(self.text, prev_type, prev_end, start):
            final = "PAREN_AFTER_SPACE"
        self.prev_type, self.prev_end = final, end
        if t == "MINUS":
            self.minus += 1
        else:
            self.minus = 0
            if t in _OPEN:
                ramp = t == "LBRACE" and prev_type == "RPAR" and \
                    self.nesting.blank_between(self.text, prev_end, start)
                opened.append(_RAMP if ramp else t)
            elif t in _CLOSE and opened:
                opened.pop()
        if len(opened) + self.minus > MAX_NESTING:
            raise TooDeep()         # E109 (_tokens says where)
        return final


def _run(c: _Compiled, tokens, file: str):
    states, end_state, chains = c.states, c.end, c.chains
    width = c.width
    top = c.start                       # the state on top of the stack
    state_stack, value_stack = [top], []
    for tok in tokens:
        kind = tok[0]
        op = states[top].get(kind)
        while True:
            if op is None:
                raise Unclean()
            if op[0] is None:           # shift
                if kind == "$END":
                    raise Unclean()
                top = op[1]
                state_stack.append(top)
                value_stack.append(tok)
                break
            size, origin, make = op
            if make is None and kind != "$END":
                # a rule whose value is its one child: it stays where it is, and
                # so does the state below it, so where the run of them ends
                # (expr <- sum <- product <- unary <- atom for a number) is
                # looked up once for each such state, state below and token
                below = state_stack[-2]
                by_kind = chains.get(below * width + top)
                got = by_kind.get(kind) if by_kind is not None else None
                if got is None:
                    got = chains.setdefault(below * width + top, {})[kind] = _unit_chain(states, below, top, kind)
                top = state_stack[-1] = got[0]
                op = got[1]
                continue
            if make is None:
                top = state_stack[-1] = states[state_stack[-2]][origin][1]
            else:
                if size:
                    s = value_stack[-size:]
                    del state_stack[-size:]
                    del value_stack[-size:]
                else:
                    s = []
                value_stack.append(make(s, file))
                top = states[state_stack[-1]][origin][1]
                state_stack.append(top)
            if top == end_state and kind == "$END":
                return value_stack[-1]
            op = states[top].get(kind)
    raise Unclean()


def _unit_chain(states, below: int, top: int, kind: str):
    """(the state, the action on the token) after the one-child reductions
    that follow one another from state ``top`` with ``below`` under it, on
    a token of type ``kind`` (each replaces the top state by the goto of the
    state below on its rule)."""
    op = states[top].get(kind)
    while op is not None and op[0] is not None and op[2] is None:
        top = states[below][op[1]][1]
        op = states[top].get(kind)
    return top, op


# --------------------------------------------------------------------------- the nodes, as _Build makes them


def _sp(file, t):
    # new_span's body, here: a call less for one or two spans a token
    s = _NEW(Span)
    d = s.__dict__
    d["file"], d["line"], d["col"], d["end_line"], d["end_col"] = file, t[2], t[3], t[4], t[5]
    return s


def _join(file, a, b):
    """A.join of the spans of ``a`` and ``b`` (a token or a node)."""
    if type(a) is tuple:
        line, col = a[2], a[3]
    else:
        s = a.span
        line, col = s.line, s.col
    if type(b) is tuple:
        end_line, end_col = b[4], b[5]
    else:
        s = b.span
        end_line, end_col = s.end_line, s.end_col
    s = _NEW(Span)
    d = s.__dict__
    d["file"], d["line"], d["col"], d["end_line"], d["end_col"] = file, line, col, end_line, end_col
    return s


_NEW = object.__new__


def _unquote(s: str) -> str:
    return s[1:-1].replace('\\"', '"').replace("\\\\", "\\")


def _start(c, file):
    return list(c)


def _import_decl(c, file):
    return A.ImportDecl(_unquote(c[0][1]), _sp(file, c[0]))


def _fn_decl(c, file):
    name, *rest = c
    body = rest[-1]
    params = [(p[1], _sp(file, p)) for p in rest[:-1] if p is not None]
    return A.FnDecl(name[1], _sp(file, name), params, body, _join(file, name, body))


def _material_decl(c, file):
    name, *members, rbrace = c
    return A.MaterialDecl(name[1], _sp(file, name), members, _join(file, name, rbrace))


def _binding(c, file):
    name, expr = c
    return A.Binding(name[1], _sp(file, name), expr, _join(file, name, expr))


def _output_decl(c, file):
    label, *args, rpar = c
    return A.OutputDecl(label[1], _sp(file, label), [a for a in args if a is not None], _join(file, label, rpar))


def _binop(c, file):
    left, op, right = c
    return A.BinOp(op[1], left, right, _join(file, left, right), _sp(file, op))


def _neg(c, file):
    return A.Neg(c[1], _join(file, c[0], c[1]))


def _number(c, file):
    t = c[0]
    return A.Number(float(t[1]), t[1], _sp(file, t))


def _hexcolor(c, file):
    t = c[0]
    return A.HexColor(hex_to_linear(t[1][1:]), t[1], _sp(file, t))


def _string(c, file):
    return A.String(_unquote(c[0][1]), _sp(file, c[0]))


def _name(c, file):
    return A.Name(c[0][1], _sp(file, c[0]))


def _paren(c, file):
    return A.Paren(c[1], _join(file, c[0], c[2]))


def _list(c, file):
    lsqb, *items, rsqb = c
    return A.ListExpr([i for i in items if i is not None], _join(file, lsqb, rsqb))


def _call(c, file):
    name, lpar, *rest = c
    block = rest.pop() if rest and (rest[-1] is None or type(rest[-1]) is _Ramp) else None
    rpar = rest.pop()
    args = [a for a in rest if a is not None]
    end = block[1] if block else rpar
    return A.Call(name[1], _sp(file, name), args, block[0] if block else None, _join(file, name, end))


def _arg(c, file):
    v = c[0]
    return A.Arg(None, v, _sp(file, v) if type(v) is tuple else v.span)


def _kwarg(c, file):
    kw, value = c
    return A.Arg(kw[1], value, _join(file, kw, value), _sp(file, kw))


def _ramp_block(c, file):
    *points, rbrace = c
    return _Ramp((points, rbrace))


def _ramp_point(c, file):
    return A.RampPointExpr(c[0], c[1], _join(file, c[0], c[1]))


#: _Build's method name -> the builder here that makes the same node.
_BUILDERS = {"start": _start, "import_decl": _import_decl, "fn_decl": _fn_decl, "material_decl": _material_decl,
             "binding": _binding, "output_decl": _output_decl, "binop": _binop, "neg": _neg, "number": _number,
             "hexcolor": _hexcolor, "string": _string, "name": _name, "paren": _paren, "list": _list,
             "call": _call, "arg": _arg, "kwarg": _kwarg, "ramp_block": _ramp_block, "ramp_point": _ramp_point}
