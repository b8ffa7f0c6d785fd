"""Lark's basic lexer in one tight loop, with Lark's tokens: the formatter's
lexing (``lex_all``, white space and comments kept), and ``Unclean``, which
the fast parse (matc.frontend.fast_build) raises for a text it does not parse
the way Lark does.

Lark's own lexer loop spends half its time in the machinery around the
match (a generator, a line counter object, a token built in two steps).
This loop uses the same parts of the same Lark parser: its lexer's compiled
regular expression and callbacks (the keywords' retyping,
matc.frontend.parser's comment and nesting watch), with Lark's line and
column counting, so the tokens are the ones Lark makes.  It gives up
(Unclean) at a character no terminal matches or at any exception a callback
raises; the caller then asks Lark.
"""
from __future__ import annotations

from lark import Lark, Token


class Unclean(Exception):
    """The text is not one this loop parses the way Lark does: ask Lark."""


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
    """The lexer's match, callbacks, ignored and newline types."""
    lexer = parser.parser.lexer
    mres = lexer.scanner._mres
    if len(mres) != 1 or parser.options.lexer != "basic":
        raise Unclean()             # not the shape this loop reads (one regex, a basic lexer)
    return mres[0].match, lexer.callback, lexer.ignore_types, lexer.newline_types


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
