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

import re
from dataclasses import dataclass, field
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Diagnostic, Note, diag
from matc.display import display
from matc.ir.fragments import Span
from matc.readers.vml_dom import Element, _parse_xml
from matc.readers.vml_bitmaps import TILE, Bitmap, BitmapLayer, BitmapReading
from matc.readers.vml_fragments import _KNOWN_NODES, FragmentReading
from matc.readers.vml_values import _hint, _id_number, _short, read_real

__all__ = ["TILE", "Bitmap", "BitmapLayer", "Element", "Origin", "VmlResult", "load_vml", "load_vml_scene",
           "read_real"]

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


class _Reader(FragmentReading, BitmapReading):
    """One document: its nodes (ids per kind, later ones replacing earlier),
    the diagnostics helpers and number reading every part shares; material
    nodes are read by FragmentReading (matc.readers.vml_fragments), bitmap
    nodes by BitmapReading (matc.readers.vml_bitmaps)."""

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
