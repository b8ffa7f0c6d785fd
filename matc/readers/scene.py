"""Scene files: what the scene a material is used in really has.

A scene file (JSON, schema ``matc/data/matc-scene.schema.json``, described
in matc-bake(1)) says which outputs (and sides) the scene renders, which
geometry layers and bitmap nodes exist, which path alternatives take, and
the lights, environment, normal, viewer and animation values of a bake.  Every
key is optional; a missing key means "the scene does not restrict this".

``apply_scene(material, scene)`` turns a material into what that scene
needs: outputs and sides the scene does not render are dropped; every
alternative is replaced by the path it takes, and what only the other path
used is dropped; then it reports each drop (N704) and every layer or bitmap
that what remains reads but the scene lacks (E700).  ``compile``, ``lint``
and ``bake`` all apply it before the pass pipeline.

Alternative choice: per fragment (``"alternatives": {"name or id": "a"}``),
else the scene's ``"alternative"``: "a", "b", or "auto" (the default): path
A when everything A reads (layers, bitmaps) exists in the scene, else B when
B's does, else A (whose missing inputs are then reported).  A chosen path
that is not linked gives way to the other.

This module does not import numpy: compile and lint use it.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from json.decoder import scanstring
from typing import Mapping, Optional

from matc.ir.context import (DEFAULT_LAYERS, BakeContext, Environment, LightSource, POINT_LAYERS,
                      normalize)
from matc.diagnostics import Diagnostic, MatcError, dedupe, diag
from matc.display import display, display_path
from matc.ir.fragments import NO_NODE, Alternative, Material, Output, Span, links, relink
from matc.limits import MAX_JSON_DEPTH, MAX_TEXT_BYTES
from matc.readers import schema_check
from matc.semantics.table import bitmap_node, geometry_layers

SIDES = ("front", "back")


@dataclass(frozen=True)
class Scene:
    path: Optional[str] = None
    outputs: Optional[Mapping[str, frozenset]] = None     # label -> sides rendered
    layers: Optional[Mapping[str, object]] = None         # name -> bake source (None: exists, no source)
    layer_ranges: Mapping[str, tuple] = field(default_factory=dict)   # name -> per channel (lo, hi)
    bitmaps: Optional[Mapping[int, Optional[str]]] = None  # node -> image file (None: exists, no file)
    alternative: str = "auto"
    alternatives: Mapping = field(default_factory=dict)
    lights: Optional[tuple] = None
    environment: Optional[Environment] = None
    normal: Optional[tuple] = None
    view: Optional[tuple] = None
    up: Optional[tuple] = None
    time: Optional[float] = None
    animations: Mapping = field(default_factory=dict)

    def choice(self, fid: int, name: Optional[str]) -> str:
        for key in (str(fid), name):
            if key is not None and key in self.alternatives:
                return self.alternatives[key]
        return self.alternative

    def context(self, base: Optional[BakeContext] = None) -> BakeContext:
        """``base`` (default: the default context) with what the scene says."""
        ctx = base or BakeContext()
        ch: dict = {}
        if self.layers is not None:
            ch["layers"] = {k: (v if v is not None else DEFAULT_LAYERS.get(k))
                            for k, v in self.layers.items()
                            if v is not None or k in DEFAULT_LAYERS}
        if self.layer_ranges:
            ch["layer_ranges"] = dict(self.layer_ranges)
        if self.bitmaps is not None:
            ch["bitmaps"] = {k: v for k, v in self.bitmaps.items() if v is not None}
        for name in ("lights", "environment", "normal", "view", "up", "time"):
            v = getattr(self, name)
            if v is not None:
                ch[name] = v
        if self.animations:
            ch["animations"] = dict(self.animations)
        if self.alternative in ("a", "b"):
            ch["alternative"] = self.alternative
        if self.alternatives:
            ch["alternatives"] = dict(self.alternatives)
        return ctx.replace(**ch)


# --------------------------------------------------------------------------- reading


class _Bad(Exception):
    """What is wrong, and where: ``at`` is the path of keys and indices to the
    offending value (a JSON pointer as a tuple), so it can be given a line:col."""

    def __init__(self, message: str, at: tuple = ()):
        super().__init__(message)
        self.at = tuple(at)


def _name(at: tuple) -> str:
    """``lights[0].direction``: the value at ``at`` as the messages name it."""
    out = ""
    for part in at:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + display(str(part))
    return out or "the scene"


def _kind(v) -> str:
    """What a JSON value is, in a few words (never the whole value: it may be huge)."""
    if v is None or isinstance(v, bool):
        return json.dumps(v)
    if isinstance(v, str):
        return f"the string \"{display(v)}\""
    if isinstance(v, (int, float)):
        shown = repr(v)
        return shown if len(shown) <= 20 else "a number"
    return "an object" if isinstance(v, dict) else f"an array of {len(v)}"


def _num(v, at, finite: bool = False) -> float:
    try:
        x = float(v)
    except OverflowError:                 # an integer of hundreds of digits: as 1e400 reads
        x = math.inf if v > 0 else -math.inf
    if finite and not math.isfinite(x):
        raise _Bad(f"{_name(at)} must be a finite number; this one is beyond the range of a double", at)
    return x


def _vec3(v, at, finite: bool = False):
    return tuple(_num(x, (*at, i), finite) for i, x in enumerate(v))


def _color(v, at):
    """A colour of a light, the environment or an animation: finite numbers."""
    if isinstance(v, list):
        return _vec3(v, at, finite=True)
    return (_num(v, at, finite=True),) * 3


def _direction(v, at, what: str):
    try:
        return normalize(_vec3(v, at, finite=True), what)
    except MatcError as e:               # all zeros
        raise _Bad(e.diagnostics[0].message, at) from None


def _not_a_node(node, at) -> _Bad:
    shown = _kind(node) if not isinstance(node, (int, float)) or isinstance(node, bool) else "the number"
    return _Bad(f"bitmaps: {shown} is not a node id (an integer from 0 to {NO_NODE - 1})", at)


def _node_id(node, at) -> int:
    """A bitmap node id the schema let through (an integer, or a string of at
    most 10 digits): below NO_NODE, which a pattern cannot say."""
    n = int(node)
    if not 0 <= n < NO_NODE:
        raise _not_a_node(node, at)
    return n


def _file(base: str, p: str) -> str:
    return p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))


_SCHEMA = "matc-scene.schema.json"


@lru_cache(maxsize=1)
def _named() -> dict:
    """The words for the scene schema's named parts."""
    root = schema_check.schema(_SCHEMA)
    defs = root["$defs"]
    props = root["properties"]
    return {
        id(root): "an object",
        id(defs["vec3"]): "a list of three numbers",
        id(defs["color"]): "a number or a list of three numbers",
        id(defs["layerSource"]): (f"a layer source ({', '.join(POINT_LAYERS)}), a number, a list of three "
                                  "numbers or null"),
        id(props["outputs"]): "a list of labels or an object label -> sides",
        id(props["layers"]): "a list of names or an object name -> source",
        id(defs["layerDeclaration"]["properties"]["range"]): "[lo, hi] or three [lo, hi] (one per channel)",
        id(props["bitmaps"]): "a list of node ids or an object node id -> image file",
    }


def _schema_problem(d) -> Optional[_Bad]:
    """The first way ``d`` breaks the shipped scene schema, in words."""
    root = schema_check.schema(_SCHEMA)
    bitmap_ids = (root["properties"]["bitmaps"]["oneOf"][0]["items"],
                  root["properties"]["bitmaps"]["oneOf"][1]["propertyNames"])
    for p in schema_check.problems(_SCHEMA, d, limit=1):
        where = _name(p.at[:-1]) if p.kind == "unknown-key" else _name(p.at)
        if p.kind == "unknown-key":
            allowed = ", ".join(p.schema.get("properties", {}))
            return _Bad(f"{where} has unknown key '{display(p.detail)}' (allowed: {allowed})", p.at)
        if p.kind == "missing-key":
            return _Bad(f"{where} needs a '{display(p.detail)}'", p.at)
        if any(p.schema is part for part in bitmap_ids):
            return _not_a_node(p.detail, p.at)
        return _Bad(f"{where} must be {schema_check.words(p.schema, _named(), root)}, not {_kind(p.detail)}",
                    p.at)
    return None


def parse_scene(data, path: str = "<scene>", text: Optional[str] = None) -> Scene:
    """A Scene from decoded JSON; raises MatcError(E702) naming what is wrong.
    ``text``: the JSON it was decoded from, so the error can point into it."""
    try:
        _check_strings(data, text)
        bad = _schema_problem(data)
        if bad is not None:
            raise bad
        return Scene(**_scene_fields(data, path))
    except _Bad as e:
        span = _locate(text, e.at, path) if text is not None else None
        raise MatcError([diag("E702", str(e) if span else f"{display_path(path)}: {e}", span)]) from None


def _scene_fields(d: dict, path: str) -> dict:
    """The Scene's fields from a document the schema accepted: what is left to
    check is what a schema cannot say (finite numbers, a direction that is not
    zero, a node id below 0xFFFFFFFF)."""
    base = os.path.dirname(os.path.abspath(path)) if not path.startswith("<") else os.getcwd()
    kw: dict = {"path": path}
    if "outputs" in d:
        o = d["outputs"]
        kw["outputs"] = ({x: frozenset(SIDES) for x in o} if isinstance(o, list)
                         else {label: frozenset(sides) for label, sides in o.items()})
    if "layers" in d:
        kw["layers"] = _layers(d["layers"])
        kw["layer_ranges"] = _layer_ranges(d["layers"])
    if "bitmaps" in d:
        b = d["bitmaps"]
        kw["bitmaps"] = ({_node_id(x, ("bitmaps", i)): None for i, x in enumerate(b)} if isinstance(b, list)
                         else {_node_id(node, ("bitmaps", node)): None if f is None else _file(base, f)
                               for node, f in b.items()})
    if "alternative" in d:
        kw["alternative"] = d["alternative"]
    if "alternatives" in d:
        kw["alternatives"] = dict(d["alternatives"])
    if "lights" in d:
        kw["lights"] = _lights(d["lights"])
    if "environment" in d:
        kw["environment"] = _environment(d["environment"], base)
    for name in ("normal", "view", "up"):
        if name in d:
            kw[name] = _direction(d[name], (name,), name)
    if "time" in d:
        kw["time"] = _num(d["time"], ("time",), finite=True)
    if "animations" in d:
        kw["animations"] = {k: _color(v, ("animations", k)) for k, v in d["animations"].items()}
    return kw


def _layers(la) -> dict:
    if isinstance(la, list):
        return {x: None for x in la}
    layers = {}
    for name, src in la.items():
        at = ("layers", name)
        if isinstance(src, dict):       # {"source": ..., "range": ...}
            src, at = src.get("source"), at + ("source",)
        if src is None or isinstance(src, str):
            layers[name] = src
        elif isinstance(src, list):
            layers[name] = _vec3(src, at)
        else:
            layers[name] = (_num(src, at),)   # any number: a layer stands for surface values
    return layers


def _layer_ranges(la) -> dict:
    """name -> per channel (lo, hi), for the layers that declare a range."""
    out = {}
    if isinstance(la, dict):
        for name, decl in la.items():
            if isinstance(decl, dict):
                r = decl["range"]
                per = r if isinstance(r[0], list) else [r] * 3
                out[name] = tuple(_interval(iv, ("layers", name, "range") + ((i,) if per is r else ()))
                                  for i, iv in enumerate(per))
    return out


def _interval(iv, at) -> tuple:
    lo, hi = _num(iv[0], at + (0,)), _num(iv[1], at + (1,))
    if not lo <= hi:
        raise _Bad(f"{_name(at)} must be [lo, hi] with lo <= hi, not [{lo:g}, {hi:g}]", at)
    return (lo, hi)


def _lights(ls: list) -> tuple:
    lights = []
    for i, light in enumerate(ls):
        at = ("lights", i)
        kind = light.get("type", "directional")
        if kind == "directional":
            vec = _direction(light.get("direction", [0, 0, 1]), (*at, "direction"), "light direction")
        else:
            vec = _vec3(light["position"], (*at, "position"), finite=True)
        lights.append(LightSource(kind, vec, _color(light.get("color", [1, 1, 1]), (*at, "color"))))
    return tuple(lights)


def _environment(e: dict, base: str) -> Environment:
    at = ("environment",)
    kind = e.get("type", "uniform")
    if kind == "uniform":
        return Environment("uniform", color=_color(e.get("color", 0.2), (*at, "color")))
    if kind == "sky":
        return Environment("sky", zenith=_color(e.get("zenith", [0.6, 0.7, 0.9]), (*at, "zenith")),
                           ground=_color(e.get("ground", [0.2, 0.18, 0.15]), (*at, "ground")))
    return Environment("image", file=_file(base, e["file"]))


_SURROGATE = re.compile("[\ud800-\udfff]")
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")


def _check_strings(data, text: Optional[str]) -> None:
    """Refuse a lone surrogate (``"\\ud800"``) in any key or string: it is not
    text, and no file name, terminal or encoder takes it.  Only a text with such
    an escape is walked (without one, json.loads cannot make a surrogate)."""
    if text is not None and not _SURROGATE_ESCAPE.search(text):
        return
    stack = [(data, ())]
    while stack:
        v, at = stack.pop()
        if isinstance(v, str):
            if _SURROGATE.search(v):
                raise _Bad(f"{_name(at)} holds a lone surrogate escape (\\ud800 to \\udfff), which is not text", at)
        elif isinstance(v, dict):
            for k, x in v.items():
                if _SURROGATE.search(k):
                    raise _Bad(f"a key of {_name(at)} holds a lone surrogate escape, which is not text", (*at, k))
                stack.append((x, (*at, k)))
        elif isinstance(v, list):
            stack.extend((x, (*at, i)) for i, x in enumerate(v))


def load_scene(path: str) -> Scene:
    """Read and check a scene file; raises MatcError(E702)."""
    from matc.system.inputs import ReadError, read_file, without_bom
    from matc.report import remember_source
    try:
        raw = read_file(path, MAX_TEXT_BYTES)
    except ReadError as e:       # "cannot read NAME: why"
        raise MatcError([diag("E702", str(e).replace("cannot read ", "cannot read scene ", 1))])
    raw = without_bom(raw)      # a byte-order mark is not JSON
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        remember_source(path, raw.decode("utf-8", "replace"))      # for the caret
        raise _not_json(path, "it is not UTF-8 text", _byte_span(raw, e.start, path)) from None
    remember_source(path, text)
    return parse_scene(_decode(text, raw, path), path, text)


def _decode(text: str, raw: bytes, path: str):
    """json.loads, once the nesting is known to be shallow (json.loads
    recurses) and without NaN and Infinity, which are not JSON."""
    deep = _too_deep(raw)
    if deep is not None:
        raise _not_json(path, f"it is nested deeper than {MAX_JSON_DEPTH} levels", _byte_span(raw, deep, path))

    def constant(word):
        raise _Constant(word)
    try:
        return json.loads(text, parse_constant=constant)
    except _Constant as e:
        at = _word_offset(raw, e.args[0].encode())
        raise _not_json(path, f"{e.args[0]} is not JSON (a scene's numbers are finite)",
                        _byte_span(raw, at, path) if at is not None else None) from None
    except json.JSONDecodeError as e:
        raise _not_json(path, e.msg, Span(path, e.lineno, e.colno, e.lineno, e.colno + 1)) from None
    except (ValueError, RecursionError) as e:       # an integer of thousands of digits
        raise _not_json(path, display(str(e)), None) from None


class _Constant(Exception):
    pass


def _not_json(path: str, why: str, span: Optional[Span]) -> MatcError:
    return MatcError([diag("E702", f"{display_path(path)} is not JSON: {why}", span)])


# JSON strings and brackets, as bytes: enough to measure nesting without decoding.
_JSON_STRING = re.compile(rb'"(?:[^"\\]++|\\.)*+"', re.S)
_JSON_TOKEN = re.compile(rb'"(?:[^"\\]++|\\.)*+"|[\[\]{}]', re.S)
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def _too_deep(raw: bytes) -> Optional[int]:
    """The offset of the first bracket nested deeper than MAX_JSON_DEPTH, or
    None.  First, at C speed: strings removed, brackets kept, and innermost
    pairs removed round by round (a round removes one or two levels); only a
    text still not empty after MAX_JSON_DEPTH // 2 rounds is scanned bracket by
    bracket."""
    skeleton = _JSON_STRING.sub(b"", raw).translate(None, _NOT_BRACKETS)
    for _ in range(MAX_JSON_DEPTH // 2):
        if not skeleton:
            return None
        skeleton = skeleton.replace(b"[]", b"").replace(b"{}", b"")
    if not skeleton:
        return None
    depth = 0
    for m in _JSON_TOKEN.finditer(raw):
        c = raw[m.start()]
        if c in b"[{":
            depth += 1
            if depth > MAX_JSON_DEPTH:
                return m.start()
        elif c in b"]}":
            depth -= 1
    return None


def _word_offset(raw: bytes, word: bytes) -> Optional[int]:
    """Where ``word`` (NaN, Infinity) first stands outside a string."""
    for m in re.finditer(rb'"(?:[^"\\]++|\\.)*+"|' + re.escape(word), raw, re.S):
        if raw[m.start()] != 0x22:
            return m.start()
    return None


def _byte_span(raw: bytes, offset: int, path: str) -> Span:
    line = raw.count(b"\n", 0, offset) + 1
    start = raw.rfind(b"\n", 0, offset) + 1
    col = len(raw[start:offset].decode("utf-8", "replace")) + 1
    return Span(path, line, col, line, col + 1)


def _locate(text: str, at: tuple, path: str) -> Optional[Span]:
    """Where the value at ``at`` is in ``text`` (the last of duplicate keys, as
    json.loads keeps it): walked along the path only, each value on the way
    skipped at C speed."""
    skip = json.JSONDecoder().raw_decode
    ws = re.compile(r"[ \t\n\r]*")
    i = ws.match(text).end()
    try:
        for part in at:
            if text[i] == "{":
                found, i = None, ws.match(text, i + 1).end()
                while text[i] == '"':
                    key, i = scanstring(text, i + 1)
                    i = ws.match(text, ws.match(text, i).end() + 1).end()     # past ':'
                    if key == part:
                        found = i
                    i = ws.match(text, skip(text, i)[1]).end()
                    if text[i] == ",":
                        i = ws.match(text, i + 1).end()
                if found is None:
                    return None
                i = found
            elif text[i] == "[" and isinstance(part, int):
                i = ws.match(text, i + 1).end()
                for _ in range(part):
                    i = ws.match(text, skip(text, i)[1]).end()
                    i = ws.match(text, i + 1).end()                          # past ','
            else:
                return None
        end = skip(text, i)[1]
    except (ValueError, IndexError):
        return None
    return _span(text, i, end, path)


def _span(text: str, start: int, end: int, path: str) -> Span:
    line = text.count("\n", 0, start) + 1
    col = start - (text.rfind("\n", 0, start) + 1) + 1
    end_line = line + text.count("\n", start, end)
    end_col = end - (text.rfind("\n", 0, end) + 1) + 1
    return Span(path, line, col, end_line, end_col)


# --------------------------------------------------------------------------- applying


def _unreadable(material: Material, scene: Scene) -> set[int]:
    """The fragments from which some layer or bitmap the scene lacks is
    reachable (through either path of an alternative inside): found once for
    the whole graph, backwards from the reads themselves, so a material of
    100,000 nested alternatives costs one pass, not one per alternative."""
    frags = material.fragments
    users: dict[int, list[int]] = {}
    for fid, f in frags.items():
        for r in links(f):
            users.setdefault(r, []).append(fid)
    bad = [fid for fid, f in frags.items() if _lacks(f, scene)]
    seen = set(bad)
    while bad:
        for u in users.get(bad.pop(), ()):
            if u not in seen:
                seen.add(u)
                bad.append(u)
    return seen


def _missing(f, scene: Scene) -> tuple[list, Optional[int]]:
    """The geometry layers and the bitmap node fragment ``f`` itself reads
    that ``scene`` lacks (E700)."""
    layers = [n for n in geometry_layers(f) if n not in scene.layers] if scene.layers is not None else []
    node = bitmap_node(f)
    lacks_node = node is not None and scene.bitmaps is not None and node not in scene.bitmaps
    return layers, node if lacks_node else None


def _lacks(f, scene: Scene) -> bool:
    """Whether fragment ``f`` itself reads a layer or bitmap the scene lacks."""
    layers, node = _missing(f, scene)
    return bool(layers) or node is not None


def _pick(fid: int, alt: Alternative, scene: Scene, unreadable: set) -> tuple[Optional[int], str]:
    c = scene.choice(fid, alt.name)
    if c == "auto":
        if alt.alt_a is not None and alt.alt_a not in unreadable or alt.alt_b is None:
            c = "a"
        elif alt.alt_b not in unreadable:
            c = "b"
        else:
            c = "a"
    first, other = (alt.alt_a, alt.alt_b) if c == "a" else (alt.alt_b, alt.alt_a)
    if first is None:
        return other, ("b" if c == "a" else "a")
    return first, c


def _label(fid, frag, ids_written: bool = True) -> str:
    from matc.ir.printer import describe
    return describe(fid, frag, ids_written)


def _resolve(alias: dict) -> dict:
    """Each alternative -> what it finally stands for, following chains of
    alternatives, each chain walked once: the end found is kept for every
    alternative on the way.  On a cycle of alternatives (the pipeline reports
    it) each stands for itself, and one leading into it for where it enters."""
    final: dict = {}
    for start in alias:
        path, seen, r = [], {}, start
        while r in alias and r not in final and r not in seen:
            seen[r] = len(path)
            path.append(r)
            r = alias[r]
        if r in seen:                       # closed a cycle at r
            for k in path[seen[r]:]:
                final[k] = k
            path = path[:seen[r]]
        end = final.get(r, r)
        for k in path:
            final[k] = end
    return final


def apply_scene(material: Material, scene: Optional[Scene]) -> tuple[Material, list[Diagnostic]]:
    """The material pruned to what ``scene`` renders, and what was dropped (N704)
    or is missing (E700).  Robust to broken graphs (the pipeline reports those)."""
    if scene is None:
        return material, []
    diags: list[Diagnostic] = []
    where = f" (scene {scene.path})" if scene.path else ""
    frags = _rendered_outputs(material, scene, where, diags)
    m = _taken_paths(material, dataclasses.replace(material, fragments=frags), scene, where, diags)
    _missing_from_scene(material, m, scene, diags)
    return m, dedupe(diags)


def _rendered_outputs(material: Material, scene: Scene, where: str, diags: list) -> dict:
    """Step 1: the fragments, less the outputs and sides the scene does not render."""
    frags = dict(material.fragments)
    if scene.outputs is not None:
        for fid, f in list(frags.items()):
            if not isinstance(f, Output):
                continue
            if f.label not in scene.outputs:
                del frags[fid]
                diags.append(diag("N704", f"material '{material.name}': dropped output '{f.label}', which the "
                                          f"scene does not render{where}", f.span))
                continue
            sides = scene.outputs[f.label]
            ch = {s: None for s in SIDES if s not in sides and getattr(f, s) is not None}
            if ch:
                frags[fid] = dataclasses.replace(f, **ch)
                diags.append(diag("N704", f"material '{material.name}': dropped the {' and '.join(ch)} of output "
                                          f"'{f.label}', which the scene does not render{where}", f.span))
    return frags


def _taken_paths(material: Material, m: Material, scene: Scene, where: str, diags: list) -> Material:
    """Step 2: each alternative that some output still reaches replaced by the
    path the scene takes (outermost first), and what that cuts off dropped."""
    from matc.passes.prune import live
    frags = dict(m.fragments)
    before = live(m)
    unreadable = _unreadable(m, scene)
    alias: dict[int, Optional[int]] = {}
    for fid in (i for i in frags if i in before):
        f = frags[fid]
        if isinstance(f, Alternative):
            target, took = _pick(fid, f, scene, unreadable)
            alias[fid] = target
            diags.append(diag("N704", f"material '{material.name}': {_label(fid, f, material.ids_written)} takes path "
                                      f"{took.upper()}{where}; path {'B' if took == 'a' else 'A'} dropped",
                              f.span))

    final = _resolve(alias)
    if final:
        frags = {fid: relink(f, final) for fid, f in frags.items()}
    m = dataclasses.replace(material, fragments=frags)
    keep = live(m)
    # drop what the scene's choices cut off; fragments that were dead before stay,
    # so lint still reports them
    gone = live(material) - keep
    if gone:
        n = len(gone)
        diags.append(diag("N704", f"material '{material.name}': {n} fragment{'s' if n != 1 else ''} no longer "
                                  f"reached after the scene's choices, dropped{where}", material.span))
    bindings = tuple(dataclasses.replace(b, fragment=final[b.fragment])
                     if b.fragment in final and final[b.fragment] is not None else b
                     for b in material.bindings)
    m = dataclasses.replace(m, fragments={k: v for k, v in m.fragments.items() if k not in gone},
                            bindings=tuple(b for b in bindings if b.fragment not in gone))
    return m


def _missing_from_scene(material: Material, m: Material, scene: Scene, diags: list) -> None:
    """Step 3: what remains must exist in the scene (E700)."""
    from matc.passes.prune import live
    for fid in live(m):
        f = m.fragments[fid]
        layers, node = _missing(f, scene)
        for n in layers:
            diags.append(diag("E700", f"material '{material.name}' reads geometry layer '{n}', which "
                                      f"scene {scene.path or ''} does not have (it has: "
                                      f"{', '.join(scene.layers) or 'none'})", f.span))
        if node is not None:
            diags.append(diag("E700", f"material '{material.name}' reads bitmap node {f.bitmap}, which scene "
                                      f"{scene.path or ''} does not have (it has: "
                                      f"{', '.join(map(str, scene.bitmaps)) or 'none'})", f.span))

