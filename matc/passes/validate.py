"""The one checker: every field holds what its wire kind can carry, every
link lands, and the graph has what a receiver needs.

:func:`validate` is the pipeline's check.  :func:`representable` is the part
of it that decides whether a graph can be written at all (field kinds, string
and ramp limits, dangling links, the fragment count; plain ints count as
numbers and booleans): the back-ends ask it, together with the cycle check,
only of a material the pipeline has not checked (``Material.checked``).

Ranges matc enforces (E208), beyond what the kinds themselves imply (a
number field's are declared with it, in the IR schema: matc.ir.fragments,
ValueRange):

* ``normal_falloff`` (light, reflection, transparency): in [0, 1], as the
  published text defines it (0 flat, 1 randomly distributed normals); NaN is
  outside every range.
* ``refraction_index``: finite and > 0.  Indices below 1 are physical (leaving
  a denser medium), but 0, negatives, NaN and inf mean nothing to a refraction.
* ``diffusion`` (volume): finite and >= 0, an amount of scattering.
* Ramp positions: numbers (not NaN), and a first position the reference
  sender keeps (see ramp_position_problem); E203 when they do not increase.
* Colours (color, clamp limits, volume colour, ramp colours) and matrix
  coefficients are unrestricted: the text says values may lie outside [0, 1]
  "at both ends", and NaN/inf are legal values of the arithmetic (semantics.py).

Links matc requires (E210): both inputs of a blender, and the control of a fade;
the input of a clamp, matrix, ramp, noise and texture; at least one path of an
alternative; and a texture's bitmap node.  A link to an output fragment is E211,
from anywhere: outputs are roots.
"""
from __future__ import annotations

from enum import IntEnum
from typing import Optional

from matc.diagnostics import Diagnostic, diag
from matc.ir.fragments import (BOOL, ENUM, MATRIX16, MAX_FRAGMENTS, NAME, NAME_MAX_BYTES, NO_NODE, NODE,
                  RAMP_MAX_POINTS, RAMP_POINTS, REAL, REF, Alternative,
                  FRAGMENT_CLASSES, Fragment, Material, Output, RampPoint, Texture, is_id, wire_fields)
from matc.ir.printer import describe
from matc.semantics.table import required_links

_U32_MAX = 0xFFFFFFFF


# What each required link is for, to say in the message.
_NEEDS = {
    "data_a": "its A input", "data_b": "its B input", "control": "a control input",
    "data": "an input", "mapping": "an input to look up",
}


def _show(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


_ENUM_VALUES: dict = {}


def _enum_values(enum) -> frozenset:
    got = _ENUM_VALUES.get(enum)
    if got is None:
        got = _ENUM_VALUES[enum] = frozenset(int(m) for m in enum)
    return got


def _enum_choices(enum) -> str:
    return ", ".join(f"{m.name.lower()} ({int(m)})" for m in enum)


def ramp_position_problem(pts) -> Optional[tuple[str, str]]:
    """(code, why) for ramp positions the reference sender does not send as
    they are (wire-format.md, "Ramp rules"), else None.  ``pts``: RampPoints
    whose fields are numbers.

    * A NaN position is no number (E208).
    * The sender keeps the first point only if ``p > p - 1`` (double
      arithmetic): a first position of +-inf, or so large that ``p - 1 == p``
      (2^53 and beyond), makes it send the ramp with 0 points, which a server
      relays and which makes receivers drop the rest of their packet (E208).
    * It stops at the first position not strictly above the one before (E203).
    """
    for i, p in enumerate(pts):
        if p.pos != p.pos:
            return "E208", f"point {i + 1} has position nan; positions must be numbers"
    first = pts[0].pos
    if not first > first - 1:
        return "E208", (f"point 1 is at {first!r}, where p - 1 == p; the reference sender then sends "
                        f"the ramp with 0 points, which makes receivers drop the rest of its packet: "
                        f"start the ramp at a finite position of magnitude below 2^53")
    for i in range(1, len(pts)):
        a, b = pts[i - 1].pos, pts[i].pos
        if not a < b:
            return "E203", (f"point {i + 1} at position {b!r} does not come after point {i} at {a!r}; "
                            f"positions must be strictly increasing")
    return None


_CLASSES = frozenset(FRAGMENT_CLASSES.values())
#: per fragment class, what _Checker.fragment reads of each wire field: (name,
#: kind, enum, whether it has no range, the field), made once, not per fragment
_PLANS: dict = {}


class _Checker:
    def __init__(self, material: Material, strict: bool):
        self.frags = material.fragments
        self.ids_written = material.ids_written
        self.strict = strict
        self.out: list[Diagnostic] = []

    def report(self, code, fid, frag, text):
        self.out.append(diag(code, f"{describe(fid, frag, self.ids_written)}: {text}", getattr(frag, "span", None)))

    def fragment(self, fid, frag):
        if not is_id(fid):
            self.report("E200", fid, frag, f"fragment id {_show(fid)} is not an integer")
        plan = _PLANS.get(type(frag))
        if plan is None:
            if not isinstance(frag, Fragment) or type(frag) not in _CLASSES:
                self.report("E200", fid, frag, f"{_show(frag)} is not a fragment")
                return
            plan = _PLANS[type(frag)] = tuple((wf.name, wf.kind, wf.enum, wf.range is None, wf)
                                              for wf in wire_fields(frag))
        frags = self.frags
        for name, kind, enum, no_range, wf in plan:
            v = getattr(frag, name)
            # Fast paths for the common, valid case: a big graph is 100k of these.
            if kind == REF:
                if v is None or (type(v) is int and v in frags and type(frags[v]) is not Output):
                    continue
            elif kind == REAL:
                if type(v) is float and (no_range or not self.strict):
                    continue
            elif kind == NAME:
                if type(v) is str and len(v) <= NAME_MAX_BYTES and v.isascii() and "\0" not in v:
                    continue
            elif kind == ENUM:
                if type(v) is enum:
                    continue
            elif kind == BOOL:
                if v is True or v is False:
                    continue
            self.field(fid, frag, wf, v)
        if self.strict:
            self.links(fid, frag)

    def real(self, v) -> bool:
        """A number: a float; where not strict, an int too (the wire sends it)."""
        return isinstance(v, float) or (not self.strict and is_id(v))

    def field(self, fid, frag, wf, v):
        where = f"field '{wf.name}'"
        kind = wf.kind
        if kind == REAL:
            if not self.real(v):
                self.report("E200", fid, frag, f"{where} must be a real number, not {_show(v)}")
            elif wf.range is not None and self.strict and v not in wf.range:
                self.report("E208", fid, frag, f"{where} is {v!r}; it must be {wf.range.words}")
        elif kind == ENUM:
            if not is_id(v):
                self.report("E200", fid, frag, f"{where} must be one of {_enum_choices(wf.enum)}, not {_show(v)}")
            elif isinstance(v, IntEnum) and not isinstance(v, wf.enum):
                self.report("E200", fid, frag, f"{where} holds {type(v).__name__}.{v.name}, not a "
                                               f"{wf.enum.__name__}")
            elif v not in _enum_values(wf.enum):
                self.report("E201", fid, frag,
                            f"{where} is {int(v)}, which the protocol does not define; "
                            f"it must be one of {_enum_choices(wf.enum)}")
        elif kind == BOOL:
            if not (isinstance(v, bool) or (not self.strict and is_id(v) and v in (0, 1))):
                self.report("E200", fid, frag, f"{where} must be true or false, not {_show(v)}")
        elif kind == NODE:
            if not is_id(v) or not 0 <= v <= _U32_MAX:
                self.report("E200", fid, frag, f"{where} must be a node id (0 to {_U32_MAX}), not {_show(v)}")
        elif kind == NAME:
            self.name(fid, frag, where, v)
        elif kind == REF:
            self.ref(fid, frag, where, v)
        elif kind == MATRIX16:
            if not isinstance(v, (tuple, list)) or len(v) != 16 or not all(self.real(x) for x in v):
                self.report("E200", fid, frag, f"{where} must be 16 real numbers, not {_show(v)}")
        elif kind == RAMP_POINTS:
            self.points(fid, frag, where, v)

    def name(self, fid, frag, where, v):
        if not isinstance(v, str):
            self.report("E200", fid, frag, f"{where} must be a string, not {_show(v)}")
            return
        if "\0" in v:
            self.report("E200", fid, frag, f"{where} contains a NUL character, which ends the string on the wire")
            return
        try:
            n = len(v.encode("utf-8"))
        except UnicodeEncodeError:
            self.report("E200", fid, frag, f"{where} is not valid Unicode text: {_show(v)}")
            return
        if n > NAME_MAX_BYTES:
            self.report("E202", fid, frag,
                        f"{where} {v!r} is {n} bytes of UTF-8; at most {NAME_MAX_BYTES} survive "
                        f"the reference receiver")

    def ref(self, fid, frag, where, v):
        if v is None:
            return
        if not is_id(v):
            self.report("E200", fid, frag, f"{where} must be a fragment id or nothing, not {_show(v)}")
        elif v not in self.frags:
            self.report("E206", fid, frag, f"{where} links to id {v}, which no fragment has")
        elif isinstance(self.frags[v], Output) and self.strict:
            target = describe(v, self.frags[v], self.ids_written)
            if isinstance(frag, Output):
                self.report("E211", fid, frag, f"{where} links to {target}; an output takes a "
                                               f"value, not another output")
            else:
                self.report("E211", fid, frag, f"{where} links to {target}; outputs are roots "
                                               f"and feed no other fragment")

    def points(self, fid, frag, where, pts):
        if not isinstance(pts, (tuple, list)) or not all(
                isinstance(p, RampPoint) and all(self.real(x) for x in (p.pos, p.red, p.green, p.blue))
                for p in pts):
            self.report("E200", fid, frag, f"{where} must be ramp points of 4 real numbers, not {_show(pts)}")
            return
        if not pts:
            self.report("E205", fid, frag, f"{where} is empty; the reference sender does not send a ramp "
                                           f"without points")
            return
        if len(pts) > RAMP_MAX_POINTS:
            self.report("E204", fid, frag, f"{where} has {len(pts)} points; at most {RAMP_MAX_POINTS} fit "
                                           f"one packet")
        problem = ramp_position_problem(pts)
        if problem is not None:
            code, why = problem
            self.report(code, fid, frag, f"{where}: {why}")

    def links(self, fid, frag):
        for name in required_links(frag):
            if getattr(frag, name) is None:
                why = " (a fade mixes A and B by it)" if name == "control" else ""
                self.report("E210", fid, frag, f"field '{name}' is not linked; it needs {_NEEDS[name]}{why}")
        if isinstance(frag, Alternative) and frag.alt_a is None and frag.alt_b is None:
            self.report("E210", fid, frag, "fields 'alt_a' and 'alt_b' are both unlinked; an alternative "
                                           "needs at least one path")
        if isinstance(frag, Texture) and frag.bitmap == NO_NODE:
            self.report("E210", fid, frag, "field 'bitmap' names no bitmap node, so there is nothing to "
                                           "look up")


def validate(material: Material) -> list[Diagnostic]:
    """Errors E200-E211 for ``material``, fragments in material order, then the
    material-wide ones (E209, E207). Never raises, whatever the fields hold."""
    return _check(material, strict=True)


def representable(material: Material) -> list[Diagnostic]:
    """What :func:`validate` finds that makes ``material`` impossible to write
    (E200-E206, E208 of a ramp, E209), with plain ints accepted as numbers and
    booleans; not E207, E210, E211 or the ranges of E208, which a receiver
    survives.  Never raises."""
    return _check(material, strict=False)


def _check(material: Material, strict: bool) -> list[Diagnostic]:
    check = _Checker(material, strict)
    for fid, frag in material.fragments.items():
        check.fragment(fid, frag)
    n = len(material.fragments)
    if n > MAX_FRAGMENTS:
        check.out.append(diag("E209", f"material '{material.name}' has {n} fragments; 16-bit fragment "
                                      f"ids number at most {MAX_FRAGMENTS}", material.span))
    if strict and not any(isinstance(f, Output) for f in material.fragments.values()):
        check.out.append(diag("E207", f"material '{material.name}' has no output fragment, so it has "
                                      f"no effect", material.span))
    return check.out
