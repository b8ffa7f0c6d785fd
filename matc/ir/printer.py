"""A readable, deterministic dump of the fragment graph (``matc compile --emit ir``),
and the short names by which diagnostics refer to fragments.

One fragment per line::

    material marble @ marble.mat:3:1
      %1 = color(0.5, 0.5, 0.5)
      %3 = blender add(%1, %2)              # veins @ marble.mat:12:5
      %4 = output "color"(front=%3, back=-)

``matc compile --emit ir`` adds each fragment's value range to its comment
(``# veins @ marble.mat:12:5  range [0, 1]``, per channel where they differ).

Floats print with ``repr`` (shortest round-trip form, so ``-0.0``, ``nan`` and
``inf`` are visible and two dumps differ exactly when the values do).
"""
from __future__ import annotations

import json
from typing import Mapping, Optional

from matc.display import display, json_safe
from matc.ir.fragments import (BOOL, ENUM, IDENTITY16, MATRIX16, NAME, NO_NODE, NODE, RAMP_POINTS, REAL, REF,
                 Blender, Clamp, Color, Fragment, Material, Output, RampPoint, wire_fields)

# The field that names the fragment's flavour, printed as a word after the type.
_SELECTOR = {"Light": "type", "Noise": "type", "Blender": "type", "Ramp": "type"}
_COMMENT_COLUMN = 40


def type_name(frag) -> str:
    """``blender``, ``color``, ...; ``fragment`` for something that is not one."""
    t = getattr(frag, "TYPE", None)
    return t.name.lower() if t is not None and isinstance(frag, Fragment) else "fragment"


def describe(fid, frag, ids_written: bool = True) -> str:
    """How messages name a fragment, by what the author wrote: its binding
    when it has one (``blender 'veins'``); else, where the input wrote
    fragment ids (JSON, protocol bytes, VML: ``Material.ids_written``), the id
    (``blender with id 3``); else where its expression starts (``blender at
    4:12``).  Graph ids of lowered source (``%3`` in ``--emit ir``) are never
    shown: nobody wrote them."""
    name = getattr(frag, "name", None)
    kind = type_name(frag)
    if isinstance(name, str) and name:
        return f"{kind} '{name}'"
    if ids_written:
        return f"{kind} with id {fid}"
    span = getattr(frag, "span", None)
    if span is not None:
        return f"{kind} at {span.line}:{span.col}"
    return f"a {kind}"


def _real(x) -> str:
    return repr(float(x)) if isinstance(x, (int, float)) and not isinstance(x, bool) else repr(x)


def _ref(r) -> str:
    return "-" if r is None else f"%{r}"


def _enum_word(v) -> str:
    return v.name.lower() if hasattr(v, "name") else repr(v)


def format_value(kind: str, v) -> str:
    """One field's value in dump syntax."""
    try:
        if kind == REAL:
            return _real(v)
        if kind == REF:
            return _ref(v)
        if kind == NAME:
            return json_safe(json.dumps(v, ensure_ascii=False)) if isinstance(v, str) else repr(v)
        if kind == BOOL:
            return ("true" if v else "false") if isinstance(v, bool) else repr(v)
        if kind == ENUM:
            return _enum_word(v)
        if kind == NODE:
            return "none" if v == NO_NODE else f"node {v}"
        if kind == MATRIX16:
            if tuple(v) == IDENTITY16 and all(str(x) == str(y) for x, y in zip(v, IDENTITY16)):
                return "identity"
            return "[" + ", ".join(_real(x) for x in v) + "]"
        if kind == RAMP_POINTS:
            return "[" + ", ".join(
                f"{_real(p.pos)}: ({_real(p.red)}, {_real(p.green)}, {_real(p.blue)})"
                if isinstance(p, RampPoint) else repr(p) for p in v) + "]"
    except (TypeError, ValueError, AttributeError):
        pass
    return repr(v)


def format_fragment(frag) -> str:
    """The right-hand side of a dump line, e.g. ``blender add(%1, %2)``."""
    if not isinstance(frag, Fragment):
        return f"<not a fragment: {frag!r}>"
    head = type_name(frag)
    if isinstance(frag, Color):
        return f"{head}({_real(frag.red)}, {_real(frag.green)}, {_real(frag.blue)})"
    if isinstance(frag, Blender):
        args = [_ref(frag.data_a), _ref(frag.data_b)]
        if frag.control is not None:
            args.append(f"control={_ref(frag.control)}")
        return f"{head} {_enum_word(frag.type)}({', '.join(args)})"
    if isinstance(frag, Clamp):
        word = "min" if frag.min is True else "max" if frag.min is False else repr(frag.min)
        return (f"{head} {word}({_ref(frag.data)}, "
                f"({_real(frag.red)}, {_real(frag.green)}, {_real(frag.blue)}))")
    if isinstance(frag, Output):
        return (f"{head} {format_value(NAME, frag.label)}"
                f"(front={_ref(frag.front)}, back={_ref(frag.back)})")
    selector = _SELECTOR.get(type(frag).__name__)
    if selector:
        head += " " + _enum_word(getattr(frag, selector))
    args = [f"{wf.name}={format_value(wf.kind, getattr(frag, wf.name))}"
            for wf in wire_fields(frag) if wf.name != selector]
    return f"{head}({', '.join(args)})"


def _comment(frag) -> str:
    parts = []
    name = getattr(frag, "name", None)
    if name:
        parts.append(str(name))
    span = getattr(frag, "span", None)
    if span is not None:
        parts.append(f"@ {span}")
    return display(" ".join(parts), limit=None)     # names and paths come from the input


def format_material(material: Material, ranges: Optional[Mapping[int, object]] = None) -> str:
    """The whole graph, in the material's fragment order, ending with a newline;
    with ``ranges`` (matc.passes.ranges.value_ranges) each fragment's comment
    ends with its value range, ``range [0, 1]``."""
    head = f"material {material.name}"
    if material.span is not None:
        head += f" @ {material.span}"
    lines = [display(head, limit=None)]
    for fid, frag in material.fragments.items():
        text = f"  %{fid} = {format_fragment(frag)}"
        comment = _comment(frag)
        if ranges is not None and fid in ranges:
            comment = f"{comment}  range {ranges[fid]}" if comment else f"range {ranges[fid]}"
        if comment:
            text = f"{text.ljust(_COMMENT_COLUMN)}   # {comment}" if len(text) < _COMMENT_COLUMN \
                else f"{text}   # {comment}"
        lines.append(text)
    for b in material.bindings:
        where = f" @ {b.span}" if b.span is not None else ""
        lines.append(display(f"  let {b.name} = %{b.fragment}   # uses: {b.uses}{where}", limit=None))
    return "\n".join(lines) + "\n"
