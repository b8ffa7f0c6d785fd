"""VML (the Uni-Verse tools' XML scene format) -> fragment graphs and bitmaps.

Every ``node-material`` becomes an ir.Material whose fragment ids are the
numbers of the VML ids (``f3`` -> 3) and whose spans point at the XML lines,
so that every later diagnostic (validation, lint) lands on the element it is
about.  ``node-bitmap`` layers are kept (``load_vml_scene``) so that a texture
fragment can be baked with the bitmap it names.

Real VML is messy, so this reader is lenient and says what it did: unknown
elements are skipped, missing fields take the IR's documented defaults, links
that name no fragment are read as "no link" (as wire-format.md says a reader
should), a later fragment with an id already used replaces the earlier (as the
server does), numbers in odd formats (``1.0f``, ``1,5``, ``1.#INF``, hex) are
read and flagged, undeclared Latin-1 is read as Latin-1.  XML that is not well
formed stops the parse; what was complete before the error still converts.

Only the standard library is used (xml.parsers.expat, for line numbers), and
numpy is never imported here.
"""
from __future__ import annotations

import difflib
import math
import re
import xml.parsers.expat as expat
from dataclasses import dataclass, field
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Diagnostic, Note, diag
from matc.display import display
from matc.ir.fragments import Span
from matc.limits import MAX_BITMAP_TEXELS, MAX_LISTED_IDS, MAX_VML_BITMAP_VALUES

# --------------------------------------------------------------------------- a small DOM


@dataclass(eq=False)
class Element:
    tag: str
    attrs: dict
    line: int
    col: int                      # 1-based
    children: list = field(default_factory=list)
    parts: list = field(default_factory=list)   # character data
    closed: bool = False
    text_line: int = 0            # where the character data starts (line, 1-based column)
    text_col: int = 0
    end_line: int = 0             # the line of the end tag

    @property
    def text(self) -> str:
        return "".join(self.parts)

    def span(self, file: str) -> Span:
        return Span(file, self.line, self.col, self.line, self.col + len(self.tag) + 1)

    def find(self, tag: str) -> Optional["Element"]:
        for c in self.children:
            if c.tag == tag:
                return c
        return None


def _parse_xml(data: bytes, file: str, diags: list) -> tuple[Optional[Element], str]:
    """The document as Elements, and its text (for carets under diagnostics)."""
    from matc.system.inputs import without_bom
    data = without_bom(data)    # expat would count it as a column of line 1
    encoding = None
    if not _declares_encoding(data):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as e:
            line = data[:e.start].count(b"\n") + 1
            diags.append(diag("W609", f"{file} declares no encoding and is not UTF-8 (byte 0x{data[e.start]:02x} "
                                      f"on line {line}); read as Latin-1",
                              Span(file, line, 1, line, 2)))
            encoding = "ISO-8859-1"
    root_holder: list[Element] = []
    stack: list[Element] = []
    p = expat.ParserCreate(encoding)

    def start(tag, attrs):
        el = Element(tag, attrs, p.CurrentLineNumber, p.CurrentColumnNumber + 1)
        if stack:
            stack[-1].children.append(el)
        else:
            root_holder.append(el)
        stack.append(el)

    def end(tag):
        el = stack.pop()
        el.closed = True
        el.end_line = p.CurrentLineNumber

    def chars(text):
        if stack:
            el = stack[-1]
            if not el.parts:
                el.text_line, el.text_col = p.CurrentLineNumber, p.CurrentColumnNumber + 1
            el.parts.append(text)

    p.StartElementHandler = start
    p.EndElementHandler = end
    p.CharacterDataHandler = chars
    # Unbuffered: with buffering, expat reports the position of the event that
    # flushes the text (the end tag), not where the text starts.
    p.buffer_text = False
    try:
        p.Parse(data, True)
    except expat.ExpatError as e:
        cut = [el for el in stack if el.tag == "node-material"]
        notes = [Note(f"material node {el.attrs.get('id', '?')} is cut off by this error and is not converted",
                      el.span(file)) for el in cut]
        diags.append(diag("E600", f"the XML is not well formed: {expat.ErrorString(e.code)}; "
                                  f"what comes before line {e.lineno} still converts",
                          Span(file, e.lineno, e.offset + 1, e.lineno, e.offset + 2), notes))
    try:
        text = data.decode(encoding or _declared_encoding(data) or "utf-8", errors="replace")
    except LookupError:
        text = data.decode("latin-1")
    return (root_holder[0] if root_holder else None), text


_DECL = re.compile(rb"^\s*<\?xml[^>]*encoding\s*=\s*[\"']([A-Za-z0-9._-]+)[\"']")


def _declared_encoding(data: bytes) -> Optional[str]:
    m = _DECL.match(data[:200])
    return m.group(1).decode("ascii") if m else None


def _declares_encoding(data: bytes) -> bool:
    return _declared_encoding(data) is not None or data[:2] in (b"\xff\xfe", b"\xfe\xff")


# --------------------------------------------------------------------------- bitmaps

_LAYER_TYPES = {"layer-uint1": ("uint1", 1.0), "layer-uint8": ("uint8", 255.0),
                "layer-uint16": ("uint16", 65535.0), "layer-real32": ("real32", None),
                "layer-real64": ("real64", None)}
TILE = 8


@dataclass(frozen=True)
class BitmapLayer:
    """One layer, as the tiles the file gives (a tile it does not give reads
    as 0): memory follows what the file holds, not the size it declares."""
    name: str
    type: str                 # uint1, uint8, uint16, real32, real64
    width: int
    height: int
    depth: int
    tiles: dict               # (tile_x, tile_y, tile_z) -> TILE*TILE floats, row by row
    scale: Optional[float]    # integer layers: the type's maximum; None for real layers
    span: Optional[Span] = None

    @property
    def values(self) -> tuple:
        """width*height*depth floats, index x + width*(y + height*z)."""
        w, h = self.width, self.height
        out = [0.0] * (w * h * self.depth)
        for (x0, y0, z), v in self._placed():
            for j, row in enumerate(v):
                base = x0 + w * (y0 + j + h * z)
                out[base:base + len(row)] = row
        return tuple(out)

    def _placed(self):
        """((x0, y0, z), rows) for each tile, cut to the bitmap's edges."""
        for (tx, ty, tz), vals in self.tiles.items():
            x0, y0 = tx * TILE, ty * TILE
            cols, rows = min(TILE, self.width - x0), min(TILE, self.height - y0)
            yield (x0, y0, tz), [vals[j * TILE:j * TILE + cols] for j in range(rows)]

    def normalised(self) -> tuple:
        """Values as a texture lookup sees them: integer layers divided by
        the type's maximum, as the published text says for integer layers."""
        return self.values if self.scale is None else tuple(v / self.scale for v in self.values)

    def fill(self, out, z: int) -> None:
        """Write slice ``z``, normalised, into the (height, width) array ``out``."""
        import numpy as np
        for (x0, y0, tz), rows in self._placed():
            if tz == z and rows and rows[0]:
                block = np.asarray(rows, dtype=np.float64)
                out[y0:y0 + block.shape[0], x0:x0 + block.shape[1]] = (
                    block if self.scale is None else block / self.scale)


@dataclass(frozen=True)
class Bitmap:
    node_id: int
    name: str
    width: int
    height: int
    depth: int
    layers: dict              # name -> BitmapLayer, in file order
    span: Optional[Span] = None

    #: image channel names for the conventional layer names (what matc's evaluator reads them as)
    CHANNELS = {"color_r": "R", "color_g": "G", "color_b": "B", "color_a": "A"}

    def image(self, z: int = 0):
        """Slice ``z`` as an image: (pixels, channel names), pixels a float32
        array of shape (height, width, layers), row y of the bitmap as row y;
        color_r/g/b/a first as R, G, B, A, other layers under their own names."""
        import numpy as np
        conv = self.CHANNELS
        order = sorted(self.layers, key=lambda n: list(conv).index(n) if n in conv else len(conv))
        px = np.zeros((self.height, self.width, len(order)), dtype=np.float32)
        for k, n in enumerate(order):
            self.layers[n].fill(px[:, :, k], z)
        return px, tuple(conv.get(n, n) for n in order)

    def as_array(self, layer: str):
        """One layer, normalised, as a float64 array of shape (depth, height, width)."""
        import numpy as np
        out = np.zeros((self.depth, self.height, self.width), dtype=np.float64)
        for z in range(self.depth):
            self.layers[layer].fill(out[z], z)
        return out


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Origin:
    node: str                 # the VML node id, e.g. "n3"
    name: str                 # its name attribute
    line: int                 # first and last line of the node-material element
    end_line: int


@dataclass
class VmlResult:
    materials: list = field(default_factory=list)      # ir.Material
    diagnostics: list = field(default_factory=list)
    bitmaps: dict = field(default_factory=dict)        # node id -> Bitmap
    #: per material (same order): where in the file it came from
    origins: list = field(default_factory=list)
    text: str = ""


def load_vml(data: bytes, source: str) -> VmlResult:
    """Every material node of a VML document, with diagnostics; never raises."""
    return load_vml_scene(data, source)


def load_vml_scene(data: bytes, source: str) -> VmlResult:
    """Materials, bitmaps (``.bitmaps``: node id -> Bitmap) and diagnostics."""
    diags: list[Diagnostic] = []
    try:
        root, text = _parse_xml(data, source, diags)
    except Exception as e:   # expat itself failing (e.g. an encoding it cannot load)
        diags.append(diag("E600", f"cannot read {source} as XML: {e}", Span(source, 1, 1, 1, 2)))
        return VmlResult([], diags)
    from matc.report import remember_source
    remember_source(source, text)
    res = VmlResult(diagnostics=diags, text=text)
    if root is None:
        if not any(d.code == "E600" for d in diags):
            diags.append(diag("E600", f"{source} holds no XML element", Span(source, 1, 1, 1, 2)))
        return res
    _Reader(source, res).read(root)
    return res


# --------------------------------------------------------------------------- numbers

_PLAIN = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")
_MSVC = re.compile(r"([+-]?)\d+(\.\d*)?#(INF|IND|QNAN|SNAN)\d*\Z", re.I)
_SPECIAL = {"nan": math.nan, "+nan": math.nan, "-nan": math.nan, "inf": math.inf, "+inf": math.inf,
            "-inf": -math.inf, "infinity": math.inf, "+infinity": math.inf, "-infinity": -math.inf}


def read_real(text: str) -> tuple[Optional[float], Optional[str]]:
    """A VML number: (value, None) for a plain decimal, (value, how) for an odd
    format read anyway, (None, why) for text that is no number."""
    t = text.strip()
    if _PLAIN.match(t):
        return float(t), None
    low = t.lower()
    if low in _SPECIAL:
        return _SPECIAL[low], None
    m = _MSVC.match(t)
    if m:   # Microsoft C runtime's printf of inf and NaN: 1.#INF, -1.#IND, 1.#QNAN
        kind = m.group(3).upper()
        v = math.nan if kind != "INF" else (-math.inf if m.group(1) == "-" else math.inf)
        return v, f"'{t}' is how Microsoft's C library printed {'infinity' if kind == 'INF' else 'NaN'}"
    if t[-1:] in ("f", "F") and _PLAIN.match(t[:-1]):
        return float(t[:-1]), f"'{t}' has a C float suffix"
    if t.count(",") == 1 and "." not in t and _PLAIN.match(t.replace(",", ".")):
        return float(t.replace(",", ".")), f"'{t}' uses a decimal comma"
    if re.match(r"[+-]?0[xX]", t):
        try:
            if re.match(r"[+-]?0[xX][0-9a-fA-F]+\Z", t):
                return float(int(t, 16)), f"'{t}' is a hexadecimal integer"
            return float.fromhex(t), f"'{t}' is a C99 hexadecimal float"
        except (ValueError, OverflowError):
            pass
    if not t:
        return None, "is empty"
    return None, f"'{_short(t)}' is not a number"


def _short(t: str) -> str:
    return display(t if len(t) <= 30 else t[:27] + "...")


def _listed(words) -> str:
    """Words joined with commas, at most MAX_LISTED_IDS of them (a message
    repeated for each of n fragments must not list all n)."""
    words = list(words)
    if not words:
        return "none"
    more = len(words) - MAX_LISTED_IDS
    return ", ".join(words[:MAX_LISTED_IDS]) + (f" and {more} more" if more > 0 else "")


def _id_number(text: str) -> Optional[int]:
    """The number of an id such as f3 or n4 (or a bare 3); None if it is none."""
    m = _ID.match(text)
    return int(m.group(1)) if m else None


# --------------------------------------------------------------------------- fragment table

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
_ID = re.compile(r"[a-z]?([0-9]{1,12})\Z")   # f3, n4, or a bare 3; longer numbers fit no id
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


class _Reader:
    def __init__(self, file: str, res: VmlResult):
        self.file = file
        self.res = res
        self.diags = res.diagnostics

    def sp(self, el: Element) -> Span:
        return el.span(self.file)

    def text_span(self, el: Element) -> Span:
        """Where the element's value is: its first non-blank character to the
        end of the value's first line (the start tag for an empty element)."""
        text = el.text
        value = text.lstrip()
        if not el.text_line or not value:
            return self.sp(el)
        lead = text[:len(text) - len(value)]
        newlines = lead.count("\n")
        line = el.text_line + newlines
        col = el.text_col + len(lead) if not newlines else len(lead) - lead.rfind("\n")
        first = value.split("\n", 1)[0].rstrip()
        return Span(self.file, line, col, line, col + max(1, len(first)))

    def warn(self, code, msg, el, notes=()):
        self.diags.append(diag(code, msg, self.sp(el) if isinstance(el, Element) else el, notes))

    # ------------------------------------------------------------------ document
    def read(self, root: Element):
        if root.tag != "vml":
            self.warn("W604", f"the document element is <{root.tag}>, not <vml>; reading its nodes anyway", root)
        nodes = []
        for n in (c for c in root.children if c.closed):
            if n.tag in _KNOWN_NODES:
                nodes.append(n)
            else:
                self.warn("W604", f"unknown element <{display(n.tag)}> ignored (VML nodes are "
                                  f"{', '.join(t for t in _KNOWN_NODES)})" + _hint(n.tag, _KNOWN_NODES), n)
        # Ids are per kind of node: real files give a material node and a bitmap
        # node the same id, and the reference loader keeps both.
        self.nodes = self._last_of_each(
            (((n.tag, n.attrs["id"]), n) for n in nodes if "id" in n.attrs),
            lambda k, count: f"{k[0]} id '{display(k[1])}' is used by {count} nodes; the last one "
                             "replaces the others, as on a Verse server")
        self.node_numbers = self._numbers_by_kind()
        # Bitmaps first, so that texture fragments can be checked against their layers.
        self.bitmap_values = 0
        for n in nodes:
            if n.tag == "node-bitmap" and self._used(n):
                self.bitmap(n)
        self.geometry_layers = self._geometry_layers_by_material(nodes)
        mats = [n for n in nodes if n.tag == "node-material" and self._used(n)]
        named: list = []
        for n in mats:
            m = self.material(n)
            if m is None:
                continue
            named.append((m.name, n))
            self.res.materials.append(m)
            self.res.origins.append(Origin(n.attrs.get("id", ""), n.attrs.get("name", ""), n.line,
                                           n.end_line or n.line))
        self._last_of_each(named, lambda name, count: f"{count} material nodes are named "
                                                      f"'{display(name)}'")
        if not mats:
            self.warn("W612", f"{self.file} has no material node", root)

    def _used(self, n: Element) -> bool:
        """Whether node ``n`` is the one its id stands for (not replaced by a later one)."""
        return "id" not in n.attrs or self.nodes.get((n.tag, n.attrs["id"])) is n

    def _numbers_by_kind(self) -> dict:
        """node kind -> the numbers of its ids (n4 and b4 both name bitmap 4)."""
        out: dict = {}
        for (tag, nid) in self.nodes:
            v = _id_number(nid)
            if v is not None:
                out.setdefault(tag, set()).add(v)
        return out

    def _last_of_each(self, keyed, message) -> dict:
        """key -> the last element given for it, from (key, element) pairs in
        file order, with one W607 per key given more than once (one finding
        per repeated key, however often it repeats: a file that repeats an id
        1,000 times gets one diagnostic, not 999)."""
        groups: dict = {}
        for k, el in keyed:
            groups.setdefault(k, []).append(el)
        for k, els in groups.items():
            if len(els) > 1:
                self.warn("W607", message(k, len(els)), els[-1], [Note("first given here", self.sp(els[0]))])
        return {k: els[-1] for k, els in groups.items()}

    def _geometry_layers_by_material(self, nodes) -> dict:
        """material node id -> {layer names} of the geometry of every object that
        links to it (through a "material" or any other label), with where they came from."""
        out: dict[str, tuple[set, list]] = {}
        for obj in nodes:
            if obj.tag != "node-object":
                continue
            links = obj.find("links")
            if links is None:
                continue
            geos, mats = [], []
            for ln in links.children:
                if ln.tag != "link":
                    continue
                target = ln.attrs.get("node", "")
                if ("node-geometry", target) in self.nodes:
                    geos.append(self.nodes[("node-geometry", target)])
                if ("node-material", target) in self.nodes:
                    mats.append(target)
            layers, where = set(), []
            for g in geos:
                lay = g.find("layers")
                if lay is not None:
                    layers |= {c.attrs.get("name", "") for c in lay.children}
                    where.append(g)
            for mid in mats:
                got = out.setdefault(mid, (set(), []))
                got[0].update(layers)
                got[1].extend(where)
        return out

    # ------------------------------------------------------------------ ids
    def node_id(self, text: str, el: Element, what: str) -> Optional[int]:
        t = text.strip()
        if t == "" or t.lower() == "none":
            return None
        v = _id_number(t)
        if v is None:
            self.warn("E601", f"{what} '{_short(t)}' is not a node id such as n4; read as no node", self.text_span(el))
            return None
        if v >= ir.NO_NODE:
            return None if v == ir.NO_NODE else self._bad_node(v, el, what)
        return v

    def _bad_node(self, v, el, what):
        self.warn("E601", f"{what} {v} does not fit a 32-bit node id; read as no node", self.text_span(el))
        return None

    # ------------------------------------------------------------------ material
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
        import dataclasses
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

    def real(self, c: Element, what: str) -> Optional[float]:
        v, how = read_real(c.text)
        if v is None:
            self.warn("E601", f"{what} {how}; using the default", self.text_span(c))
        elif how:
            self.warn("W602", f"{what}: {how}; read as {v!r}", self.text_span(c))
        return v

    def reals(self, c: Element, what: str, n: int) -> Optional[list]:
        text = c.text.strip()
        items = text.split()
        if len(items) != n and "," in text:
            alt = [t for t in re.split(r"[\s,]+", text) if t]
            if len(alt) == n:
                items = alt
        out, odd = [], []
        for t in items:
            v, how = read_real(t)
            if v is None:
                self.warn("E601", f"{what}: {how}; using the default", self.text_span(c))
                return None
            if how:
                odd.append(how)
            out.append(v)
        if len(out) != n:
            self.warn("E601", f"{what} holds {len(out)} number{'s' if len(out) != 1 else ''}, not {n}; "
                              "using the default", self.text_span(c))
            return None
        if odd:
            self.warn("W602", f"{what}: {odd[0]}" + (f" (and {len(odd) - 1} more)" if len(odd) > 1 else "")
                      + f"; read as {' '.join(repr(v) for v in out)}", self.text_span(c))
        return out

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

    # ------------------------------------------------------------------ bitmaps
    def bitmap(self, n: Element):
        nid_text = n.attrs.get("id", "")
        nid = _id_number(nid_text)
        if nid is None:
            self.warn("E608", f"bitmap node id '{_short(nid_text)}' is not a letter followed by digits; "
                              "the bitmap is skipped", n)
            return
        dims_el = n.find("dimensions")
        dims = self.reals(dims_el, "<dimensions>", 3) if dims_el is not None else None
        if dims is None or any(not 0 <= d <= 65535 or d != int(d) for d in dims):   # inf, NaN: no int()
            self.warn("E601", f"bitmap node {_short(nid_text)} has no usable <dimensions> (three sizes, "
                              "width height depth); the bitmap is skipped", dims_el or n)
            return
        w, h, d = (int(x) for x in dims)
        d = max(d, 1)
        lay_el = n.find("layers")
        elements = []
        for lay in (lay_el.children if lay_el is not None else []):
            if lay.tag in _LAYER_TYPES:
                elements.append((lay.attrs.get("name", ""), lay))
            else:
                self.warn("W604", f"unknown bitmap layer element <{display(lay.tag)}> ignored"
                          + _hint(lay.tag, _LAYER_TYPES), lay)
        last = self._last_of_each(elements, lambda name, count: f"bitmap node {_short(nid_text)} has {count} "
                                                                f"layers named '{display(name)}'; the last is used")
        if not self._fits(nid_text, w, h, d, len(last), dims_el):
            return
        layers = {}
        for lname, lay in elements:
            if last[lname] is lay:
                layers[lname] = self.bitmap_layer(lay, lname, w, h, d)
        self.res.bitmaps[nid] = Bitmap(nid, n.attrs.get("name", ""), w, h, d, layers, self.sp(n))

    def _fits(self, nid_text, w, h, d, n_layers, dims_el) -> bool:
        """Whether a bitmap of w x h x d texels and n_layers layers is within
        the limits (checked before anything is allocated: a 190-byte file may
        declare 65535^3 texels)."""
        texels = w * h * d
        if texels > MAX_BITMAP_TEXELS:
            self.warn("E601", f"bitmap node {_short(nid_text)} declares {w} x {h} x {d} = {texels} texels, "
                              f"more than the {MAX_BITMAP_TEXELS} matc reads; the bitmap is skipped",
                      self.text_span(dims_el))
            return False
        if self.bitmap_values + texels * n_layers > MAX_VML_BITMAP_VALUES:
            self.warn("E601", f"bitmap node {_short(nid_text)} would take the file's bitmaps past "
                              f"{MAX_VML_BITMAP_VALUES} texel values (texels x layers, all bitmap nodes "
                              "together); the bitmap is skipped", self.text_span(dims_el))
            return False
        self.bitmap_values += texels * n_layers
        return True

    def bitmap_layer(self, lay: Element, lname: str, w: int, h: int, d: int) -> BitmapLayer:
        ltype, scale = _LAYER_TYPES[lay.tag]
        tiles_el = lay.find("tiles")
        tiles: dict = {}
        for t in (tiles_el.children if tiles_el is not None else []):
            if t.tag != "tile":
                continue
            try:
                at = tuple(int(t.attrs.get(k, "")) for k in ("tile_x", "tile_y", "tile_z"))
            except ValueError:
                self.warn("E601", "<tile> needs integer tile_x, tile_y and tile_z; the tile is skipped", t)
                continue
            vals = self.reals(t, f"<tile> of layer '{display(lname)}'", TILE * TILE)
            if vals is None:
                continue
            tx, ty, tz = at
            if 0 <= tx * TILE < w and 0 <= ty * TILE < h and 0 <= tz < d:
                tiles[at] = tuple(vals)       # a tile given again replaces the earlier
            else:
                self.warn("W605", f"<tile> {tx} {ty} {tz} of layer '{display(lname)}' lies outside the "
                                  f"{w} x {h} x {d} bitmap; ignored", t)
        need = -(-w // TILE) * -(-h // TILE) * d
        if len(tiles) < need:
            self.warn("W605", f"bitmap layer '{display(lname)}' has {len(tiles)} of its {need} tiles; "
                              "the rest read as 0", lay)
        return BitmapLayer(lname, ltype, w, h, d, tiles, scale, self.sp(lay))


def _hint(word: str, candidates) -> str:
    # Compare what differs: every fragment element starts "fragment-", every
    # blend name "VN_M_BLEND_", and that shared prefix would make anything look close.
    cands = sorted(candidates)
    pre = _common_prefix(cands) if len(cands) > 1 else ""
    if not word.startswith(pre):
        pre = ""
    tails = {c[len(pre):]: c for c in cands}
    close = difflib.get_close_matches(word[len(pre):], sorted(tails), n=1, cutoff=0.75)
    return f"; did you mean '{tails[close[0]]}'?" if close else ""


def _common_prefix(words) -> str:
    import os.path
    pre = os.path.commonprefix(list(words))
    return pre[:pre.rfind("_") + 1] if "_" in pre else pre[:pre.rfind("-") + 1]
