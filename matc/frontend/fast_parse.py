"""Lark's LALR parse of a text without a syntax error, in one tight loop.

Lark's own loop costs about 15 microseconds a token, half of it in the
machinery around the lexer (a generator, a line counter object, a token
built in two steps) and the parser state's method call per token.  This
loop runs the same parse with the same parts of the same Lark parser: its
lexer's compiled regular expression, its lexer callbacks (the keywords'
retyping, matc.frontend.parser's comment and nesting watch), its LALR table
and its tree callbacks (matc.frontend.parser._Build), token by token in
Lark's order and with Lark's line and column counting, so the tree is the
one Lark builds.  The grammar stays the one definition of the language: the
table and the terminals are read from the Lark object.

It gives up (Unclean) at the first thing that is not a clean parse: a
character no terminal matches, a token the table has no action for, any
exception a callback raises (E109's too-deep nesting).  The caller then
parses again with Lark and its error recovery, from the start.
"""
from __future__ import annotations

from lark import Lark, Token
from lark.parsers.lalr_analysis import Shift


class Unclean(Exception):
    """The text is not one this loop parses the way Lark does: ask Lark."""


def parse_clean(parser: Lark, text: str, first_line: int = 1):
    """What ``parser.parse(text)`` returns for a text without a syntax error,
    its lines counted from ``first_line``; raises Unclean otherwise."""
    try:
        return _run(parser, text, first_line)
    except Unclean:
        raise
    except Exception as e:          # a callback's: Lark's parse raises it again, where it belongs
        raise Unclean() from e


#: id(parser) -> (the parser, what _run reads of it); the parser is kept so its id stays its own.
#: As many as there are parsers (matc.frontend.parser keeps a few, and forgets one it lets go).
_COMPILED: dict = {}


def _parts(parser: Lark):
    got = _COMPILED.get(id(parser))
    if got is None or got[0] is not parser:
        got = _COMPILED[id(parser)] = (parser, _compiled(parser))
    return got[1]


def forget(parser: Lark) -> None:
    """Let go of what was read of ``parser`` (it is not used again)."""
    got = _COMPILED.get(id(parser))
    if got is not None and got[0] is parser:
        _COMPILED.pop(id(parser), None)


def _compiled(parser: Lark):
    """The lexer's match, callbacks and types, and the table with each
    reduction's rule read out once: (size, the rule's name, its callback,
    whether a one-symbol reduction is its child itself)."""
    lexer = parser.parser.lexer
    mres = lexer.scanner._mres
    if len(mres) != 1 or parser.options.lexer != "basic" or len(parser.options.start) != 1:
        raise Unclean()             # not the shape this loop reads (one regex, a basic lexer, one start)
    lalr = parser.parser.parser.parser
    table, callbacks, start = lalr.parse_table, lalr.callbacks, parser.options.start[0]
    reductions = {}
    for rule, cb in callbacks.items():
        if not isinstance(rule, str):
            reductions[id(rule)] = (len(rule.expansion), rule.origin.name, cb, _is_its_child(cb))
    states = {state: {t: (None, arg) if kind is Shift else reductions[id(arg)] for t, (kind, arg) in acts.items()}
              for state, acts in table.states.items()}
    token_callbacks = {k: v for k, v in callbacks.items() if isinstance(k, str)}
    return (mres[0].match, lexer.callback, lexer.ignore_types, lexer.newline_types, states, token_callbacks,
            table.start_states[start], table.end_states[start])


def _is_its_child(cb) -> bool:
    """Whether Lark's callback of a one-symbol rule gives its child itself:
    a ``?rule`` (ExpandSingleChild), maybe behind a filter that keeps the
    child as it is.  Read from Lark's own wrapper objects; anything else is
    called as Lark calls it."""
    from lark.parse_tree_builder import ChildFilterLALR, ChildFilterLALR_NoPlaceholders, ExpandSingleChild
    if type(cb) in (ChildFilterLALR, ChildFilterLALR_NoPlaceholders):
        if getattr(cb, "append_none", 0) or [tuple(x) for x in cb.to_include] not in ([(0, False)], [(0, False, 0)]):
            return False
        cb = cb.node_builder
    return type(cb) is ExpandSingleChild


def _tokens(parts, text: str, first_line: int, keep_ignored: bool):
    """Lark's basic lexer: its tokens (with ``keep_ignored``, white space and
    comments too, as ``Lark.lex(text, dont_ignore=True)``), its line and
    column counting, its callbacks; then the end token.  Raises Unclean at
    a character no terminal takes."""
    match, lex_callbacks, ignore, newline_types = parts[:4]
    new_token = Token._future_new
    line, line_start, pos, n, last = first_line, 0, 0, len(text), None
    while pos < n:
        m = match(text, pos)
        if m is None:
            raise Unclean()
        value, type_, end = m.group(0), m.lastgroup, m.end()
        ignored = type_ in ignore and not keep_ignored
        line0, col0 = line, pos - line_start + 1
        if type_ in newline_types:
            k = value.rfind("\n")
            if k >= 0:
                line += value.count("\n")
                line_start = pos + k + 1
        if ignored and type_ not in lex_callbacks:
            pos = end
            continue
        tok = new_token(type_, value, pos, line0, col0, line, end - line_start + 1, end)
        pos = end
        if type_ in lex_callbacks:
            tok = lex_callbacks[type_](tok)
        if ignored:
            continue
        if not isinstance(tok, Token):
            raise Unclean()
        last = tok
        yield tok
    yield Token.new_borrow_pos("$END", "", last) if last is not None else Token("$END", "", 0, 1, 1)


def lex_all(parser: Lark, text: str) -> list:
    """``list(parser.lex(text, dont_ignore=True))`` for a text every
    character of which a terminal takes (Unclean otherwise)."""
    try:
        return list(_tokens(_parts(parser), text, 1, True))[:-1]
    except Unclean:
        raise
    except Exception as e:
        raise Unclean() from e


def _run(parser: Lark, text: str, first_line: int):
    parts = _parts(parser)
    states, callbacks, start_state, end_state = parts[4:]
    state_stack, value_stack = [start_state], []
    for tok in _tokens(parts, text, first_line, False):
        is_end = tok.type == "$END"
        kind = tok.type
        while True:
            op = states[state_stack[-1]].get(kind)
            if op is None:
                raise Unclean()
            if op[0] is None:           # shift
                if is_end:
                    raise Unclean()
                state_stack.append(op[1])
                value_stack.append(tok if kind not in callbacks else callbacks[kind](tok))
                break
            size, origin, cb, its_child = op
            if size == 1 and its_child:
                del state_stack[-1]     # the value stays where it is
            else:
                if size:
                    s = value_stack[-size:]
                    del state_stack[-size:]
                    del value_stack[-size:]
                else:
                    s = []
                value_stack.append(cb(s))
            state_stack.append(states[state_stack[-1]][origin][1])
            if is_end and state_stack[-1] == end_state:
                return value_stack[-1]
