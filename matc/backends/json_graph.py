"""The JSON back-end: fragment graphs as a documented, versioned JSON format,
and the loader that reads them back.

Format "matc-graph", version 1 (schema: matc/data/matc-graph.schema.json,
generated from :func:`schema`, which reads the IR classes)::

    {
      "format": "matc-graph",
      "version": 1,
      "materials": [
        {
          "name": "gray",
          "fragments": [
            {"id": 1, "fragment": "color", "red": 0.5, "green": 0.5, "blue": 0.5},
            {"id": 2, "fragment": "output", "label": "color", "front": 1, "back": 1}
          ]
        }
      ]
    }

(the writer puts each fragment's fields on lines of their own).  Choices:

* ``"fragment"`` names the fragment type, because several fragments have a field
  called ``type`` (light, noise, blender, ramp); all other keys are the IR's
  field names, which are the published field names.
* ``id`` is the wire fragment id (1, 2, ... in the encoder's emission order), so
  the JSON and the protocol bytes of a material agree.  Links are ids or null.
  A link to a fragment that does not exist (only invalid graphs have one) gets
  an id after the last fragment's, so it stays dangling.
* Doubles: finite numbers other than -0.0 are JSON numbers written with
  Python's shortest round-trip repr; NaN, infinities and negative zero, which
  JSON numbers cannot carry (or which many JSON tools lose), are the strings
  "nan", "inf", "-inf" and "-0.0".  The loader takes a JSON number or one of
  those four strings.  NaN payloads are not kept (no meaning in materials).
* Enumerations are lowercase member names ("fade", "point_zero_to_one"); a
  value the protocol does not define (from decoded bytes) is its integer.
* Node ids (light.brdf, texture.bitmap): integers, null for "no node".
* Optional per fragment: ``"name"`` (the source binding) and ``"span"``;
  optional per material: ``"span"``; spans are "file:line:col-end_line:end_col".
  :func:`to_json` writes names always, spans (and the document's ``"source"``)
  only when asked, so that the default output does not depend on paths.  The
  loader's Program.source is the document's ``"source"`` when it has one (the
  file its spans point into), else the path it was read from.

:func:`from_json` never raises: anything that does not follow the format is an
E503 diagnostic with the JSON pointer and the line:col of the offending value,
and the program is then empty.
"""
from __future__ import annotations

import json
import math
import re
from bisect import bisect_right
from json.decoder import scanstring
from json.scanner import NUMBER_RE
from typing import Optional

from ..diagnostics import Diagnostic, diag
from ..ir import (BOOL, ENUM, FRAGMENT_CLASSES, Fragment, MATRIX16, MAX_FRAGMENTS, NAME, NO_NODE, NODE,
                  RAMP_POINTS, REAL, REF, FragmentType, Material, Program, RampPoint, Span,
                  wire_fields)
from .wire import EncodeError, lenient_order

FORMAT = "matc-graph"
VERSION = 1
SPECIAL_REALS = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "-0.0": -0.0}
RESERVED_KEYS = ("id", "fragment", "name", "span")
TYPE_NAMES = {t: t.name.lower() for t in FragmentType}
TYPES_BY_NAME = {v: k for k, v in TYPE_NAMES.items()}
MAX_DEPTH = 64
MAX_ERRORS = 100
POINT_KEYS = ("pos", "red", "green", "blue")
_SPAN_RE = re.compile(r"^(.*):(\d+):(\d+)(?:-(\d+):(\d+))?$", re.S)

DESCRIPTION = (
    "A matc fragment graph (format matc-graph, version 1): materials, each a list of Verse "
    "material fragments. 'fragment' names the fragment type; the other keys are the fragment's "
    "fields by their published names. 'id' is the wire fragment id (1, 2, ... in dependency "
    "order, as in the protocol bytes matc writes); links are ids or null. Doubles: finite "
    "numbers other than -0.0 are JSON numbers (shortest round-trip form); NaN, +infinity, "
    "-infinity and -0.0 are the strings \"nan\", \"inf\", \"-inf\" and \"-0.0\". Enumerations "
    "are lowercase names, or an integer for a value the protocol does not define. Node ids "
    "are integers, null for no node. Spans are \"file:line:col-end_line:end_col\".")


# =========================================================================== writing


def _real_out(x):
    x = float(x)
    if x != x:
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0.0 and math.copysign(1.0, x) < 0:
        return "-0.0"
    return x


def _span_out(s: Span) -> str:
    return f"{s.file}:{s.line}:{s.col}-{s.end_line}:{s.end_col}"


def _bad(material, gid, frag, what) -> EncodeError:
    return EncodeError([diag("E200", f"material {material.name!r}, fragment {gid}: {what}",
                             getattr(frag, "span", None) or material.span)])


def _value_out(wf, v, ids, material, gid, frag):
    k = wf.kind
    try:
        if k == REAL:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError
            return _real_out(v)
        if k == ENUM:
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError
            try:
                return wf.enum(v).name.lower()
            except ValueError:
                return int(v)
        if k == BOOL:
            if v not in (True, False) or not isinstance(v, (bool, int)):
                raise TypeError
            return bool(v)
        if k == NODE:
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFFFFFFFF:
                raise TypeError
            return None if v == NO_NODE else v
        if k == NAME:
            if not isinstance(v, str):
                raise TypeError
            v.encode("utf-8")
            return v
        if k == REF:
            if v is None:
                return None
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError
            return ids[v]
        if k == MATRIX16:
            if len(v) != 16:
                raise TypeError
            return [_real_out(x) for x in v]
        if k == RAMP_POINTS:
            return [dict(zip(POINT_KEYS, (_real_out(x) for x in (p.pos, p.red, p.green, p.blue))))
                    for p in v]
    except (TypeError, ValueError, AttributeError, UnicodeEncodeError):
        pass
    raise _bad(material, gid, frag, f"{wf.name} holds {v!r}, which the JSON format cannot carry")


def _material_out(material: Material, spans: bool) -> dict:
    for gid, frag in material.fragments.items():
        if not isinstance(frag, Fragment) or frag.TYPE is None:
            raise _bad(material, gid, frag, "not a fragment")
    order = lenient_order(material)
    ids = {gid: i + 1 for i, gid in enumerate(order)}
    # Links to missing fragments get ids after the last fragment's: still dangling.
    dangling = sorted({r for f in material.fragments.values() for wf in wire_fields(f)
                       if wf.kind == REF for r in [getattr(f, wf.name)]
                       if isinstance(r, int) and not isinstance(r, bool) and r not in ids})
    for r in dangling:
        ids[r] = len(ids) + 1
    frags = []
    for gid in order:
        frag = material.fragments[gid]
        out = {"id": ids[gid], "fragment": TYPE_NAMES[frag.TYPE]}
        for wf in wire_fields(frag):
            out[wf.name] = _value_out(wf, getattr(frag, wf.name), ids, material, gid, frag)
        if frag.name is not None:
            out["name"] = frag.name
        if spans and frag.span is not None:
            out["span"] = _span_out(frag.span)
        frags.append(out)
    m = {"name": material.name}
    if spans and material.span is not None:
        m["span"] = _span_out(material.span)
    m["fragments"] = frags
    return m


def _scalar(v) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _flat(v) -> bool:
    """A value written on one line: scalars, lists of scalars, objects of scalars."""
    if isinstance(v, list):
        return all(not isinstance(x, (list, dict)) for x in v)
    if isinstance(v, dict):
        return all(not isinstance(x, (list, dict)) for x in v.values())
    return True


# Objects this deep (ramp points, inside a fragment's field) go on one line.
_INLINE_DEPTH = 5


def _write(v, indent: int, out: list) -> None:
    pad = "  " * (indent + 1)
    if isinstance(v, dict) and v and not (_flat(v) and indent >= _INLINE_DEPTH):
        out.append("{\n")
        for i, (k, x) in enumerate(v.items()):
            out.append(f"{pad}{_scalar(k)}: ")
            _write(x, indent + 1, out)
            out.append(",\n" if i + 1 < len(v) else "\n")
        out.append("  " * indent + "}")
    elif isinstance(v, list) and v and not _flat(v):
        out.append("[\n")
        for i, x in enumerate(v):
            out.append(pad)
            _write(x, indent + 1, out)
            out.append(",\n" if i + 1 < len(v) else "\n")
        out.append("  " * indent + "]")
    elif isinstance(v, dict):
        out.append("{" + ", ".join(f"{_scalar(k)}: {_scalar(x)}" for k, x in v.items()) + "}")
    elif isinstance(v, list):
        out.append("[" + ", ".join(_scalar(x) for x in v) + "]")
    else:
        out.append(_scalar(v))


def to_json(program: Program, *, spans: bool = False) -> str:
    """The program as a matc-graph document: 2-space indent, keys in a fixed
    order (fields in wire order), one line per field, a trailing newline.
    Raises EncodeError (E200) for a field value of the wrong type."""
    doc: dict = {"format": FORMAT, "version": VERSION}
    if spans and program.source is not None:
        doc["source"] = program.source
    doc["materials"] = [_material_out(m, spans) for m in program.materials]
    out: list[str] = []
    _write(doc, 0, out)
    return "".join(out) + "\n"


# =========================================================================== schema


def _enum_schema(enum) -> dict:
    return {"anyOf": [{"enum": [m.name.lower() for m in enum]},
                      {"type": "integer", "minimum": 0, "maximum": 255,
                       "description": "a value the protocol does not define"}]}


_KIND_SCHEMA = {
    REAL: {"$ref": "#/$defs/real"}, BOOL: {"type": "boolean"}, NODE: {"$ref": "#/$defs/node"},
    NAME: {"type": "string"}, REF: {"$ref": "#/$defs/link"}, MATRIX16: {"$ref": "#/$defs/matrix"},
    RAMP_POINTS: {"$ref": "#/$defs/ramp_points"},
}


def _required(cls) -> list[str]:
    import dataclasses
    return [f.name for f in dataclasses.fields(cls) if "kind" in f.metadata
            and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]


def schema() -> dict:
    """The JSON Schema (draft 2020-12) of the format, derived from the IR."""
    defs: dict = {
        "real": {"description": "a double: a JSON number, or \"nan\", \"inf\", \"-inf\", \"-0.0\"",
                 "anyOf": [{"type": "number"}, {"enum": list(SPECIAL_REALS)}]},
        "id": {"type": "integer", "minimum": 0, "maximum": MAX_FRAGMENTS},
        "link": {"anyOf": [{"$ref": "#/$defs/id"}, {"type": "null"}]},
        "node": {"anyOf": [{"type": "integer", "minimum": 0, "maximum": 0xFFFFFFFF},
                           {"type": "null"}]},
        "span": {"type": "string", "pattern": r"^.*:[0-9]+:[0-9]+(-[0-9]+:[0-9]+)?$"},
        "matrix": {"type": "array", "items": {"$ref": "#/$defs/real"},
                   "minItems": 16, "maxItems": 16, "description": "row-major"},
        "ramp_points": {"type": "array", "items": {
            "type": "object", "properties": {k: {"$ref": "#/$defs/real"} for k in POINT_KEYS},
            "required": list(POINT_KEYS), "additionalProperties": False}},
    }
    variants = []
    for t, cls in FRAGMENT_CLASSES.items():
        props: dict = {"id": {"$ref": "#/$defs/id"}, "fragment": {"const": TYPE_NAMES[t]}}
        for wf in wire_fields(cls):
            props[wf.name] = _enum_schema(wf.enum) if wf.kind == ENUM else _KIND_SCHEMA[wf.kind]
        props["name"] = {"type": "string", "description": "the source binding"}
        props["span"] = {"$ref": "#/$defs/span"}
        key = f"fragment_{TYPE_NAMES[t]}"
        defs[key] = {"type": "object", "properties": props,
                     "required": ["id", "fragment"] + _required(cls),
                     "additionalProperties": False}
        variants.append({"$ref": f"#/$defs/{key}"})
    defs["fragment"] = {"type": "object", "required": ["fragment"],
                        "properties": {"fragment": {"enum": list(TYPES_BY_NAME)}},
                        "oneOf": variants}
    defs["material"] = {"type": "object", "required": ["name", "fragments"],
                        "additionalProperties": False,
                        "properties": {"name": {"type": "string"}, "span": {"$ref": "#/$defs/span"},
                                       "fragments": {"type": "array",
                                                     "items": {"$ref": "#/$defs/fragment"}}}}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://matc.example/schema/matc-graph-1.json",
        "title": "matc fragment graph, version 1",
        "description": DESCRIPTION,
        "type": "object",
        "required": ["format", "version", "materials"],
        "additionalProperties": False,
        "properties": {
            "format": {"const": FORMAT},
            "version": {"const": VERSION},
            "source": {"type": "string", "description": "the compiled input, when spans are written"},
            "materials": {"type": "array", "items": {"$ref": "#/$defs/material"}},
        },
        "$defs": defs,
    }


def schema_text() -> str:
    return json.dumps(schema(), indent=2, ensure_ascii=False) + "\n"


# =========================================================================== reading


class _SyntaxError(Exception):
    def __init__(self, message: str, pos: int):
        self.message, self.pos = message, pos


class _Doc:
    """A parsed JSON text with the source range of every value and key, by pointer."""

    _WS = re.compile(r"[ \t\n\r]*")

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
        return self._WS.match(self.text, i).end()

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
        if any(0xD800 <= ord(ch) <= 0xDFFF for ch in s):
            raise _SyntaxError("a string holds a lone surrogate escape, which is not text", i)
        return s, end

    def _number(self, i: int):
        if self.text.startswith("-Infinity", i):
            raise _SyntaxError("-Infinity is not JSON; write the string \"-inf\"", i)
        m = NUMBER_RE.match(self.text, i)
        if m is None:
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

    def _object(self, i: int, ptr: str, depth: int):
        t = self.text
        out: dict = {}
        i = self._ws(i + 1)
        if i < len(t) and t[i] == "}":
            return out, i + 1
        while True:
            if i >= len(t) or t[i] != '"':
                raise _SyntaxError("expected a key string in double quotes", i)
            kstart = i
            key, i = self._string(i)
            sub = f"{ptr}/{key.replace('~', '~0').replace('/', '~1')}"
            if key in out:
                raise _SyntaxError(f"duplicate key {key!r}", kstart)
            self.key_at[sub] = kstart
            i = self._ws(i)
            if i >= len(t) or t[i] != ":":
                raise _SyntaxError("expected ':' after the key", i)
            i = self._ws(i + 1)
            out[key], i = self._value(i, sub, depth + 1)
            i = self._ws(i)
            if i < len(t) and t[i] == ",":
                i = self._ws(i + 1)
                continue
            if i < len(t) and t[i] == "}":
                return out, i + 1
            raise _SyntaxError("expected ',' or '}' in an object", i)

    def _array(self, i: int, ptr: str, depth: int):
        t = self.text
        out: list = []
        i = self._ws(i + 1)
        if i < len(t) and t[i] == "]":
            return out, i + 1
        while True:
            v, i = self._value(i, f"{ptr}/{len(out)}", depth + 1)
            out.append(v)
            i = self._ws(i)
            if i < len(t) and t[i] == ",":
                i = self._ws(i + 1)
                continue
            if i < len(t) and t[i] == "]":
                return out, i + 1
            raise _SyntaxError("expected ',' or ']' in an array", i)


class _Loader:
    def __init__(self, text: str, source: str, doc: Optional[_Doc]):
        self.source, self.doc = source, doc
        self.lines = [0] + [m.end() for m in re.finditer("\n", text)]
        self.diags: list[Diagnostic] = []

    # ----------------------------------------------------------- locations

    def span_at(self, start: int, end: int) -> Span:
        def lc(off):
            line = bisect_right(self.lines, off)
            return line, off - self.lines[line - 1] + 1
        l1, c1 = lc(start)
        l2, c2 = lc(max(end, start + 1))
        return Span(self.source, l1, c1, l2, c2)

    def fail(self, ptr: str, message: str, key: bool = False) -> None:
        if len(self.diags) >= MAX_ERRORS:
            return
        if key and ptr in self.doc.key_at:
            start = self.doc.key_at[ptr]
            end = start + 1
        else:
            start, end = self.doc.where.get(ptr, (0, 0))
        span = self.span_at(start, end)
        self.diags.append(diag("E503", f"at {ptr or '/'}: {message}", span))

    # ----------------------------------------------------------- values

    @staticmethod
    def _desc(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if v is None:
            return "null"
        if isinstance(v, (dict, list)):
            return "an object" if isinstance(v, dict) else "an array"
        return json.dumps(v, ensure_ascii=False) if isinstance(v, str) else repr(v)

    @staticmethod
    def _int(v) -> Optional[int]:
        if isinstance(v, bool):
            return None
        if isinstance(v, int):
            return v
        if isinstance(v, float) and v.is_integer() and not (v == 0 and math.copysign(1, v) < 0):
            return int(v)     # JSON Schema counts 1.0 as an integer too
        return None

    def real(self, v, ptr):
        if isinstance(v, bool):
            pass
        elif isinstance(v, float):
            return v
        elif isinstance(v, int):
            try:
                return float(v)
            except OverflowError:
                self.fail(ptr, f"{v} is beyond the range of a double")
                return None
        elif isinstance(v, str) and v in SPECIAL_REALS:
            return SPECIAL_REALS[v]
        self.fail(ptr, f"expected a number or one of \"nan\", \"inf\", \"-inf\", \"-0.0\", "
                       f"got {self._desc(v)}")
        return None

    def ident(self, v, ptr, what="a fragment id") -> Optional[int]:
        n = self._int(v)
        if n is None or not 0 <= n <= MAX_FRAGMENTS:
            self.fail(ptr, f"expected {what} (an integer 0..{MAX_FRAGMENTS}), got {self._desc(v)}")
            return None
        return n

    def field(self, wf, v, ptr):
        """(ok, value) for one fragment field."""
        k = wf.kind
        if k == REAL:
            x = self.real(v, ptr)
            return x is not None, x
        if k == ENUM:
            if isinstance(v, str) and v == v.lower():
                try:
                    return True, wf.enum[v.upper()]
                except KeyError:
                    pass
            n = self._int(v)
            if n is not None and 0 <= n <= 255:
                try:
                    return True, wf.enum(n)
                except ValueError:
                    return True, n
            names = ", ".join(f'"{m.name.lower()}"' for m in wf.enum)
            self.fail(ptr, f"expected one of {names}, got {self._desc(v)}")
            return False, None
        if k == BOOL:
            if isinstance(v, bool):
                return True, v
            self.fail(ptr, f"expected true or false, got {self._desc(v)}")
            return False, None
        if k == NODE:
            if v is None:
                return True, NO_NODE
            n = self._int(v)
            if n is not None and 0 <= n <= 0xFFFFFFFF:
                return True, n
            self.fail(ptr, f"expected a node id (an integer 0..4294967295) or null, "
                           f"got {self._desc(v)}")
            return False, None
        if k == NAME:
            if isinstance(v, str):
                return True, v
            self.fail(ptr, f"expected a string, got {self._desc(v)}")
            return False, None
        if k == REF:
            if v is None:
                return True, None
            n = self.ident(v, ptr, "a fragment id or null")
            return n is not None, n
        if k == MATRIX16:
            if not isinstance(v, list) or len(v) != 16:
                self.fail(ptr, f"expected an array of 16 numbers, got {self._desc(v)}"
                               + (f" of {len(v)}" if isinstance(v, list) else ""))
                return False, None
            xs = [self.real(x, f"{ptr}/{i}") for i, x in enumerate(v)]
            return all(x is not None for x in xs), tuple(xs)
        if k == RAMP_POINTS:
            if not isinstance(v, list):
                self.fail(ptr, f"expected an array of ramp points, got {self._desc(v)}")
                return False, None
            pts, ok = [], True
            for i, p in enumerate(v):
                pp = f"{ptr}/{i}"
                if not isinstance(p, dict):
                    self.fail(pp, f"expected a ramp point {{\"pos\", \"red\", \"green\", \"blue\"}}, "
                                  f"got {self._desc(p)}")
                    ok = False
                    continue
                ok &= self.keys(p, pp, POINT_KEYS, POINT_KEYS)
                xs = [self.real(p[k2], f"{pp}/{k2}") if k2 in p else None for k2 in POINT_KEYS]
                if any(x is None for x in xs):
                    ok = False
                else:
                    pts.append(RampPoint(*xs))
            return ok, tuple(pts)
        raise AssertionError(k)  # pragma: no cover

    def keys(self, obj: dict, ptr: str, allowed, required) -> bool:
        ok = True
        for k in obj:
            if k not in allowed:
                sub = f"{ptr}/{k.replace('~', '~0').replace('/', '~1')}"
                self.fail(sub, f"unknown key {k!r}; expected {', '.join(map(repr, allowed))}",
                          key=True)
                ok = False
        for k in required:
            if k not in obj:
                self.fail(ptr, f"missing key {k!r}")
                ok = False
        return ok

    def span_field(self, v, ptr) -> tuple[bool, Optional[Span]]:
        m = _SPAN_RE.match(v) if isinstance(v, str) else None
        if m is None:
            self.fail(ptr, f"expected a span \"file:line:col-end_line:end_col\", got {self._desc(v)}")
            return False, None
        f, l1, c1, l2, c2 = m.groups()
        l1, c1 = int(l1), int(c1)
        return True, Span(f, l1, c1, int(l2) if l2 else l1, int(c2) if c2 else c1 + 1)

    # ----------------------------------------------------------- structure

    def program(self, d) -> Optional[Program]:
        if not isinstance(d, dict):
            self.fail("", f"expected a matc-graph object, got {self._desc(d)}")
            return None
        ok = self.keys(d, "", ("format", "version", "source", "materials"),
                       ("format", "version", "materials"))
        if "format" in d and d["format"] != FORMAT:
            self.fail("/format", f"expected \"{FORMAT}\", got {self._desc(d['format'])}")
            return None
        if "version" in d and (self._int(d["version"]) != VERSION or isinstance(d["version"], bool)):
            self.fail("/version", f"this matc reads version {VERSION}, got {self._desc(d['version'])}")
            return None
        if "source" in d and not isinstance(d["source"], str):
            self.fail("/source", f"expected a string, got {self._desc(d['source'])}")
            ok = False
        mats = d.get("materials", [])
        if not isinstance(mats, list):
            self.fail("/materials", f"expected an array, got {self._desc(mats)}")
            return None
        out = [self.material(m, f"/materials/{i}") for i, m in enumerate(mats)]
        if not ok or any(m is None for m in out):
            return None
        # A document written with spans names the input its spans point into.
        return Program(tuple(out), d.get("source", self.source))

    def material(self, m, ptr) -> Optional[Material]:
        if not isinstance(m, dict):
            self.fail(ptr, f"expected a material object, got {self._desc(m)}")
            return None
        ok = self.keys(m, ptr, ("name", "span", "fragments"), ("name", "fragments"))
        name = m.get("name", "")
        if not isinstance(name, str):
            self.fail(f"{ptr}/name", f"expected a string, got {self._desc(name)}")
            ok = False
        span = None
        if "span" in m:
            good, span = self.span_field(m["span"], f"{ptr}/span")
            ok &= good
        frags_in = m.get("fragments", [])
        if not isinstance(frags_in, list):
            self.fail(f"{ptr}/fragments", f"expected an array, got {self._desc(frags_in)}")
            return None
        frags: dict = {}
        for i, f in enumerate(frags_in):
            fp = f"{ptr}/fragments/{i}"
            got = self.fragment(f, fp)
            if got is None:
                ok = False
                continue
            gid, frag = got
            if gid in frags:
                self.fail(f"{fp}/id", f"id {gid} is used by an earlier fragment of this material")
                ok = False
                continue
            frags[gid] = frag
        return Material(name, frags, span=span) if ok else None

    def fragment(self, f, ptr):
        if not isinstance(f, dict):
            self.fail(ptr, f"expected a fragment object, got {self._desc(f)}")
            return None
        tname = f.get("fragment")
        if tname not in TYPES_BY_NAME:
            if "fragment" not in f:
                self.fail(ptr, "missing key 'fragment' (the fragment type)")
            else:
                self.fail(f"{ptr}/fragment", f"expected a fragment type ({', '.join(TYPES_BY_NAME)}), "
                                             f"got {self._desc(tname)}")
            return None
        cls = FRAGMENT_CLASSES[TYPES_BY_NAME[tname]]
        fields = wire_fields(cls)
        allowed = RESERVED_KEYS + tuple(wf.name for wf in fields)
        ok = self.keys(f, ptr, allowed, ("id",) + tuple(_required(cls)))
        gid = self.ident(f["id"], f"{ptr}/id") if "id" in f else None
        ok &= gid is not None
        kwargs = {}
        for wf in fields:
            if wf.name in f:
                good, v = self.field(wf, f[wf.name], f"{ptr}/{wf.name}")
                ok &= good
                kwargs[wf.name] = v
        if "name" in f:
            if isinstance(f["name"], str):
                kwargs["name"] = f["name"]
            else:
                self.fail(f"{ptr}/name", f"expected a string, got {self._desc(f['name'])}")
                ok = False
        if "span" in f:
            good, kwargs["span"] = self.span_field(f["span"], f"{ptr}/span")
            ok &= good
        return (gid, cls(**kwargs)) if ok else None


def from_json(text, source: str = "<json>") -> tuple[Program, list[Diagnostic]]:
    """Read a matc-graph document.  Never raises; on any E503 the program is empty."""
    empty = Program((), source)
    if isinstance(text, (bytes, bytearray, memoryview)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as e:
            return empty, [diag("E503", f"the input is not UTF-8 text (byte {e.start})",
                                Span(source, 1, 1, 1, 2))]
    if text.startswith("\ufeff"):
        text = text[1:]           # a byte-order mark is not part of the document
    doc = _Doc(text)
    loader = _Loader(text, source, doc)
    try:
        value = doc.parse()
    except _SyntaxError as e:
        span = loader.span_at(e.pos, e.pos + 1)
        return empty, [diag("E503", f"not valid JSON: {e.message}", span)]
    program = loader.program(value)
    if loader.diags or program is None:
        return empty, sorted(loader.diags, key=Diagnostic.sort_key)
    return program, []
