"""Untrusted text made safe to show: every string that came from an input
(a name, a value, a path, a source line) goes through :func:`display` before
it reaches a terminal, a CI log or a report, so a file cannot retitle the
terminal, clear the screen, forge colours or reorder text with bidi controls,
and a path that is not valid UTF-8 prints instead of crashing the encoder."""
from __future__ import annotations

import re
import unicodedata

from matc.limits import MAX_SHOWN_CHARS

_SHORT = {"\t": "\\t", "\n": "\\n", "\r": "\\r", "\\": "\\\\"}


def _escape(ch: str, keep_tab: bool) -> str:
    o = ord(ch)
    if ch == "\t" and keep_tab:
        return ch
    if ch in _SHORT and ch != "\\":
        return _SHORT[ch]
    if 0xDC80 <= o <= 0xDCFF:          # a byte that was not UTF-8 (surrogateescape)
        return f"\\x{o - 0xDC00:02x}"
    if o < 0x100:
        return f"\\x{o:02x}"
    if o < 0x10000:
        return f"\\u{o:04x}"
    return f"\\U{o:08x}"


def unsafe(ch: str) -> bool:
    """Control, format (bidi, zero-width), surrogate and unassigned-private
    characters: anything a terminal may act on or that cannot be encoded."""
    cat = unicodedata.category(ch)
    return cat in ("Cc", "Cf", "Cs", "Zl", "Zp")


def display(s: str, limit: int | None = MAX_SHOWN_CHARS, keep_tab: bool = False) -> str:
    """``s`` with every unsafe character escaped (``\\x1b``, ``\\u202e``) and,
    past ``limit`` characters, cut with an ellipsis that says how much."""
    s = str(s)
    cut = ""
    if limit is not None and len(s) > limit:
        cut = f"…(+{len(s) - limit} chars)"
        s = s[:limit]
    if s.isprintable() and (keep_tab or "\t" not in s):
        return s + cut
    return "".join(_escape(c, keep_tab) if (c == "\t" or unsafe(c)) else c for c in s) + cut


def display_path(path) -> str:
    """A file name as typed, made safe (a non-UTF-8 byte shows as ``\\xNN``)."""
    import os
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    return display(os.fspath(path), limit=None)


# Spelt as a negated class: the same characters as [\x7f-\U0010ffff], but compiled
# in 0.1 ms instead of 4 ms (a range up to U+10FFFF builds a big charset), at every start.
_BEYOND_ASCII = re.compile("[^\x00-\x7e]")


def _json_escape(m: re.Match) -> str:
    c = m.group()
    if c != "\x7f" and not unsafe(c):
        return c
    o = ord(c)
    if o > 0xFFFF:                     # a surrogate pair, as JSON spells characters past the BMP
        o -= 0x10000
        return f"\\u{0xD800 + (o >> 10):04x}\\u{0xDC00 + (o & 0x3FF):04x}"
    return f"\\u{o:04x}"


def json_safe(text: str) -> str:
    """A JSON document (as json.dumps writes it) with DEL and every character
    :func:`unsafe` names (C1 controls, bidi and other format characters,
    separators, surrogates) written as ``\\uXXXX``.  Such characters can only
    stand inside strings, where the escape means the same character, so the
    JSON means the same; printable non-ASCII text stays as it is."""
    if text.isascii() and "\x7f" not in text:
        return text
    return _BEYOND_ASCII.sub(_json_escape, text)
