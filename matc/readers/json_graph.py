"""The reader of matc-graph JSON documents (the format matc.backends.json_graph
writes and documents).

A document is checked against the shipped JSON Schema
(matc/data/matc-graph.schema.json) with ``jsonschema``; by hand only what a
schema cannot say: that the text is JSON at all (parsed here, so that every
value keeps its line:col), that an integer fits a double, and that no two
fragments of a material share an id.  Every finding is an E503 naming the JSON
pointer of the offending value and pointing at it.

:func:`from_json` never raises; on any E503 the program is empty.
"""
from __future__ import annotations

import json
import math
import re
from bisect import bisect_right
from functools import lru_cache
from json.decoder import scanstring
from json.scanner import NUMBER_RE
from typing import Optional

from matc.diagnostics import Diagnostic, diag
from matc.ir.fragments import (ENUM, FRAGMENT_CLASSES, MATRIX16, NODE, NO_NODE, RAMP_POINTS, REAL, REF,
                               Material, Program, RampPoint, Span, wire_fields)
from matc.ir.formats import POINT_KEYS, SPECIAL_REALS, TYPES_BY_NAME, VERSION
from matc.limits import MAX_JSON_DEPTH
from matc.readers import schema_check
from matc.system.inputs import split_bom, without_bom

MAX_DEPTH = MAX_JSON_DEPTH
MAX_ERRORS = 100
_SURROGATE = re.compile("[\ud800-\udfff]").search
_SPAN_RE = re.compile(r"^(.*):(\d+):(\d+)(?:-(\d+):(\d+))?$", re.S)


# =========================================================================== parsing


class _SyntaxError(Exception):
    def __init__(self, message: str, pos: int):
        self.message, self.pos = message, pos


class _Doc:
    """A parsed JSON text with the source range of every value and key, by pointer."""

    _WS = re.compile(r"[ \t\n\r]*")
    _WS_CHARS = frozenset(" \t\n\r")

    def __init__(self, text: str):
        self.text = text
        self.where: dict[str, tuple[int, int]] = {}
        self.key_at: dict[str, int] = {}

    def parse(self):
        i = self._ws(0)
        v, i = self._value(i, "", 0)
        i = self._ws(i)
        if i != len(self.text):
            raise _SyntaxError("extra data after the JSON value", i)
        return v

    def _ws(self, i: int) -> int:
        # most values have no white space before them, in a document matc wrote
        # (keys and values on one line): no match is run for those
        t = self.text
        if i < len(t) and t[i] not in self._WS_CHARS:
            return i
        return self._WS.match(t, i).end()

    def _value(self, i: int, ptr: str, depth: int):
        t = self.text
        if depth > MAX_DEPTH:
            raise _SyntaxError(f"nested deeper than {MAX_DEPTH} levels", i)
        if i >= len(t):
            raise _SyntaxError("expected a value, found the end of the input", i)
        c = t[i]
        start = i
        if c == "{":
            v, i = self._object(i, ptr, depth)
        elif c == "[":
            v, i = self._array(i, ptr, depth)
        elif c == '"':
            v, i = self._string(i)
        elif c == "-" or c.isdigit():
            v, i = self._number(i)
        elif t.startswith("true", i):
            v, i = True, i + 4
        elif t.startswith("false", i):
            v, i = False, i + 5
        elif t.startswith("null", i):
            v, i = None, i + 4
        else:
            for word, rep in (("NaN", "nan"), ("Infinity", "inf"), ("-Infinity", "-inf")):
                if t.startswith(word, i):
                    raise _SyntaxError(f"{word} is not JSON; write the string \"{rep}\"", i)
            raise _SyntaxError(f"expected a value, found {t[i]!r}", i)
        self.where[ptr] = (start, i)
        return v, i

    def _string(self, i: int):
        try:
            s, end = scanstring(self.text, i + 1, True)
        except json.JSONDecodeError as e:
            raise _SyntaxError(e.msg, e.pos) from None
        if not s.isascii() and _SURROGATE(s):
            raise _SyntaxError("a string holds a lone surrogate escape, which is not text", i)
        return s, end

    def _number(self, i: int):
        m = NUMBER_RE.match(self.text, i)
        if m is None:
            if self.text.startswith("-Infinity", i):
                raise _SyntaxError("-Infinity is not JSON; write the string \"-inf\"", i)
            raise _SyntaxError("a malformed number", i)
        whole, frac, exp = m.groups()
        lit = m.group(0)
        if frac or exp:
            v = float(lit)
            if math.isinf(v):
                raise _SyntaxError(f"{lit} is beyond the range of a double; write \"inf\" or "
                                   "\"-inf\" for an infinity", i)
        elif whole == "-0":
            v = -0.0
        elif len(whole) > 40:
            raise _SyntaxError(f"the integer {lit[:20]}... is too long", i)
        else:
            v = int(lit)
        return v, m.end()

    # A key that needs no unescaping, its colon and the white space either
    # side, in one match; the white space, separator or closer and white space
    # after a value in another: the common case of a document matc wrote, in
    # two matches a member instead of a call each for the key, the colon, the
    # comma and three runs of white space.  Anything else (an escape in the
    # key, a missing colon, an end) goes the general way, which says what is wrong.
    _KEY = re.compile(r'"([^"\\\x00-\x1f]*)"[ \t\n\r]*:[ \t\n\r]*')
    _NEXT = re.compile(r"[ \t\n\r]*(?:(,)[ \t\n\r]*|([]}]))")

    def _key(self, i: int, ptr: str, out: dict):
        """(the key at ``i``, one ``out`` has not, its pointer, where its value starts)."""
        t = self.text
        m = self._KEY.match(t, i)
        if m is not None and m.group(1).isascii():
            key, j = m.group(1), m.end()
            if key in out:
                raise _SyntaxError(f"duplicate key {key!r}", i)
        else:
            if i >= len(t) or t[i] != '"':
                raise _SyntaxError("expected a key string in double quotes", i)
            key, j = self._string(i)
            if key in out:
                raise _SyntaxError(f"duplicate key {key!r}", i)
            j = self._ws(j)
            if j >= len(t) or t[j] != ":":
                raise _SyntaxError("expected ':' after the key", j)
            j = self._ws(j + 1)
        sub = f"{ptr}/{key.replace('~', '~0').replace('/', '~1')}" if "~" in key or "/" in key else f"{ptr}/{key}"
        self.key_at[sub] = i
        return key, sub, j

    def _object(self, i: int, ptr: str, depth: int):
        t = self.text
        out: dict = {}
        i = self._ws(i + 1)
        if i < len(t) and t[i] == "}":
            return out, i + 1
        after, key_match, key_at = self._after, self._KEY.match, self.key_at
        while True:
            m = key_match(t, i)
            key = m.group(1) if m is not None else ""
            if key and key.isascii() and key not in out and "~" not in key and "/" not in key:
                sub = f"{ptr}/{key}"
                key_at[sub] = i
                i = m.end()
            else:               # the rest, and what is wrong
                key, sub, i = self._key(i, ptr, out)
            out[key], i = self._value(i, sub, depth + 1)
            i, closed = after(i, "}", "an object")
            if closed:
                return out, i

    def _array(self, i: int, ptr: str, depth: int):
        t = self.text
        out: list = []
        i = self._ws(i + 1)
        if i < len(t) and t[i] == "]":
            return out, i + 1
        after = self._after
        while True:
            v, i = self._value(i, f"{ptr}/{len(out)}", depth + 1)
            out.append(v)
            i, closed = after(i, "]", "an array")
            if closed:
                return out, i

    def _after(self, i: int, closer: str, what: str):
        """After a value at ``i``: (where the next item starts, False) past a
        comma, (past ``closer``, True) at it; anything else is a syntax error."""
        m = self._NEXT.match(self.text, i)
        if m is not None:
            if m.group(1) is not None:
                return m.end(), False
            if m.group(2) == closer:
                return m.end(), True
            i = m.start(2)
        raise _SyntaxError(f"expected ',' or '{closer}' in {what}", self._ws(i))


# =========================================================================== the schema's findings, in words


_SCHEMA = "matc-graph.schema.json"
#: The arrays the schema checks item by item (``items`` and nothing on the array
#: as a whole): a wrong document's walk leaves out the items jsonschema_rs accepts.
_CHECKED_ONE_BY_ONE = (("materials",), ("materials", "*", "fragments"))


@lru_cache(maxsize=1)
def _named() -> dict:
    """The words for the schema's named parts."""
    schema = schema_check.schema(_SCHEMA)
    defs = schema["$defs"]
    return {
        id(schema): "a matc-graph object",
        id(defs["material"]): "a material object",
        id(defs["fragment"]): "a fragment object",
        id(defs["real"]): 'a number or one of "nan", "inf", "-inf", "-0.0"',
        id(defs["id"]): f'a fragment id (an integer 0..{defs["id"]["maximum"]})',
        id(defs["link"]): f'a fragment id (an integer 0..{defs["id"]["maximum"]}) or null',
        id(defs["node"]): "a node id (an integer 0..4294967295) or null",
        id(defs["span"]): 'a span "file:line:col-end_line:end_col"',
        id(defs["matrix"]): "an array of 16 numbers",
        id(defs["ramp_points"]): "an array of ramp points",
        id(defs["ramp_points"]["items"]): 'a ramp point {"pos", "red", "green", "blue"}',
    }


def _desc(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return f"an array of {len(v)}"
    return json.dumps(v, ensure_ascii=False) if isinstance(v, str) else repr(v)


def _pointer(path) -> str:
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in path)


def _findings(value) -> list[tuple[str, bool, str]]:
    """(pointer, at the key rather than the value, message) for each way ``value``
    breaks the schema."""
    named, root = _named(), schema_check.schema(_SCHEMA)
    out = []
    for p in schema_check.problems(_SCHEMA, value, MAX_ERRORS, items_of=_CHECKED_ONE_BY_ONE):
        ptr = _pointer(p.at)
        if p.kind == "unknown-key":
            allowed = ", ".join(map(repr, p.schema.get("properties", {})))
            out.append((ptr, True, f"unknown key {p.detail!r}; expected {allowed}"))
        elif p.kind == "missing-key":
            what = " (the fragment type)" if p.detail == "fragment" else ""
            out.append((ptr, False, f"missing key {p.detail!r}{what}"))
        elif p.at == ("version",):
            out.append((ptr, False, f"this matc reads version {VERSION}, got {_desc(p.detail)}"))
        else:
            out.append((ptr, False, f"expected {schema_check.words(p.schema, named, root)}, "
                                    f"got {_desc(p.detail)}"))
    return out


# =========================================================================== reading


class _Reader:
    def __init__(self, text: str, source: str, doc: _Doc):
        self.source, self.doc = source, doc
        self.lines = [0] + [m.end() for m in re.finditer("\n", text)]
        self.diags: list[Diagnostic] = []

    def span_at(self, start: int, end: int) -> Span:
        def lc(off):
            line = bisect_right(self.lines, off)
            return line, off - self.lines[line - 1] + 1
        l1, c1 = lc(start)
        l2, c2 = lc(max(end, start + 1))
        return Span(self.source, l1, c1, l2, c2)

    def span_of(self, ptr: str) -> Span:
        """Where the value at ``ptr`` is in the document: the location of a
        fragment or material that carries no "span" of its own, so that what
        later stages find in it (E201, E206, ...) points into the JSON."""
        start, end = self.doc.where.get(ptr, (0, 0))
        return self.span_at(start, end)

    def fail(self, ptr: str, message: str, key: bool = False) -> None:
        if len(self.diags) >= MAX_ERRORS:
            return
        if key and ptr in self.doc.key_at:
            start = self.doc.key_at[ptr]
            end = start + 1
        else:
            start, end = self.doc.where.get(ptr, (0, 0))
        self.diags.append(diag("E503", f"at {ptr or '/'}: {message}", self.span_at(start, end)))

    # ----------------------------------------------------------- a document the schema accepted

    def real(self, v, ptr) -> Optional[float]:
        if isinstance(v, str):
            return SPECIAL_REALS[v]
        try:
            return float(v)
        except OverflowError:
            self.fail(ptr, f"{v} is beyond the range of a double")
            return None

    def field(self, wf, v, ptr):
        k = wf.kind
        if k == REAL:
            return self.real(v, ptr)
        if k == ENUM:
            if isinstance(v, str):
                return wf.enum[v.upper()]
            try:
                return wf.enum(int(v))
            except ValueError:
                return int(v)       # a value the protocol does not define: the validator's
        if k == NODE:
            return NO_NODE if v is None else int(v)
        if k == REF:
            return None if v is None else int(v)
        if k == MATRIX16:
            return tuple(self.real(x, f"{ptr}/{i}") for i, x in enumerate(v))
        if k == RAMP_POINTS:
            return tuple(RampPoint(*(self.real(p[c], f"{ptr}/{i}/{c}") for c in POINT_KEYS))
                         for i, p in enumerate(v))
        return v

    def span_field(self, v: str) -> Span:
        f, l1, c1, l2, c2 = _SPAN_RE.match(v).groups()
        l1, c1 = int(l1), int(c1)
        return Span(f, l1, c1, int(l2) if l2 else l1, int(c2) if c2 else c1 + 1)

    def program(self, d: dict) -> Program:
        mats = tuple(self.material(m, f"/materials/{i}") for i, m in enumerate(d["materials"]))
        # A document written with spans names the input its spans point into.
        return Program(mats, d.get("source", self.source))

    def material(self, m: dict, ptr: str) -> Material:
        frags: dict = {}
        for i, f in enumerate(m["fragments"]):
            fp = f"{ptr}/fragments/{i}"
            gid = int(f["id"])
            if gid in frags:
                self.fail(f"{fp}/id", f"id {gid} is used by an earlier fragment of this material")
                continue
            frags[gid] = self.fragment(f, fp)
        span = self.span_field(m["span"]) if "span" in m else self.span_of(ptr)
        return Material(m["name"], frags, span=span)

    def fragment(self, f: dict, ptr: str):
        cls = FRAGMENT_CLASSES[TYPES_BY_NAME[f["fragment"]]]
        kwargs = {wf.name: self.field(wf, f[wf.name], f"{ptr}/{wf.name}")
                  for wf in wire_fields(cls) if wf.name in f}
        if "name" in f:
            kwargs["name"] = f["name"]
        kwargs["span"] = self.span_field(f["span"]) if "span" in f else self.span_of(ptr)
        return cls(**kwargs)


def from_json(text, source: str = "<json>") -> tuple[Program, list[Diagnostic]]:
    """Read a matc-graph document.  Never raises; on any E503 the program is empty."""
    empty = Program((), source)
    if isinstance(text, (bytes, bytearray, memoryview)):
        try:
            text = without_bom(bytes(text)).decode("utf-8")
        except UnicodeDecodeError as e:
            return empty, [diag("E503", f"the input is not UTF-8 text (byte {e.start})",
                                Span(source, 1, 1, 1, 2))]
    text = split_bom(text)[1]     # a byte-order mark is not part of the document
    doc = _Doc(text)
    reader = _Reader(text, source, doc)
    try:
        value = doc.parse()
    except _SyntaxError as e:
        return empty, [diag("E503", f"not valid JSON: {e.message}", reader.span_at(e.pos, e.pos + 1))]
    for ptr, key, message in _findings(value):
        reader.fail(ptr, message, key)
    if reader.diags:
        return empty, sorted(reader.diags, key=Diagnostic.sort_key)
    program = reader.program(value)
    if reader.diags:
        return empty, sorted(reader.diags, key=Diagnostic.sort_key)
    return program, []
