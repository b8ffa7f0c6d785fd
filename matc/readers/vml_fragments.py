"""VML material nodes -> fragment graphs: the table of which element is
which fragment field, and the reading of a node's fragments and their fields
(mixed into matc.readers.vml._Reader, which reads the document around them)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

from matc.ir import fragments as ir
from matc.display import display
from matc.readers.vml_dom import Element
from matc.readers.vml_values import _hint, _id_number, _listed, _short, read_real


# How each VML element name maps to a fragment field.  Kinds: real, enum, bool,
# node, str, ref, vec3 (three reals spread over three fields), matrix, ramp.
_ENUM_PREFIX = {"light": "LIGHT", "noise": "NOISE", "blend": "BLEND", "ramp_type": "RAMP",
                "ramp_channel": "RAMP"}
# Names the published text or older tools used for the same values.
_ENUM_ALIASES = {"light": {"BACK": ir.LightType.BACK_DIRECT},
                 "ramp_channel": {}, "ramp_type": {}, "noise": {}, "blend": {}}


@dataclass(frozen=True)
class _F:
    element: str
    kind: str
    fields: tuple          # IR field names
    required: bool = True  # missing: a diagnostic (else silently the default)
    enum: Optional[str] = None


_TABLE: dict[str, tuple[type, tuple]] = {
    "fragment-color": (ir.Color, (_F("color", "vec3", ("red", "green", "blue")),)),
    "fragment-light": (ir.Light, (_F("type", "enum", ("type",), enum="light"),
                                  _F("normal_falloff", "real", ("normal_falloff",)),
                                  _F("brdf", "node", ("brdf",), False),
                                  _F("brdf_r", "str", ("brdf_r",), False),
                                  _F("brdf_g", "str", ("brdf_g",), False),
                                  _F("brdf_b", "str", ("brdf_b",), False))),
    "fragment-reflection": (ir.Reflection, (_F("normal_falloff", "real", ("normal_falloff",)),)),
    "fragment-transparency": (ir.Transparency, (_F("normal_falloff", "real", ("normal_falloff",)),
                                                _F("refraction_index", "real", ("refraction_index",)))),
    # Not in the published schema; read with the wire field names.
    "fragment-volume": (ir.Volume, (_F("diffusion", "real", ("diffusion",)),
                                    _F("color", "vec3", ("col_r", "col_g", "col_b")))),
    "fragment-view": (ir.View, ()),
    "fragment-geometry": (ir.Geometry, (_F("layer_r", "str", ("layer_r",)), _F("layer_g", "str", ("layer_g",)),
                                        _F("layer_b", "str", ("layer_b",)))),
    "fragment-texture": (ir.Texture, (_F("bitmap", "node", ("bitmap",)),
                                      _F("layer_r", "str", ("layer_r",)), _F("layer_g", "str", ("layer_g",)),
                                      _F("layer_b", "str", ("layer_b",)),
                                      _F("filtered", "bool", ("filtered",), False),
                                      _F("mapping", "ref", ("mapping",)))),
    "fragment-noise": (ir.Noise, (_F("type", "enum", ("type",), enum="noise"),
                                  _F("mapping", "ref", ("mapping",), False))),
    "fragment-blender": (ir.Blender, (_F("type", "enum", ("type",), enum="blend"),
                                      _F("data_a", "ref", ("data_a",), False),
                                      _F("data_b", "ref", ("data_b",), False),
                                      _F("control", "ref", ("control",), False))),
    "fragment-clamp": (ir.Clamp, (_F("min", "bool", ("min",)),
                                  _F("color", "vec3", ("red", "green", "blue")),
                                  _F("data", "ref", ("data",), False))),
    "fragment-matrix": (ir.Matrix, (_F("matrix", "matrix", ("matrix",)), _F("data", "ref", ("data",), False))),
    "fragment-ramp": (ir.Ramp, (_F("type", "enum", ("type",), enum="ramp_type"),
                                _F("channel", "enum", ("channel",), enum="ramp_channel"),
                                _F("mapping", "ref", ("mapping",), False),
                                _F("ramp", "ramp", ("points",)))),
    "fragment-animation": (ir.Animation, (_F("label", "str", ("label",)),)),
    "fragment-alternative": (ir.Alternative, (_F("alt_a", "ref", ("alt_a",), False),
                                              _F("alt_b", "ref", ("alt_b",), False))),
    "fragment-output": (ir.Output, (_F("label", "str", ("label",)),
                                    _F("front", "ref", ("front",), False),
                                    _F("back", "ref", ("back",), False))),
}

# Three-channel values may also be written one element per channel, with the
# wire field names.
_SPLIT_VEC3 = {("fragment-color", "color"): ("red", "green", "blue"),
               ("fragment-clamp", "color"): ("red", "green", "blue"),
               ("fragment-volume", "color"): ("col_r", "col_g", "col_b")}
# Element names seen in other writers for the same field.
# The Uni-Verse saver writes a clamp's limit as <col>.
_FIELD_ALIASES = {("fragment-texture", "control"): "mapping", ("fragment-output", "type"): "label",
                  ("fragment-volume", "col"): "color", ("fragment-clamp", "limit"): "color",
                  ("fragment-clamp", "col"): "color"}

# Defaults for fields a VML fragment leaves out, where the IR has none (the
# language's: light() is direct and ambient; black for colours) or VML's differs:
# a texture without <filtered> is unfiltered, as the reference loader leaves it
# (the published schema has no <filtered> element at all).
_VML_DEFAULTS = {ir.Color: {"red": 0.0, "green": 0.0, "blue": 0.0},
                 ir.Light: {"type": ir.LightType.DIRECT_AND_AMBIENT},
                 ir.Texture: {"filtered": False}}

_KNOWN_NODES = ("node-object", "node-geometry", "node-material", "node-bitmap", "node-curve",
                "node-text", "node-audio")
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


class FragmentReading:
    """Material nodes and their fragments; the diagnostics helpers (warn,
    text_span, real, reals, _last_of_each) and the file's nodes
    (node_numbers, geometry_layers, res.bitmaps) come from _Reader."""

    def material(self, n: Element) -> Optional[ir.Material]:
        nid = n.attrs.get("id", "")
        name = n.attrs.get("name") or nid or "material"
        frag_el = n.find("fragments")
        for c in n.children:
            if c.tag not in ("fragments", "tags"):
                self.warn("W604", f"unknown element <{display(c.tag)}> in material node ignored", c)
        span = self.sp(n)
        if frag_el is None or not frag_el.children:
            # What a tool saves for a material node just created: nothing to
            # compile, and no reason to stop the file's other materials.
            self.warn("W605", f"material node {display(nid or name)!r} has no fragments (a newly created node "
                              "has none); it is skipped: without an output it draws nothing", n)
            return None
        keyed = []
        for el in frag_el.children:
            if el.tag not in _TABLE:
                self.warn("W604", f"unknown fragment element <{display(el.tag)}> ignored" + _hint(el.tag, _TABLE), el)
                continue
            fid = self.frag_id(el)
            if fid is not None:
                keyed.append((fid, el))
        last = self._last_of_each(keyed, lambda fid, count: f"fragment id f{fid} is used by {count} fragments "
                                                            f"in material '{display(name)}'; the last one "
                                                            "replaces the others, as on a Verse server")
        self.ids = set(last)
        self.ids_text = _listed(f"f{i}" for i in sorted(self.ids))
        self.mat_name = name
        self.mat_id = nid
        self.field_spans: dict = {}
        frags: dict[int, ir.Fragment] = {}
        for fid, el in keyed:               # file order of the fragments kept
            if last[fid] is el:
                self.fid = fid
                frags[fid] = self.fragment(el)
        return ir.Material(name, frags, span, field_spans=self.field_spans)

    def frag_id(self, el: Element) -> Optional[int]:
        raw = el.attrs.get("id")
        if raw is None:
            self.warn("E608", f"<{el.tag}> has no id attribute; it is skipped", el)
            return None
        v = _id_number(raw.strip())
        if v is None:
            self.warn("E608", f"fragment id '{_short(raw)}' is not a letter followed by digits (such as f3); "
                              "the fragment is skipped", el)
            return None
        if v > ir.MAX_FRAGMENTS:
            self.warn("E608", f"fragment id {display(raw)} is above {ir.MAX_FRAGMENTS}, the largest 16-bit "
                              "fragment id; the fragment is skipped", el)
            return None
        return v

    def fragment(self, el: Element) -> ir.Fragment:
        cls, specs = _TABLE[el.tag]
        by_elem = {s.element: s for s in specs}
        values: dict = {}
        seen: dict[str, Element] = {}
        split: dict[str, float] = {}
        keyed = []
        for c in el.children:
            key = _FIELD_ALIASES.get((el.tag, c.tag), c.tag)
            chan = self._split_channel(el.tag, c.tag)
            if chan is not None:
                v = self.real(c, f"<{c.tag}>")
                if v is not None:
                    split[chan] = v
                seen.setdefault(c.tag, c)
                continue
            spec = by_elem.get(key)
            if spec is None:
                allowed = [s.element for s in specs]
                self.warn("W604", f"<{el.tag}> has no field <{display(c.tag)}>; ignored"
                          + (_hint(c.tag, allowed) or (f" (its fields: {', '.join(allowed)})" if allowed else "")), c)
                continue
            keyed.append((key, c))
        last = self._last_of_each(keyed, lambda key, count: f"<{key}> is given {count} times in {el.tag}; "
                                                            "the last one is used")
        for key, c in keyed:
            if last[key] is c:
                seen[key] = c
                self.field(el, by_elem[key], c, values)
                for f in by_elem[key].fields:
                    self.field_spans[(self.fid, f)] = self.text_span(c)
        if split:
            vec = next((s for s in specs if s.kind == "vec3"), None)
            if vec is not None and vec.element not in seen:
                seen[vec.element] = el
                for f in vec.fields:
                    values[f] = split.get(f, 0.0)
                missing = [f for f in vec.fields if f not in split]
                if missing:
                    self.warn("W605", f"{el.tag} gives no <{missing[0]}>; using 0.0", el)
        for s in specs:
            if s.element not in seen and s.required:
                default = self.default(cls, s)
                self.warn("W605", f"{el.tag} {display(el.attrs.get('id', ''))} has no <{s.element}>; "
                                  f"using the default {default}", el)
        for f, v in _VML_DEFAULTS.get(cls, {}).items():
            values.setdefault(f, v)
        frag = cls(**values, span=self.sp(el))
        self.check_layers(el, frag)
        return frag

    def _split_channel(self, tag: str, child: str) -> Optional[str]:
        for (t, _elem), chans in _SPLIT_VEC3.items():
            if t == tag and child in chans:
                return child
        return None

    def default(self, cls, s: _F) -> str:
        fs = {f.name: f for f in dataclasses.fields(cls)}
        vals = []
        for name in s.fields:
            vml = _VML_DEFAULTS.get(cls, {})
            vals.append(vml[name] if name in vml else fs[name].default)
        if s.kind == "enum":
            return vals[0].name.lower()
        if s.kind == "vec3":
            return " ".join(repr(v) for v in vals)
        if s.kind == "matrix":
            return "(the identity)"
        if s.kind == "ramp":
            return "(no points)"
        if s.kind == "str":
            return repr(vals[0])
        return repr(vals[0])

    # ------------------------------------------------------------------ fields
    def field(self, frag_el: Element, s: _F, c: Element, values: dict):
        what = f"<{c.tag}> of {frag_el.tag} {frag_el.attrs.get('id', '')}".rstrip()
        k = s.kind
        if k == "real":
            v = self.real(c, what)
            if v is not None:
                values[s.fields[0]] = v
        elif k == "vec3":
            vec = self.reals(c, what, 3)
            if vec is not None:
                values.update(zip(s.fields, vec))
        elif k == "matrix":
            vec = self.reals(c, what, 16)
            if vec is not None:
                values["matrix"] = tuple(vec)
        elif k == "enum":
            v = self.enum(c, s.enum, what, self.default(_TABLE[frag_el.tag][0], s))
            if v is not None:
                values[s.fields[0]] = v
        elif k == "bool":
            t = c.text.strip().lower()
            if t in _BOOL:
                values[s.fields[0]] = _BOOL[t]
            else:
                self.warn("E601", f"{what} is '{_short(c.text.strip())}', not true or false; using the default",
                          self.text_span(c))
        elif k == "str":
            raw = c.text
            t = raw.strip()
            if t != raw and t:
                self.warn("W602", f"{what} {raw!r} has white space around it; read as {t!r}", self.text_span(c))
            values[s.fields[0]] = t
        elif k == "node":
            v = self.node_id(c.text, c, what)
            values[s.fields[0]] = ir.NO_NODE if v is None else v
            kinds = ("node-bitmap",) if s.fields[0] == "bitmap" else _KNOWN_NODES
            if v is not None and not any(v in self.node_numbers.get(k, ()) for k in kinds):
                self.warn("W611", f"{what} names node n{v}, which is not in this file "
                                  "(it may exist on the server)", self.text_span(c))
        elif k == "ref":
            values[s.fields[0]] = self.ref(c, what)
        elif k == "ramp":
            values["points"] = self.ramp(c, what)

    def enum(self, c: Element, kind: str, what: str, default: str):
        """The member ``c`` names; a number the protocol does not define but a
        byte can hold, as a plain int (the validator reports it, E201, as for
        bytes and JSON); None (the default, E603) for anything else."""
        enum = ir.ENUMS[kind]
        t = c.text.strip()
        word = t.upper()
        for pre in ("VN_M_", "M_"):
            if word.startswith(pre):
                word = word[len(pre):]
                break
        p = _ENUM_PREFIX[kind] + "_"
        if word.startswith(p):
            word = word[len(p):]
        if word in enum.__members__:
            return enum[word]
        if word in _ENUM_ALIASES[kind]:
            v = _ENUM_ALIASES[kind][word]
            self.warn("W602", f"{what} '{t}' is the published text's name; read as {v.name.lower()}",
                      self.text_span(c))
            return v
        if t.isascii() and t.isdigit() and len(t) <= 3 and int(t) <= 255:
            n = int(t)
            return enum(n) if n in {int(m) for m in enum} else n
        names = [f"VN_M_{_ENUM_PREFIX[kind]}_{m.name}" for m in enum]
        self.warn("E603", f"{what} '{_short(t)}' is not one of {', '.join(names)}; using "
                          f"the default, {default}" + _hint(t, names), self.text_span(c))
        return None

    def ref(self, c: Element, what: str) -> ir.Ref:
        t = c.text.strip()
        if t == "" or t.lower() == "none":
            return None
        v = _id_number(t)
        if v is None:
            self.warn("E601", f"{what} '{_short(t)}' is not a fragment id such as f3; read as no link",
                      self.text_span(c))
            return None
        if v == 0xFFFF:
            return None
        if v not in self.ids:
            self.warn("W606", f"{what} names {_short(t)}, which is no fragment of material "
                              f"'{display(self.mat_name)}' (it has {self.ids_text}); read as no link",
                      self.text_span(c))
            return None
        return v

    def ramp(self, c: Element, what: str) -> tuple:
        pts = []
        for p in c.children:
            if p.tag != "ramppoint":
                self.warn("W604", f"unknown element <{p.tag}> in a ramp ignored", p)
                continue
            pos_text = p.attrs.get("pos")
            if pos_text is None:
                self.warn("E601", "<ramppoint> has no pos attribute; the point is skipped", p)
                continue
            pos, how = read_real(pos_text)
            if pos is None:
                self.warn("E601", f"<ramppoint pos=\"{_short(pos_text)}\"> {how}; the point is skipped", p)
                continue
            if how:
                self.warn("W602", f"ramp point position: {how}; read as {pos!r}", p)
            rgb = self.reals(p, "<ramppoint>", 3)
            if rgb is None:
                continue
            pts.append(ir.RampPoint(pos, *rgb))
        return tuple(pts)

    # ------------------------------------------------------------------ layer names
    def check_layers(self, el: Element, frag):
        if isinstance(frag, ir.Texture):
            bm = self.res.bitmaps.get(frag.bitmap)
            if bm is None:
                return
            have, where = set(bm.layers), f"bitmap node n{bm.node_id} '{bm.name}'"
        elif isinstance(frag, ir.Geometry):
            got = self.geometry_layers.get(self.mat_id)
            if not got or not got[0]:
                return
            have = got[0]
            where = ", ".join(f"geometry node {g.attrs.get('id')} '{g.attrs.get('name', '')}'" for g in got[1])
        else:
            return
        for f in ("layer_r", "layer_g", "layer_b"):
            name = getattr(frag, f)
            if name and name not in have:
                c = el.find(f) or el
                self.warn("W610", f"{el.tag} {el.attrs.get('id', '')} reads layer '{name}' ({f}), which "
                                  f"{where} does not have" + _hint(name, sorted(have)),
                          self.text_span(c) if c is not el else self.sp(el))
