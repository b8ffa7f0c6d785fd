"""Lint: legal graphs that are probably not what their author meant (W400-W407,
and from the value ranges of matc.passes.ranges W410-W411).

Runs on the unoptimised graph, so that what it points at is what the author
wrote.  Tolerates graphs the validator rejects (dangling links, cycles): it
never raises, it just has less to say about them.
"""
from __future__ import annotations

from typing import Optional

from matc.diagnostics import Diagnostic, Note, Replacement, diag
from matc.ir.fragments import (OUTPUT_LABELS, Alternative, Blender, BlendType, Color, Geometry, Material, Span,
                               Texture, is_id, links)
from matc.ir.printer import describe
from matc.ir.graph import Shape, live, reachable, shape_of, successors, topological_order
from matc.passes.merge import equivalence_classes
from matc.passes.ranges import value_ranges
from matc.semantics.table import bitmap_node, geometry_layers

#: Layer names Verse data uses by convention (reference-renderer-notes.md): geometry
#: layers, and the layers of a bitmap node that a texture reads.
GEOMETRY_LAYERS = ("vertex", "map_u", "map_v", "color_r", "color_g", "color_b", "normal")
BITMAP_LAYERS = ("color_r", "color_g", "color_b")

_CHANNELS = ("red", "green", "blue")


# --------------------------------------------------------------------------- names

def edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions and
    swaps of neighbours each cost 1."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        cur = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        prev2, prev = prev, cur
    return prev[len(b)]


#: A channel spelt out at the end of a layer name: "color_red" means color_r.
_SPELT_CHANNEL = {"_red": "_r", "_green": "_g", "_blue": "_b"}


def _normalise(name: str) -> str:
    n = name.lower().replace("colour", "color")
    for sep in "- .":
        n = n.replace(sep, "_")
    for spelt, short in _SPELT_CHANNEL.items():
        if n.endswith(spelt):
            return n[:-len(spelt)] + short
    return n


def closest_name(name: str, known, max_distance: int = 1):
    """The one known name that ``name`` most likely misspells, or None.

    A match is a name equal after folding case, separators and the British
    "colour", or within ``max_distance`` edits of it; if two known names are
    equally close, none is suggested (``map_w`` may well be a real layer)."""
    if not name or name in known:
        return None
    n = _normalise(name)
    scored = sorted((edit_distance(n, k), k) for k in known)
    best_d, best = scored[0]
    if best_d > max_distance or (len(scored) > 1 and scored[1][0] == best_d):
        return None
    return best


# --------------------------------------------------------------------------- rules

def _dead(material: Material, alive: set[int], succ) -> list[Diagnostic]:
    """W400 for fragments no output reaches, except what an unused binding
    accounts for (W401 says that).  One warning per dead root, counting what
    only it keeps alive, rather than one per fragment of a dead subtree."""
    frags = material.fragments
    dead = [fid for fid in frags if fid not in alive]
    if not dead:
        return []
    dead_set = set(dead)
    unused_roots = [b.fragment for b in material.bindings
                    if b.uses == 0 and is_id(b.fragment) and b.fragment in dead_set]
    covered = reachable(succ, unused_roots)
    remaining = [fid for fid in dead if fid not in covered]
    remaining_set = set(remaining)
    used_by_dead = {r for fid in dead for r in links(frags[fid])}
    out = []
    seen: set[int] = set()

    def mark(root):
        # iterative: how many dead fragments this root uses that no earlier root reported
        count, stack = 0, [root]
        while stack:
            fid = stack.pop()
            if fid in seen or fid not in remaining_set:
                continue
            seen.add(fid)
            count += 1
            stack.extend(links(frags[fid]))
        return count - 1

    roots = [fid for fid in remaining if fid not in used_by_dead]
    # Fragments on dead cycles have no root; they are reported one by one.
    for fid in roots + remaining:
        if fid in seen:
            continue
        n = mark(fid)
        tail = ("" if n == 0 else ", nor is the fragment it uses" if n == 1
                else f", nor are the {n} fragments it uses")
        out.append(diag("W400", f"{describe(fid, frags[fid], material.ids_written)} is not used by any output{tail}; "
                                f"remove it, or link it to an output", getattr(frags[fid], "span", None)))
    return out


def _unused_bindings(material: Material) -> list[Diagnostic]:
    out = []
    for b in material.bindings:
        if b.uses == 0:
            frag = material.fragments.get(b.fragment) if is_id(b.fragment) else None
            span = b.span if b.span is not None else getattr(frag, "span", None)
            out.append(diag("W401", f"binding '{b.name}' is never used; remove it, or use it in an output",
                            span))
    return out


def _layer_typos(fid, frag, material: Material) -> list[Diagnostic]:
    known = GEOMETRY_LAYERS if isinstance(frag, Geometry) else BITMAP_LAYERS
    out = []
    for field in ("layer_r", "layer_g", "layer_b"):
        name = getattr(frag, field)
        if not isinstance(name, str):
            continue
        guess = closest_name(name, known)
        if guess is not None:
            out.append(diag("W402", f"{describe(fid, frag, material.ids_written)}: field '{field}' names layer '{name}'; did you "
                                    f"mean '{guess}'? (layer names must match exactly)",
                            # VML: the field's element; source: the call (the fix has the literal's place)
                            material.field_spans.get((fid, field), frag.span) if material.ids_written else frag.span,
                            replacement=_string_fix(material, fid, field, guess)))
    return out


def _string_fix(material: Material, fid: int, field: str, guess: str) -> Optional[Replacement]:
    """The fix of a misspelt string field written in source: the letters
    inside its literal's quotes become ``guess`` (None for what the source
    did not write as one literal on one line, and for JSON, bytes and VML)."""
    sp = material.field_spans.get((fid, field)) if not material.ids_written else None
    if sp is None or sp.line != sp.end_line or sp.end_col - sp.col < 2:
        return None
    return Replacement(Span(sp.file, sp.line, sp.col + 1, sp.end_line, sp.end_col - 1), guess)


def _scene_needs(material: Material) -> dict[int, bool]:
    """Per fragment: whether its value reads something a scene may lack (a
    geometry layer or a bitmap). Unknown (on a cycle) counts as yes."""
    frags = material.fragments
    succ = successors(material)
    needs: dict[int, bool] = {}
    for fid in topological_order(succ):
        f = frags[fid]
        own = bitmap_node(f) is not None or bool(geometry_layers(f))
        needs[fid] = own or any(needs.get(r, True) for r in succ[fid])
    return needs


def _alternatives(material: Material) -> list[Diagnostic]:
    frags = material.fragments
    alts = [(fid, f) for fid, f in frags.items() if isinstance(f, Alternative)]
    if not alts:
        return []
    needs = _scene_needs(material)
    classes = equivalence_classes(material)
    out = []
    for fid, f in alts:
        a, b = f.alt_a, f.alt_b
        if not (is_id(a) and is_id(b) and a in frags and b in frags) or {a, b} & material.failed:
            continue
        if classes.get(a, a) == classes.get(b, b):
            why = "paths A and B compute the same thing"
        elif not needs.get(a, True):
            why = (f"path A ({describe(a, frags[a], material.ids_written)}) reads no geometry layer and no texture, so every "
                   f"scene can render it")
        else:
            continue
        out.append(diag("W403", f"{describe(fid, f, material.ids_written)}: path B can never be chosen: {why}",
                        f.span, [Note(f"path B is {describe(b, frags[b], material.ids_written)}", frags[b].span)]))
    return out


def _division(material: Material, fid, f) -> list[Diagnostic]:
    d = material.fragments.get(f.data_b) if is_id(f.data_b) else None
    if not isinstance(d, Color) or f.data_b in material.failed:    # a failed rgb(): its error says enough
        return []
    zero = [c for c, v in zip(_CHANNELS, d.rgb) if v == 0.0]
    if not zero:
        return []
    what = f"{describe(fid, f, material.ids_written)} divides by"
    if len(zero) == 3 and not d.name and not material.ids_written:
        message = f"{what} 0; the result is inf or nan"      # as written: "x / 0"
    else:
        which = " and ".join(zero)
        message = (f"{what} {_divisor(material, f.data_b, d)}, whose {which} "
                   f"channel{'s are' if len(zero) > 1 else ' is'} 0; the result there is inf or nan")
    return [diag("W404", message, f.span, [Note("the divisor is here", d.span)])]


def _divisor(material: Material, fid, d: Color) -> str:
    """A constant divisor as the author wrote it: its binding or id, else its value."""
    if d.name or material.ids_written:
        return describe(fid, d, material.ids_written)
    return "rgb(" + ", ".join(str(int(v)) if v.is_integer() else repr(v) for v in d.rgb) + ")"


def _outputs(material: Material) -> list[Diagnostic]:
    out = []
    by_label: dict[str, list] = {}
    for fid, f in material.outputs():
        label = f.label
        if isinstance(label, str) and label not in OUTPUT_LABELS:
            guess = closest_name(label, OUTPUT_LABELS, 2)
            hint = f"; did you mean '{guess}'?" if guess else ""
            at = material.field_spans.get((fid, "label")) if not material.ids_written else None
            out.append(diag("W405", f"output label '{label}' is not one of {', '.join(OUTPUT_LABELS)}, "
                                    f"so renderers may ignore it{hint}", f.span,
                            replacement=Replacement(at, guess) if guess and at else None))
        if f.front is None and f.back is None:
            out.append(diag("W406", f"the '{label}' output has neither front nor back linked, so surfaces "
                                    f"using it are invisible", f.span))
        if isinstance(label, str):
            earlier = by_label.setdefault(label, [])
            if earlier:
                out.append(diag("W407", f"a second '{label}' output; renderers use only the last, so the "
                                        f"earlier one is ignored", f.span,
                                # only the one before: n outputs must not make n^2 notes
                                [Note(f"the earlier '{label}' output is here", earlier[-1][1].span)]))
            earlier.append((fid, f))
    return out


# --------------------------------------------------------------------------- ranges

#: How far past [0, 1] a colour may go before an 8-bit bake shows the clip:
#: half a step of 255, below which the stored byte is the same.
CLIP_TOLERANCE = 0.5 / 255


def _clip_amount(r) -> float:
    """How far the bounded range ``r`` leaves [0, 1] (0 when it does not)."""
    return max((max(0.0 - c.lo, c.hi - 1.0, 0.0) for c in r.channels if not c.empty), default=0.0)


def _clip_detail(r) -> str:
    parts = []
    for name, c in zip(_CHANNELS, r.channels):
        if c.empty:
            continue
        if c.lo < -CLIP_TOLERANCE:
            parts.append(f"{name} down to {c.lo:.3g}")
        if c.hi > 1.0 + CLIP_TOLERANCE:
            parts.append(f"{name} up to {c.hi:.3g}")
    return ", ".join(parts)


def _reads_failed(material: Material, succ) -> set:
    """The fragments whose value depends on a failed expression's stand-in:
    their ranges say more about the stand-in than about what was written."""
    if not material.failed:
        return set()
    out: set = set()
    for fid in topological_order(succ, break_cycles=True):
        if fid in material.failed or any(r in out for r in succ[fid]):
            out.add(fid)
    return out


def _colour_ranges(material: Material, ranges, failed: set) -> list[Diagnostic]:
    """W410 for a colour output side whose proven range leaves [0, 1].  Ranges
    the analysis cannot bound (an undeclared layer, an unbound bitmap, an
    animation, a division by a range holding 0) say nothing here."""
    frags = material.fragments
    out = []
    seen: set = set()
    for _, o in material.outputs():
        if o.label != "color":
            continue
        for side in ("front", "back"):
            root = getattr(o, side)
            if not is_id(root) or root not in ranges or root in seen or root in failed:
                continue
            seen.add(root)
            r = ranges[root]
            amount = _clip_amount(r)
            if not r.bounded or amount <= CLIP_TOLERANCE:
                continue
            frag = frags[root]
            out.append(diag("W410", f"the color output's {side} ({describe(root, frag, material.ids_written)}) "
                                    f"ranges over {r}: an 8-bit bake clips it to [0, 1] by up to {amount:.3g} "
                                    f"({_clip_detail(r)}); clamp or scale it into [0, 1]",
                            getattr(frag, "span", None) or o.span, [Note("the output is here", o.span)]))
    return out


def _divisor_ranges(material: Material, fid, f, ranges, failed: set) -> list[Diagnostic]:
    """W411 for a division whose divisor's bounded range holds 0 in some
    channel (a constant divisor is W404's)."""
    d = material.fragments.get(f.data_b) if is_id(f.data_b) else None
    if d is None or isinstance(d, Color) or f.data_b in failed or f.data_b not in ranges:
        return []
    r = ranges[f.data_b]
    zero = [(name, c) for name, c in zip(_CHANNELS, r.channels) if c.bounded and not c.empty and c.lo <= 0.0 <= c.hi]
    if not zero:
        return []
    names = [name for name, _ in zero]
    which = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return [diag("W411", f"{describe(fid, f, material.ids_written)} divides by "
                         f"{describe(f.data_b, d, material.ids_written)}, whose {which} "
                         f"channel{'s' if len(zero) > 1 else ''} can be 0 (it ranges over {r}); the result there "
                         f"is inf or nan: keep the divisor away from 0, e.g. with max(x, 0.001)",
                 f.span, [Note("the divisor is here", d.span)])]


def lint_material(material: Material, context=None, shape: Optional[Shape] = None) -> list[Diagnostic]:
    """Warnings W400-W411 for ``material``: unused bindings first, then the rest in
    fragment order per rule.  ``context``: the bake context (a scene's) the
    value ranges assume (matc.passes.ranges; None: the default); ``shape``:
    the material's (matc.ir.graph.shape_of), where the caller has it.  Never raises."""
    frags = material.fragments
    out = _unused_bindings(material)
    shape = shape_of(material) if shape is None else shape     # made once for every walk here
    succ = shape.succ
    # What failed expressions used is not dead: the errors say what is wrong there.
    alive = live(material, succ) | reachable(succ, material.failed)
    if material.outputs():      # without outputs, E207 already says everything is dead
        out += _dead(material, alive, succ)
    ranges = value_ranges(material.fragments, context, shape)
    failed = _reads_failed(material, succ)
    for fid, f in frags.items():
        if isinstance(f, (Geometry, Texture)):
            out += _layer_typos(fid, f, material)
        elif isinstance(f, Blender) and f.type == BlendType.DIVIDE:
            out += _division(material, fid, f) + _divisor_ranges(material, fid, f, ranges, failed)
    out += _alternatives(material)
    out += _outputs(material)
    out += _colour_ranges(material, ranges, failed)
    return out
