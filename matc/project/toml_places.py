"""Where a key and its value are in a TOML text, by key path: the TOML
reader gives values, not places, and a message about a value must point at
it.  The path is the table it is in plus the key (dotted keys, quoted parts
and inline tables followed), so [tool.ruff]'s select is never taken for
[tool.matc]'s."""
from __future__ import annotations

import re
from typing import Optional


def toml_reader():
    """The standard library's TOML reader (tomllib; tomli on Python 3.10)."""
    try:
        import tomllib
    except ModuleNotFoundError:          # Python 3.10: the same parser, as a package
        import tomli as tomllib
    return tomllib


_KEY_PART = r"""(?:[A-Za-z0-9_-]+|"(?:[^"\\\n]|\\.)*"|'[^'\n]*')"""
_DOTTED = rf"{_KEY_PART}(?:[ \t]*\.[ \t]*{_KEY_PART})*"
_HEADER = re.compile(rf"[ \t]*\[\[?[ \t]*({_DOTTED})[ \t]*\]")
_ASSIGN = re.compile(rf"[ \t]*({_DOTTED})[ \t]*=[ \t]*")


def line_col(text: str, i: int) -> tuple[int, int]:
    """The 1-based line and column of offset ``i``."""
    return text.count("\n", 0, i) + 1, i - (text.rfind("\n", 0, i) + 1) + 1


def key_parts(dotted: str) -> tuple[str, ...]:
    """``a."b.c".d`` as ("a", "b.c", "d"), unquoted as TOML reads it."""
    doc = toml_reader().loads(dotted + " = 0")
    parts = []
    while isinstance(doc, dict) and len(doc) == 1:
        k, doc = next(iter(doc.items()))
        parts.append(k)
    return tuple(parts)


def _inline(text: str, i: int, prefix: tuple, want: tuple):
    """In the inline table opening at ``text[i]``: (key's, value's offset) of
    ``want``, or None."""
    depth, j = 0, i
    while j < len(text):
        c = text[j]
        if c in "\"'":
            close = text.find(c, j + 1)
            j = len(text) if close < 0 else close + 1
            continue
        if c == "}" or c == "\n":
            return None
        if c in "{," and depth == 0:
            m = _ASSIGN.match(text, j + 1)
            if m:
                path = prefix + key_parts(m.group(1))
                if path == want:
                    return m.start(1), m.end()
                if want[:len(path)] == path and text.startswith("{", m.end()):
                    found = _inline(text, m.end(), path, want)
                    if found:
                        return found
                j = m.end()
                continue
        if c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
        j += 1
    return None


def place(text: str, want: tuple) -> Optional[tuple[int, int]]:
    """(offset of the key, offset of its value) of the key path ``want``
    (("tool", "matc", "fail-on")), in a [table], dotted or inline; None when
    not found."""
    table: tuple = ()
    pos = 0
    for line in text.split("\n"):
        h = _HEADER.match(line)
        if h:
            table = key_parts(h.group(1))
        else:
            m = _ASSIGN.match(line)
            if m:
                path = table + key_parts(m.group(1))
                if path == want:
                    return pos + m.start(1), pos + m.end()
                if want[:len(path)] == path and line.startswith("{", m.end()):
                    found = _inline(line, m.end(), path, want)
                    if found:
                        return pos + found[0], pos + found[1]
        pos += len(line) + 1
    return None
