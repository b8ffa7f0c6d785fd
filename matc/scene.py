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
import os
from dataclasses import dataclass, field
from typing import Mapping, Optional

from .context import (DEFAULT_LAYERS, BakeContext, Environment, LightSource, POINT_LAYERS,
                      normalize)
from .diagnostics import Diagnostic, MatcError, dedupe, diag
from .ir import Alternative, Geometry, Material, Output, Texture, remap_refs
from .limits import MAX_TEXT_BYTES

SIDES = ("front", "back")


@dataclass(frozen=True)
class Scene:
    path: Optional[str] = None
    outputs: Optional[Mapping[str, frozenset]] = None     # label -> sides rendered
    layers: Optional[Mapping[str, object]] = None         # name -> bake source (None: exists, no source)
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
    pass


def _num(v, where):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad(f"{where} must be a number, not {json.dumps(v)}")
    return float(v)


def _vec3(v, where):
    if not isinstance(v, list) or len(v) != 3:
        raise _Bad(f"{where} must be a list of three numbers")
    return tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(v))


def _color(v, where):
    return (_num(v, where),) * 3 if isinstance(v, (int, float)) and not isinstance(v, bool) else _vec3(v, where)


def _obj(v, where, keys):
    if not isinstance(v, dict):
        raise _Bad(f"{where} must be an object")
    extra = sorted(set(v) - set(keys))
    if extra:
        raise _Bad(f"{where} has unknown key '{extra[0]}' (allowed: {', '.join(keys)})")
    return v


def _file(base: str, p, where) -> str:
    if not isinstance(p, str) or not p:
        raise _Bad(f"{where} must be a file name")
    return p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))


_KEYS = ("$schema", "version", "outputs", "layers", "bitmaps", "alternative", "alternatives", "lights",
         "environment", "normal", "view", "up", "time", "animations")


def parse_scene(data, path: str = "<scene>") -> Scene:
    """A Scene from decoded JSON; raises MatcError(E702) naming what is wrong."""
    base = os.path.dirname(os.path.abspath(path)) if not path.startswith("<") else os.getcwd()
    try:
        d = _obj(data, "the scene", _KEYS)
        if d.get("version", 1) != 1:
            raise _Bad(f"version {json.dumps(d.get('version'))} is not one this matc reads (1)")
        kw: dict = {"path": path}
        if "outputs" in d:
            o = d["outputs"]
            if isinstance(o, list):
                if not all(isinstance(x, str) for x in o):
                    raise _Bad("outputs must list output labels (strings)")
                kw["outputs"] = {x: frozenset(SIDES) for x in o}
            elif isinstance(o, dict):
                outs = {}
                for label, sides in o.items():
                    if not isinstance(sides, list) or not all(s in SIDES for s in sides):
                        raise _Bad(f"outputs.{label} must list sides (\"front\", \"back\")")
                    outs[label] = frozenset(sides)
                kw["outputs"] = outs
            else:
                raise _Bad("outputs must be a list of labels or an object label -> sides")
        if "layers" in d:
            la = d["layers"]
            if isinstance(la, list):
                if not all(isinstance(x, str) and x for x in la):
                    raise _Bad("layers must list layer names")
                kw["layers"] = {x: None for x in la}
            elif isinstance(la, dict):
                layers = {}
                for name, src in la.items():
                    where = f"layers.{name}"
                    if src is None:
                        layers[name] = None
                    elif isinstance(src, str):
                        if src not in POINT_LAYERS:
                            raise _Bad(f"{where}: '{src}' is not a layer source ({', '.join(POINT_LAYERS)})")
                        layers[name] = src
                    elif isinstance(src, (int, float)) and not isinstance(src, bool):
                        layers[name] = (float(src),)
                    else:
                        layers[name] = _vec3(src, where)
                kw["layers"] = layers
            else:
                raise _Bad("layers must be a list of names or an object name -> source")
        if "bitmaps" in d:
            b = d["bitmaps"]
            bitmaps = {}
            items = [(x, None) for x in b] if isinstance(b, list) else list(b.items()) if isinstance(b, dict) \
                else None
            if items is None:
                raise _Bad("bitmaps must be a list of node ids or an object node id -> image file")
            for node, f in items:
                try:
                    nid = int(node)
                except (TypeError, ValueError):
                    raise _Bad(f"bitmaps: '{node}' is not a node id")
                bitmaps[nid] = None if f is None else _file(base, f, f"bitmaps.{node}")
            kw["bitmaps"] = bitmaps
        if "alternative" in d:
            if d["alternative"] not in ("a", "b", "auto"):
                raise _Bad("alternative must be \"a\", \"b\" or \"auto\"")
            kw["alternative"] = d["alternative"]
        if "alternatives" in d:
            alts = _obj(d["alternatives"], "alternatives", d["alternatives"] if isinstance(d["alternatives"], dict) else ())
            for k, v in alts.items():
                if v not in ("a", "b"):
                    raise _Bad(f"alternatives.{k} must be \"a\" or \"b\"")
            kw["alternatives"] = dict(alts)
        if "lights" in d:
            if not isinstance(d["lights"], list):
                raise _Bad("lights must be a list")
            lights = []
            for i, l in enumerate(d["lights"]):
                where = f"lights[{i}]"
                l = _obj(l, where, ("type", "direction", "position", "color"))
                kind = l.get("type", "directional")
                if kind == "directional":
                    vec = normalize(_vec3(l.get("direction", [0, 0, 1]), f"{where}.direction"), "light direction")
                elif kind == "point":
                    if "position" not in l:
                        raise _Bad(f"{where}: a point light needs a position")
                    vec = _vec3(l["position"], f"{where}.position")
                else:
                    raise _Bad(f"{where}.type must be \"directional\" or \"point\"")
                lights.append(LightSource(kind, vec, _color(l.get("color", [1, 1, 1]), f"{where}.color")))
            kw["lights"] = tuple(lights)
        if "environment" in d:
            e = _obj(d["environment"], "environment", ("type", "color", "zenith", "ground", "file"))
            kind = e.get("type", "uniform")
            if kind == "uniform":
                env = Environment("uniform", color=_color(e.get("color", 0.2), "environment.color"))
            elif kind == "sky":
                env = Environment("sky", zenith=_color(e.get("zenith", [0.6, 0.7, 0.9]), "environment.zenith"),
                                  ground=_color(e.get("ground", [0.2, 0.18, 0.15]), "environment.ground"))
            elif kind == "image":
                env = Environment("image", file=_file(base, e.get("file"), "environment.file"))
            else:
                raise _Bad("environment.type must be \"uniform\", \"sky\" or \"image\"")
            kw["environment"] = env
        for name in ("normal", "view", "up"):
            if name in d:
                kw[name] = normalize(_vec3(d[name], name), name)
        if "time" in d:
            kw["time"] = _num(d["time"], "time")
        if "animations" in d:
            an = d["animations"]
            if not isinstance(an, dict):
                raise _Bad("animations must be an object label -> value")
            kw["animations"] = {k: _color(v, f"animations.{k}") for k, v in an.items()}
        return Scene(**kw)
    except _Bad as e:
        raise MatcError([diag("E702", f"{path}: {e}")])
    except MatcError as e:
        raise MatcError([diag("E702", f"{path}: {d.message}") for d in e.diagnostics])


def load_scene(path: str) -> Scene:
    """Read and check a scene file; raises MatcError(E702)."""
    from .inputs import ReadError, read_file
    try:
        raw = read_file(path, MAX_TEXT_BYTES)
    except ReadError as e:       # "cannot read NAME: why"
        raise MatcError([diag("E702", str(e).replace("cannot read ", "cannot read scene ", 1))])
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise MatcError([diag("E702", f"{path} is not JSON: {e}")])
    return parse_scene(data, path)


# --------------------------------------------------------------------------- applying


def _reads_ok(material: Material, start: Optional[int], scene: Scene) -> bool:
    """Whether everything reachable from ``start`` reads only layers and bitmaps
    the scene has (alternatives inside count as renderable if either path is)."""
    from .passes.prune import reachable
    if start is None:
        return False
    for fid in reachable(material, [start]):
        f = material.fragments[fid]
        if isinstance(f, Geometry) and scene.layers is not None:
            if any(n and n not in scene.layers for n in (f.layer_r, f.layer_g, f.layer_b)):
                return False
        if isinstance(f, Texture) and scene.bitmaps is not None and f.bitmap not in scene.bitmaps:
            return False
    return True


def _pick(material: Material, fid: int, alt: Alternative, scene: Scene) -> tuple[Optional[int], str]:
    c = scene.choice(fid, alt.name)
    if c == "auto":
        if _reads_ok(material, alt.alt_a, scene) or alt.alt_b is None:
            c = "a"
        elif _reads_ok(material, alt.alt_b, scene):
            c = "b"
        else:
            c = "a"
    first, other = (alt.alt_a, alt.alt_b) if c == "a" else (alt.alt_b, alt.alt_a)
    if first is None:
        return other, ("b" if c == "a" else "a")
    return first, c


def _label(fid, frag) -> str:
    return f"'{frag.name}' (fragment {fid})" if frag.name else f"fragment {fid}"


def apply_scene(material: Material, scene: Optional[Scene]) -> tuple[Material, list[Diagnostic]]:
    """The material pruned to what ``scene`` renders, and what was dropped (N704)
    or is missing (E700).  Robust to broken graphs (the pipeline reports those)."""
    if scene is None:
        return material, []
    from .passes.prune import live
    diags: list[Diagnostic] = []
    frags = dict(material.fragments)
    where = f" (scene {scene.path})" if scene.path else ""
    # 1. outputs and sides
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
    m = dataclasses.replace(material, fragments=frags)
    # 2. alternatives that some output still reaches, outermost first
    before = live(m)
    alias: dict[int, Optional[int]] = {}
    for fid in (i for i in frags if i in before):
        f = frags[fid]
        if isinstance(f, Alternative):
            target, took = _pick(m, fid, f, scene)
            alias[fid] = target
            diags.append(diag("N704", f"material '{material.name}': alternative {_label(fid, f)} takes path "
                                      f"{took.upper()}{where}; path {'B' if took == 'a' else 'A'} dropped",
                              f.span))

    def resolve(r):
        seen = set()
        while r in alias and r not in seen:
            seen.add(r)
            r = alias[r]
        return r

    final = {k: resolve(k) for k in alias}
    if final:
        frags = {fid: remap_refs(f, final) for fid, f in frags.items()}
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
    # 3. what remains must exist in the scene
    for fid in live(m):
        f = m.fragments[fid]
        if isinstance(f, Geometry) and scene.layers is not None:
            for n in (f.layer_r, f.layer_g, f.layer_b):
                if n and n not in scene.layers:
                    diags.append(diag("E700", f"material '{material.name}' reads geometry layer '{n}', which "
                                              f"scene {scene.path or ''} does not have (it has: "
                                              f"{', '.join(scene.layers) or 'none'})", f.span))
        if isinstance(f, Texture) and scene.bitmaps is not None and f.bitmap not in scene.bitmaps:
            diags.append(diag("E700", f"material '{material.name}' reads bitmap node {f.bitmap}, which scene "
                                      f"{scene.path or ''} does not have (it has: "
                                      f"{', '.join(map(str, scene.bitmaps)) or 'none'})", f.span))
    return m, dedupe(diags)

