"""Semantic tokens: what each word of a document is, as matc reads it
(keywords, built-in and own functions, materials, keyword arguments, enum
words, bindings and parameters, literals, comments, operators).

Words are read by the parser's own lexer, one declaration at a time
(matc.frontend.chunks: the lexer reads no context, so a chunk's tokens are
those it has in the whole text), and each chunk's are kept by its text and
first line: after an edit only the chunk it touched is read again.
"""
from __future__ import annotations

from lsprotocol import types as T

from matc.frontend.builtins import BUILTINS, CONSTANT_NAMES, ENUM_WORDS
from matc.frontend.chunks import chunk_starts

TYPES = ["keyword", "function", "class", "property", "enumMember", "variable", "number", "string", "comment",
         "operator"]
MODIFIERS = ["declaration", "defaultLibrary"]
LEGEND = T.SemanticTokensLegend(token_types=TYPES, token_modifiers=MODIFIERS)
_TYPE = {name: i for i, name in enumerate(TYPES)}
_DECLARATION, _LIBRARY = 1, 2
_WORDS = {w for words in ENUM_WORDS.values() for w in words} | set(CONSTANT_NAMES)
_LITERAL = {"NUMBER": "number", "HEXCOLOR": "number", "STRING": "string", "COMMENT": "comment",
            "MATERIAL": "keyword", "FN": "keyword", "IMPORT": "keyword", "OUTPUT": "keyword",
            "PLUS": "operator", "MINUS": "operator", "STAR": "operator", "SLASH": "operator", "EQUAL": "operator"}


def _units(s: str) -> int:
    return len(s.encode("utf-16-le")) // 2


def _classify(toks: list, k: int) -> tuple:
    """(type, modifiers) of the k-th token (no WS among toks), or None."""
    t = toks[k]
    if t.type in _LITERAL:
        return _LITERAL[t.type], 0
    if t.type != "NAME":
        return None
    before = toks[k - 1].type if k else None
    after = toks[k + 1].type if k + 1 < len(toks) else None
    if before == "MATERIAL":
        return "class", _DECLARATION
    if before == "FN":
        return "function", _DECLARATION
    if before == "OUTPUT":
        return "class", _LIBRARY
    if after == "LPAR":
        return ("function", _LIBRARY) if str(t) in BUILTINS else ("function", 0)
    if after == "COLON" and before in ("LPAR", "COMMA"):
        return "property", 0
    if str(t) in _WORDS:
        return "enumMember", _LIBRARY
    return "variable", _DECLARATION if after == "EQUAL" else 0


def chunk_tokens(text: str, first_line: int) -> list[tuple]:
    """(line, UTF-16 start, UTF-16 length, type index, modifiers) of a chunk's words."""
    from matc.frontend.parser import lex
    # up to a character no token starts with: the words before it
    toks = [tok for tok in lex(text, partial=True) if tok.type != "WS"]
    lines = text.split("\n")
    out = []
    for k, tok in enumerate(toks):
        got = _classify(toks, k)
        if got is None:
            continue
        line = lines[tok.line - 1]
        start = _units(line[:tok.column - 1])
        out.append((tok.line - 1 + first_line - 1, start, _units(str(tok)), _TYPE[got[0]], got[1]))
    return out


class TokenCache:
    """Each open document's chunks' tokens, by (text, first line): those of its last request."""

    def __init__(self):
        self.kept: dict[str, dict] = {}

    def tokens(self, path: str, text: str) -> T.SemanticTokens:
        starts = chunk_starts(text) + [len(text)]
        old, now = self.kept.get(path, {}), {}
        line, data, prev_line, prev_start = 1, [], 0, 0
        for a, b in zip(starts, starts[1:]):
            key = (text[a:b], line)
            got = now[key] = old.get(key) or chunk_tokens(key[0], line)
            for ln, start, length, kind, mods in got:      # the protocol's relative encoding
                data += [ln - prev_line, start - prev_start if ln == prev_line else start, length, kind, mods]
                prev_line, prev_start = ln, start
            line += key[0].count("\n")
        self.kept[path] = now
        return T.SemanticTokens(data=data)

    def forget(self, path: str):
        self.kept.pop(path, None)
