"""Fragment graphs -> idiomatic matc source that compiles back to the same graph.

"The same graph" means equal up to renumbering (``matc.ir.graph.same_graph``), fragment for
fragment and link for link, *without* optimisation: every construct written
here lowers 1:1 to the fragments it came from (see matc/frontend/lower.py):

* a fragment used once is written inline where it is used; one used several
  times, never, or on a cycle gets a binding (an unused binding keeps a dead
  fragment, so the graph keeps it too);
* colours are literals: ``0.5`` for a grey, ``#rrggbb`` where each channel is
  exactly k/255, ``rgb(r, g, b)`` otherwise; numbers are written with
  ``repr`` (which round-trips every double), ``nan``/``inf``/``-0.0`` as such;
  ``-inf`` as a fragment must be ``rgb(-inf, -inf, -inf)``, because the
  expression ``-inf`` lowers to ``inf * -1``;
* blenders are operators; ``x * -1`` (with its ``-1`` used only there) is
  ``-x``, except where x is a number literal (``-0.5`` is one colour, not a
  blender); fades are ``mix(b, a, t)``, GLSL's reading of the same fragment;
* ``max(min(x, hi), lo)`` with the inner clamp used once is ``clamp(x, lo, hi)``.

Graphs the language cannot write (a required link missing, a link to an
output, a blender other than fade with a control, a label that is not a name,
a string with a line break or another control character) are written as close
as possible, each with a W620 diagnostic; the result then compiles to a
(slightly) different graph.  A material name that is not a name in the
language is written as one, with a W620 too (names are not part of the graph).
Comments (the title, header lines) are one line each, escaped as
matc.display shows text, so no text can end a comment and become source.
"""
from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from typing import Iterable, Optional, Sequence

from matc.ir import fragments as ir
from matc.ir import graph
from matc.diagnostics import Diagnostic, diag
from matc.display import display, unsafe
from matc.srgb import linear_to_hex_channel
from matc.frontend.builtins import BUILTINS, CANONICAL_WORDS, CONSTANT_NAMES, ENUM_WORDS
from matc.semantics.arithmetic import BLEND_OPS
from matc.semantics.table import required_links

MAX_INLINE_DEPTH = 6      # deeper expressions get an intermediate binding, for readability

_KEYWORDS = {"material", "output", "fn", "import"}
_RESERVED = (_KEYWORDS | set(BUILTINS) | set(CONSTANT_NAMES) | {"true", "false", "none"}
             | {w for ws in ENUM_WORDS.values() for w in ws})
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

# --------------------------------------------------------------------------- literals


def _bits(x: float) -> int:
    return struct.unpack("<q", struct.pack("<d", x))[0]


def same_float(a: float, b: float) -> bool:
    return (a != a and b != b) or _bits(a) == _bits(b)


def number_text(v: float) -> str:
    """A constant number as source: exact for every double."""
    if v != v:
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0.0 and math.copysign(1.0, v) < 0:
        return "-0.0"
    return repr(float(v))


def _linear_hex_channel(v: float) -> Optional[int]:
    """The k with k / 255 exactly ``v`` (``linear(#rrggbb)``'s digits)."""
    if not (0.0 <= v <= 1.0) or math.copysign(1.0, v) < 0:
        return None
    k = round(v * 255)
    return k if same_float(k / 255.0, v) else None


def _hex(ks) -> Optional[str]:
    return "#" + "".join(f"{k:02x}" for k in ks) if all(k is not None for k in ks) else None


def color_text(rgb: Sequence[float], as_fragment: bool) -> str:
    """A colour as source.  ``as_fragment``: where it becomes a colour fragment
    (there ``-inf`` must not be written as an expression)."""
    r, g, b = rgb
    if same_float(r, g) and same_float(g, b):
        if not (as_fragment and r == -math.inf):
            return number_text(r)
    if not (same_float(r, g) and same_float(g, b)):
        # A value some #rrggbb decodes to exactly is written so (sRGB digits);
        # one whose channels are k / 255 as linear(#rrggbb); each reads back
        # as the same doubles.
        srgb = _hex([linear_to_hex_channel(c) for c in rgb])
        if srgb is not None:
            return srgb
        linear = _hex([_linear_hex_channel(c) for c in rgb])
        if linear is not None:
            return f"linear({linear})"
    return f"rgb({number_text(r)}, {number_text(g)}, {number_text(b)})"


def string_text(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def spellable(s: str) -> str:
    """``s`` as a string literal can hold it: each line break a space, any
    other control, format or separator character (which a literal could hold,
    raw, but a reader of the source would not see) a ``?``.  Neither is longer
    in UTF-8 than what it replaces, so a name within the protocol's 16 bytes
    stays within them."""
    s = s.replace("\r\n", " ").replace("\n", " ").replace("\r", " ")
    return "".join("?" if unsafe(c) else c for c in s)


def comment(text: str) -> str:
    """One comment line: ``text`` escaped (a newline shows as ``\\n``, so it
    cannot end the comment) and cut to a bounded length."""
    from matc.limits import MAX_MESSAGE_CHARS
    return f"# {display(text, limit=MAX_MESSAGE_CHARS)}" if text else "#"


def ident(name: str, fallback: str = "m") -> str:
    """``name`` made into a language name (ASCII letters, digits, underscores)."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not out or out[0].isdigit():
        out = f"{fallback}_{out}" if out else fallback
    if out in _KEYWORDS:
        out += "_"
    return out


# --------------------------------------------------------------------------- enumerations

#: What an enumeration field the protocol does not define is written as: the
#: field's IR default, or (light, which has none) the language's light().
_ENUM_FALLBACK = {(ir.Light, "type"): ir.LightType.DIRECT_AND_AMBIENT}


def enum_fallback(cls, field_name: str):
    """The member written (or read) in place of an undefined enumeration value."""
    import dataclasses
    got = _ENUM_FALLBACK.get((cls, field_name))
    if got is None:
        got = next(f.default for f in dataclasses.fields(cls) if f.name == field_name)
    return got


def _defined_enums(m: ir.Material, fid, f, diags: list):
    """``f`` with every enumeration value the protocol does not define (a byte
    stream or JSON may hold any 0..255) replaced by its fallback, each an E201:
    the language has no word for such a value, so the source cannot keep it."""
    if not isinstance(f, ir.Fragment):
        return f
    fixes = {}
    for wf in ir.wire_fields(f):
        v = getattr(f, wf.name)
        if wf.kind == ir.ENUM and not isinstance(v, wf.enum):
            new = enum_fallback(type(f), wf.name)
            fixes[wf.name] = new
            diags.append(diag("E201", f"material '{m.name}', fragment {fid} ({f.TYPE.name.lower()}): "
                                      f"field '{wf.name}' is {v!r}, which the protocol does not define; "
                                      f"written as {new.name.lower()} ({int(new)}), its default",
                              getattr(f, "span", None) or m.span))
    if not fixes:
        return f
    import dataclasses
    return dataclasses.replace(f, **fixes)


# --------------------------------------------------------------------------- decompiling

_HINTS = {
    ir.FragmentType.COLOR: "col", ir.FragmentType.LIGHT: "lit", ir.FragmentType.REFLECTION: "refl",
    ir.FragmentType.TRANSPARENCY: "behind", ir.FragmentType.VOLUME: "air", ir.FragmentType.VIEW: "eye",
    ir.FragmentType.GEOMETRY: "geo", ir.FragmentType.TEXTURE: "tex", ir.FragmentType.NOISE: "grain",
    ir.FragmentType.CLAMP: "clamped", ir.FragmentType.MATRIX: "xform", ir.FragmentType.RAMP: "curve",
    ir.FragmentType.ANIMATION: "anim", ir.FragmentType.ALTERNATIVE: "choice",
}
_BLEND_HINTS = {ir.BlendType.FADE: "blend", ir.BlendType.ADD: "total", ir.BlendType.SUBTRACT: "diff",
                ir.BlendType.MULTIPLY: "prod", ir.BlendType.DIVIDE: "ratio"}
_PRECEDENCE = {"+": 1, "-": 1, "*": 2, "/": 2}     # the grammar's, of its infix operators
_OPS = {t: (op.operator, _PRECEDENCE[op.operator]) for t, op in BLEND_OPS.items() if op.operator}
_ATOM, _UNARY = 4, 3
_LABEL_OK = _IDENT


def _hint(f: ir.Fragment) -> str:
    if isinstance(f, ir.Blender):
        return _BLEND_HINTS.get(f.type, "blend")
    if isinstance(f, ir.Geometry):
        if (f.layer_r, f.layer_g) == ("map_u", "map_v"):
            return "uv"
        if f.layer_r == "vertex":
            return "pos"
    if isinstance(f, ir.Color) and same_float(f.red, f.green) and same_float(f.green, f.blue):
        return "gray"
    return _HINTS.get(f.TYPE, "frag")


def _is_grey(f, value: float) -> bool:
    return isinstance(f, ir.Color) and all(same_float(c, value) for c in f.rgb)


class _Decompiler:
    def __init__(self, m: ir.Material, diags: list):
        self.m = m
        self.diags = diags
        self.frags = {i: _defined_enums(m, i, f, diags) for i, f in m.fragments.items()}
        self.links: dict = {}
        self.zero: set = set()

    def note(self, fid, text):
        f = self.frags.get(fid)
        self.diags.append(diag("W620", f"material '{self.m.name}', fragment {fid} "
                                       f"({f.TYPE.name.lower() if f else '?'}): {text}",
                               getattr(f, "span", None) or self.m.span))

    # ------------------------------------------------------------------ analysis
    def fix_links(self):
        """Decide every link as written: the target id, None, or 'zero' (written
        as 0, black, which is what a missing link reads as)."""
        for i, f in self.frags.items():
            required = _required(f)
            for name in ir.link_fields(f):
                r = getattr(f, name)
                key = (i, name)
                if r is not None and r not in self.frags:
                    self.note(i, f"its {name} names fragment {r}, which does not exist; written as no link")
                    r = None
                if r is not None and isinstance(self.frags[r], ir.Output):
                    self.note(i, f"its {name} links to an output, which the language cannot write "
                                 "(outputs are roots); written as 0")
                    self.zero.add(key)
                    r = None
                if isinstance(f, ir.Blender) and name not in required and r is not None:
                    self.note(i, f"a {f.type.name.lower()} blender with a control link, which "
                                 f"{f.type.name.lower()} ignores and the language cannot write; the control "
                                 "is kept as a binding of its own")
                    r = None
                if r is None and name in required and key not in self.zero:
                    self.note(i, f"it has no {name} link, which the language cannot leave out; "
                                 "written as 0 (black, what a missing link reads as)")
                    self.zero.add(key)
                self.links[key] = r

    def link(self, i, name):
        return self.links[(i, name)]

    def analyse(self):
        self.fix_links()
        uses = {i: 0 for i in self.frags}
        for (i, name), r in self.links.items():
            if r is not None:
                uses[r] += 1
        self.uses = uses
        succ = _succ(self.frags, self.links)
        cyclic = graph.cyclic(succ)
        self.order = graph.topological_order(succ, break_cycles=True)
        # A binding for: what is used more than once, never, or on a cycle (the
        # language needs one); what the source named (the author's structure, kept);
        # ramps and matrices (their blocks and rows read better on their own).
        self.bound = {i for i, f in self.frags.items()
                      if not isinstance(f, ir.Output)
                      and (uses[i] != 1 or i in cyclic or _usable_name(f.name)
                           or isinstance(f, (ir.Ramp, ir.Matrix)))}
        # Patterns that fold a used-once child into the parent's notation.
        self.consumed: set = set()
        self.neg: set = set()
        self.clamp3: set = set()
        for i, f in self.frags.items():
            if isinstance(f, ir.Blender) and f.type == ir.BlendType.MULTIPLY:
                a, b = self.link(i, "data_a"), self.link(i, "data_b")
                if (a is not None and b is not None and b not in self.bound and _is_grey(self.frags[b], -1.0)
                        and not _is_number(self.frags[a], a in self.bound)):
                    self.neg.add(i)
                    self.consumed.add(b)
            if isinstance(f, ir.Clamp) and not f.min:
                d = self.link(i, "data")
                if d is not None and d not in self.bound and isinstance(self.frags[d], ir.Clamp) \
                        and self.frags[d].min and self.link(d, "data") is not None:
                    self.clamp3.add(i)
                    self.consumed.add(d)
        self.limit_depth()
        self.name_bindings()

    def children(self, i):
        """The fragments written inside fragment i's expression."""
        out = []
        for name in ir.link_fields(self.frags[i]):
            r = self.link(i, name)
            if r is None:
                continue
            if r in self.consumed:
                out.extend(c for c in self.children(r))
            elif r not in self.bound:
                out.append(r)
        return out

    def limit_depth(self):
        """Bind subexpressions that would nest deeper than MAX_INLINE_DEPTH."""
        height: dict = {}
        for i in self.order:
            if i in self.consumed:
                continue
            h = 1 + max((height.get(c, 1) for c in self.children(i)), default=0)
            if h > MAX_INLINE_DEPTH and not isinstance(self.frags[i], ir.Output):
                self.bound.add(i)
                h = 1
            height[i] = h
            if i in self.bound:
                height[i] = 1

    def name_bindings(self):
        taken = set(_RESERVED)
        self.names = {}
        next_k: dict = {}    # base -> the suffix to try first (taken only grows: linear, not quadratic)
        for i in self.frags:
            if i not in self.bound:
                continue
            f = self.frags[i]
            base = f.name if _usable_name(f.name) else _hint(f)
            k = next_k.get(base, 1)
            name = base if k == 1 else f"{base}_{k}"
            while name in taken:
                k += 1
                name = f"{base}_{k}"
            next_k[base] = k
            taken.add(name)
            self.names[i] = name

    # ------------------------------------------------------------------ writing
    def write(self, header: Sequence[str] = ()) -> str:
        self.analyse()
        out = [comment(h) for h in header]
        out.append(f"material {ident(self.m.name)} {{")
        order = [i for i in self.order if i in self.bound]
        for i in order:
            out.append(f"    {self.names[i]} = {self.expr(i)[0]}")
        for i, f in self.frags.items():
            if isinstance(f, ir.Output):
                out.append("    " + self.output(i, f))
        out.append("}")
        return "\n".join(out) + "\n"

    def ref(self, i, name, level=0) -> str:
        key = (i, name)
        if key in self.zero:
            return "0"
        r = self.links[key]
        if r in self.bound:
            return self.names[r]
        text, lv = self.expr(r)
        return f"({text})" if lv < level else text

    def output(self, i, f: ir.Output) -> str:
        label = f.label
        if not _LABEL_OK.match(label):
            # a name now, within the wire's length (ident's "out_" before 12 digits is 16 bytes)
            label = ident(label, "out")[:ir.NAME_MAX_BYTES] if label else "unlabelled"
            self.note(i, f"output label {f.label!r} is not a name in the language; written as {label}")
        args = [f"{n}: {self.ref(i, n)}" for n in ("front", "back")
                if self.link(i, n) is not None or (i, n) in self.zero]
        return f"output {label}({', '.join(args)})"

    def string(self, i, s: str) -> str:
        t = spellable(s)
        if t != s:
            self.note(i, f"the string \"{display(s)}\" holds a line break or another control character, "
                         f"which a string literal cannot; written as \"{display(t)}\"")
        return string_text(t)

    def expr(self, i) -> tuple[str, int]:
        """Fragment i written as an expression: (text, precedence level)."""
        f = self.frags[i]
        T = ir.FragmentType
        t = f.TYPE
        if t == T.COLOR:
            text = color_text(f.rgb, as_fragment=True)
            return text, (_UNARY if text.startswith("-") else _ATOM)
        if t == T.BLENDER:
            return self.blender(i, f)
        if t in (T.LIGHT, T.REFLECTION, T.TRANSPARENCY, T.VOLUME):
            return self.shading_call(i, f), _ATOM
        if t in (T.VIEW, T.GEOMETRY, T.TEXTURE, T.NOISE):
            return self.lookup_call(i, f), _ATOM
        return self.shaping_call(i, f), _ATOM

    def shading_call(self, i, f) -> str:
        """A light, reflection, transparency or volume, as its call."""
        T = ir.FragmentType
        t = f.TYPE
        if t == T.LIGHT:
            args = []
            if f.type != ir.LightType.DIRECT_AND_AMBIENT:
                args.append(CANONICAL_WORDS["light"][f.type])
            if not same_float(f.normal_falloff, 0.0):
                args.append(f"normal_falloff: {number_text(f.normal_falloff)}")
            if f.brdf != ir.NO_NODE:
                args.append(f"brdf: {f.brdf}")
            for n in ("brdf_r", "brdf_g", "brdf_b"):
                if getattr(f, n):
                    args.append(f"{n}: {self.string(i, getattr(f, n))}")
            return _call("light", args)
        if t == T.REFLECTION:
            return _call("reflection", [] if same_float(f.normal_falloff, 0.0)
                         else [number_text(f.normal_falloff)])
        if t == T.TRANSPARENCY:
            args = []
            if not same_float(f.normal_falloff, 0.0):
                args.append(f"normal_falloff: {number_text(f.normal_falloff)}")
            if not same_float(f.refraction_index, 1.0):
                args.append(f"refraction_index: {number_text(f.refraction_index)}")
            return _call("transparency", args)
        if t == T.VOLUME:
            args = []
            if not same_float(f.diffusion, 0.0):
                args.append(f"diffusion: {number_text(f.diffusion)}")
            col = (f.col_r, f.col_g, f.col_b)
            if not all(same_float(c, 0.0) for c in col):
                args.append(f"color: {color_text(col, False)}")
            return _call("volume", args)
        raise AssertionError(t)

    def lookup_call(self, i, f) -> str:
        """What reads the surface or the view: view, geometry, texture, noise."""
        T = ir.FragmentType
        t = f.TYPE
        if t == T.VIEW:
            return "view()"
        if t == T.GEOMETRY:
            layers = [f.layer_r, f.layer_g, f.layer_b]
            while layers and layers[-1] == "":
                layers.pop()
            return _call("geometry", [self.string(i, s) for s in layers])
        if t == T.TEXTURE:
            args = ["none" if f.bitmap == ir.NO_NODE else str(f.bitmap), self.ref(i, "mapping")]
            for n in ("layer_r", "layer_g", "layer_b"):
                if getattr(f, n) != "color_" + n[-1]:
                    args.append(f"{n}: {self.string(i, getattr(f, n))}")
            if not f.filtered:
                args.append("filtered: false")
            return _call("texture", args)
        if t == T.NOISE:
            return _call("noise", [CANONICAL_WORDS["noise"][f.type], self.ref(i, "mapping")])
        raise AssertionError(t)

    def shaping_call(self, i, f) -> str:
        """What reshapes a signal (clamp, matrix, ramp) or picks one (animation, alternative)."""
        T = ir.FragmentType
        t = f.TYPE
        if t == T.CLAMP:
            if i in self.clamp3:
                inner = self.frags[self.link(i, "data")]
                return _call("clamp", [self.ref(self.link(i, "data"), "data"), color_text(f.limit, False),
                                       color_text(inner.limit, False)])
            return _call("min" if f.min else "max", [self.ref(i, "data"), color_text(f.limit, False)])
        if t == T.MATRIX:
            nums = ", ".join(number_text(x) for x in f.matrix)
            return _call("matrix", [self.ref(i, "data"), f"[{nums}]"])
        if t == T.RAMP:
            args = [self.ref(i, "mapping")]
            if f.channel != ir.RampChannel.RED or f.type != ir.RampType.LINEAR:
                args.append(CANONICAL_WORDS["ramp_channel"][f.channel])
            if f.type != ir.RampType.LINEAR:
                args.append(CANONICAL_WORDS["ramp_type"][f.type])
            pts = " ".join(f"{_ramp_pos(p.pos)}: {_ramp_color(p.rgb)}" for p in f.points)
            return _call("ramp", args) + (f" {{ {pts} }}" if pts else " {}")
        if t == T.ANIMATION:
            return _call("animation", [self.string(i, f.label)])
        if t == T.ALTERNATIVE:
            return _call("alternative", [self.ref(i, "alt_a"), self.ref(i, "alt_b")])
        raise AssertionError(t)   # outputs are written by output()

    def blender(self, i, f: ir.Blender) -> tuple[str, int]:
        if f.type == ir.BlendType.FADE:
            return _call("mix", [self.ref(i, "data_b"), self.ref(i, "data_a"), self.ref(i, "control")]), _ATOM
        if i in self.neg:
            text = self.ref(i, "data_a", _UNARY)
            if text.startswith("-"):
                text = f"({text})"
            return "-" + text, _UNARY
        op, lv = _OPS[f.type]
        return f"{self.ref(i, 'data_a', lv)} {op} {self.ref(i, 'data_b', lv + 1)}", lv


def _ramp_pos(v: float) -> str:
    # Points follow each other without a separator: "0.5 -0.25: ..." would read
    # as the subtraction 0.5 - 0.25, so a negative position is parenthesised.
    t = number_text(v)
    return f"({t})" if t.startswith("-") else t


def _ramp_color(rgb) -> str:
    # ...and a colour ending in a name ("nan") before "(" would read as a call.
    t = color_text(rgb, False)
    return f"({t})" if t.endswith(("nan", "inf")) else t


def _usable_name(name) -> bool:
    return bool(name) and _IDENT.match(name) is not None and name not in _RESERVED


def _call(name: str, args: list) -> str:
    return f"{name}({', '.join(args)})"


def _is_number(f, bound: bool) -> bool:
    """Whether fragment f, written inline, is a number literal (so that ``-f``
    would lower to one colour instead of a blender)."""
    if bound or not isinstance(f, ir.Color):
        return False
    return not color_text(f.rgb, True).startswith(("rgb", "linear", "#", "nan", "inf"))


def _required(f) -> tuple:
    # The language writes both paths of an alternative, though a graph may
    # leave one out.
    return ("alt_a", "alt_b") if isinstance(f, ir.Alternative) else required_links(f)


def _succ(frags: dict, links: dict) -> dict:
    """The graph as written: every fragment's links after fix_links."""
    succ: dict = {i: [] for i in frags}
    for (i, _), r in links.items():
        if r is not None:
            succ[i].append(r)
    return succ


# --------------------------------------------------------------------------- the public functions


def decompile_material(m: ir.Material, header: Sequence[str] = ()) -> tuple[str, list[Diagnostic]]:
    """One material as source (header lines become comments above it)."""
    diags: list[Diagnostic] = []
    text = _Decompiler(m, diags).write(header)
    return text, diags


@dataclass
class Decompiled:
    text: str
    diagnostics: list
    #: indices of the materials written as an approximation (W620, E201 in
    #: them): those compile back to a different graph
    approximated: set = field(default_factory=set)
    #: the parse of ``text`` (path "<decompiled>"), for a caller that compiles it
    parsed: object = None


def decompile(materials: Iterable[ir.Material], *, title: Optional[str] = None,
              headers: Optional[dict] = None) -> Decompiled:
    """Materials as one source file in the canonical layout (matc.frontend.format).
    ``headers``: material index -> comment lines written above it.  Material
    names are made into language names, unique within the file."""
    from matc.frontend.format import format_parsed
    diags: list[Diagnostic] = []
    approximated: set = set()
    parts = []
    if title:
        parts.append("".join(comment(t) + "\n" for t in title.split("\n")))
    seen: set = set()
    for k, m in enumerate(materials):
        name = ident(m.name)
        base, n = name, 1
        while name in seen:
            n += 1
            name = f"{base}_{n}"
        seen.add(name)
        # A hyphen written as an underscore ("cylinder-mat", as Verse tools name
        # materials) is the expected spelling, not worth a warning on every file.
        if name != m.name and (n > 1 or name != m.name.replace("-", "_")):
            diags.append(diag("W620", f"material '{m.name}': its name is not a name in the language "
                                      f"or is taken; written as {name}", m.span))
        import dataclasses
        m2 = dataclasses.replace(m, name=name)
        head = list((headers or {}).get(k, ()))
        text, d = decompile_material(m2, head)
        if any(x.code in ("W620", "E201") for x in d):
            approximated.add(k)
        diags += [_rename(x, name, m.name) for x in d]
        parts.append(text)
    src = "\n".join(parts)
    text, parsed = format_parsed(src, "<decompiled>")
    return Decompiled(text, diags, approximated, parsed)


def _rename(d: Diagnostic, new: str, old: str) -> Diagnostic:
    if new == old:
        return d
    import dataclasses
    return dataclasses.replace(d, message=d.message.replace(f"material '{new}'", f"material '{old}'", 1))
