"""Read back the ``--emit ir`` printout (matc.ir.printer) into a Material.

Pass fixtures (tests/fixtures/passes/*.txt) write their input graphs in the
printer's own syntax, so a case can hold what the language cannot say (links to
nothing, enum values the protocol does not define, raw ids).  A span reads back
as the point the printout shows (``file:line:col``); the printout shows no more.
"""
from __future__ import annotations

import json
import re

from matc.ir.fragments import (BOOL, ENUM, FRAGMENT_CLASSES, IDENTITY16, MATRIX16, NO_NODE, NODE,
                               REF, Binding, Blender, Clamp, Color, Material, Output,
                               RampPoint, Span, wire_fields)

_CLASSES = {cls.TYPE.name.lower(): cls for cls in FRAGMENT_CLASSES.values()}
_SELECTOR = {"light": "type", "noise": "type", "blender": "type", "ramp": "type"}
_TOKEN = re.compile(r'\s*(?:("(?:[^"\\]|\\.)*")|(-?(?:inf|nan|\d+(?:\.\d*)?(?:e[-+]?\d+)?))(?![\w.])'
                    r'|(%\d+)|([A-Za-z_]\w*)|([-()\[\],:=]))')
_FRAGMENT_LINE = re.compile(r"  %(-?\d+) = (.*)$")
_BINDING_LINE = re.compile(r"  let (\S+) = %(-?\d+)   # uses: (\d+)(?: @ (\S+))?$")
_SPAN = re.compile(r"(.*):(\d+):(\d+)$")


def parse_span(text: str) -> Span:
    m = _SPAN.match(text)
    if not m:
        raise ValueError(f"not a span: {text!r}")
    line, col = int(m[2]), int(m[3])
    return Span(m[1], line, col, line, col)


def _tokens(text: str) -> list:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise ValueError(f"cannot read {text[pos:]!r}")
        pos = m.end()
        string, number, ref, word, punct = m.groups()
        if string is not None:
            out.append(("value", json.loads(string)))
        elif number is not None:
            is_int = re.fullmatch(r"-?\d+", number) is not None
            out.append(("value", int(number) if is_int else float(number)))
        elif ref is not None:
            out.append(("ref", int(ref[1:])))
        elif word is not None:
            out.append(("word", word))
        else:
            out.append(("punct", punct))
    return out


class _Reader:
    def __init__(self, text: str):
        self.toks = _tokens(text)
        self.i = 0

    def peek(self):
        return self.toks[self.i] if self.i < len(self.toks) else ("end", None)

    def take(self, kind=None, value=None):
        tok = self.peek()
        if (kind and tok[0] != kind) or (value is not None and tok[1] != value):
            raise ValueError(f"expected {value or kind}, found {tok[1]!r}")
        self.i += 1
        return tok

    def value(self):
        kind, v = self.take()
        if kind == "punct" and v == "-":
            return None                                  # no link
        if kind == "punct" and v in "([":
            close = ")" if v == "(" else "]"
            items = []
            while self.peek() != ("punct", close):
                item = self.value()
                if self.peek() == ("punct", ":"):       # a ramp point: pos: (r, g, b)
                    self.take()
                    item = RampPoint(item, *self.value())
                items.append(item)
                if self.peek() == ("punct", ","):
                    self.take()
            self.take("punct", close)
            return tuple(items)
        if kind == "word" and v == "node":
            return ("node", self.take("value")[1])
        return v

    def args(self):
        """(positional values, {name: value}) of a parenthesised argument list."""
        self.take("punct", "(")
        positional, named = [], {}
        while self.peek() != ("punct", ")"):
            if self.peek()[0] == "word" and self.toks[self.i + 1] == ("punct", "="):
                name = self.take()[1]
                self.take("punct", "=")
                named[name] = self.value()
            else:
                positional.append(self.value())
            if self.peek() == ("punct", ","):
                self.take()
        self.take("punct", ")")
        if self.peek()[0] != "end":
            raise ValueError(f"unexpected {self.peek()[1]!r}")
        return positional, named


def _field_value(kind: str, enum, v):
    """A printed value as the fragment field of wire kind ``kind`` holds it."""
    if kind == REF:
        return v[1] if isinstance(v, tuple) and v[:1] == ("ref",) else v
    if kind == ENUM and isinstance(v, str):
        return enum[v.upper()]
    if kind == BOOL and v in ("true", "false"):
        return v == "true"
    if kind == NODE:
        return NO_NODE if v == "none" else v[1] if isinstance(v, tuple) else v
    if kind == MATRIX16 and v == "identity":
        return IDENTITY16
    return v


def parse_fragment(text: str, name=None, span=None):
    """A fragment from the right-hand side of a dump line, e.g. ``blender add(%1, %2)``."""
    head, _, rest = text.partition("(")
    words = head.split(" ", 1)
    cls = _CLASSES[words[0]]
    r = _Reader("(" + rest)
    kw = {"name": name, "span": span}
    if cls is Output:
        kw["label"] = json.loads(words[1])
    elif words[0] in _SELECTOR:
        kw[_SELECTOR[words[0]]] = _maybe_int(words[1])
    positional, named = r.args()
    if cls is Color:
        kw.update(zip(("red", "green", "blue"), positional))
    elif cls is Blender:
        kw.update(zip(("data_a", "data_b"), positional))
    elif cls is Clamp:
        kw["min"] = {"min": True, "max": False}.get(words[1], _maybe_int(words[1]))
        kw["data"] = positional[0]
        kw.update(zip(("red", "green", "blue"), positional[1]))
    kw.update(named)
    fields = {wf.name: wf for wf in wire_fields(cls)}
    for key, v in list(kw.items()):
        if key in fields:
            kw[key] = _field_value(fields[key].kind, fields[key].enum, v)
    return cls(**kw)


def _maybe_int(word: str):
    """A selector word, or the number the printer shows for a value no enum names."""
    return int(word) if re.fullmatch(r"-?\d+", word) else word


def _comment(text: str):
    """(name, span) from a dump line's comment ``veins @ marble.mat:12:5``."""
    name, _, where = text.partition("@ ")
    return (name.strip() or None), (parse_span(where.strip()) if where else None)


def parse_material(text: str) -> Material:
    """The one material of a printout (matc.ir.printer.format_material)."""
    lines = text.rstrip("\n").split("\n")
    head, _, where = lines[0].partition(" @ ")
    if not head.startswith("material "):
        raise ValueError(f"not a material: {lines[0]!r}")
    fragments, bindings = {}, []
    for line in lines[1:]:
        b = _BINDING_LINE.match(line)
        if b:
            bindings.append(Binding(b[1], int(b[2]), parse_span(b[4]) if b[4] else None, int(b[3])))
            continue
        m = _FRAGMENT_LINE.match(line)
        if not m:
            raise ValueError(f"not a fragment line: {line!r}")
        rhs, sep, comment = m[2].rpartition("   # ")
        name, span = _comment(comment) if sep else (None, None)
        fragments[int(m[1])] = parse_fragment(rhs if sep else m[2], name, span)
    return Material(head[len("material "):], fragments, parse_span(where) if where else None, tuple(bindings))
