"""One GLSL function per output side: the fragments it needs, in dependency
order, each computed by its meaning (matc.semantics.table) in the recording
namespace, each fragment's value one ``MATC_PRECISE vec3`` local.

A fragment whose value the folder knows (a constant subgraph, at -O0 too) is
that value, float64 rounded once to a float32 literal, exactly as the
evaluator takes it: -O0 and -O1 give the same shader values.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

from matc.backends.glsl.dialect import GLSL
from matc.backends.glsl.names import function_name
from matc.backends.glsl.record import Recorder
from matc.backends.glsl.scene import Needs
from matc.ir.fragments import Material, Output, Program
from matc.passes.fold import known_constants
from matc.semantics.table import read_links, value


class SideFunction(NamedTuple):
    material: str
    label: str
    side: str
    name: str
    same_as: Optional[str]      # the front's function when back links the same fragment


def order(material: Material, root: int, context) -> list[int]:
    """Fragments ``root`` needs, each after its inputs (matc.passes.needed_fragments)."""
    from matc.passes import needed_fragments
    return needed_fragments(material, root, lambda frag, fid: read_links(frag, fid, context))


def side_body(material: Material, root: int, needs: Needs, context, lang=GLSL) -> str:
    """The statements of the function computing ``root``, ending in its return."""
    rec = Recorder(needs, context, lang)
    consts = known_constants(material)
    vals: dict[int, tuple] = {}
    for i in order(material, root, context):
        if i in consts:
            vals[i] = tuple(rec.lit(c) for c in consts[i])
            continue
        frag = material.fragments[i]
        vals[i] = rec.fragment_local(value(rec, frag, vals.__getitem__, i, context), frag.name or "")
    result = vals[root]
    return "\n".join(rec.lines + [f"    return {rec.triple_text(result)};"])


def _last_outputs(material: Material) -> list[tuple[int, Output]]:
    """One output per label, the last (renderers use only the last), in the
    order of their last appearance."""
    last: dict[str, tuple[int, Output]] = {}
    for i, o in material.outputs():
        last.pop(o.label, None)
        last[o.label] = (i, o)
    return list(last.values())


def sides(program: Program):
    """(material, label, side, root, same_as_front) for every linked output side."""
    for m in program.materials:
        for _, o in _last_outputs(m):
            if o.front is not None:
                yield m, o.label, "front", o.front, False
            if o.back is not None:
                yield m, o.label, "back", o.back, o.back == o.front


def _glsl_function(name: str, body: str) -> str:
    return f"vec3 {name}(MatcSurface s)\n{{\n{body}\n}}\n"


def side_functions(program: Program, context, keep=None, lang=GLSL, function=_glsl_function):
    """([(SideFunction, code)], Needs) for every side (or those ``keep`` names),
    spelt by ``lang`` (a dialect) and wrapped by ``function(name, body)``."""
    needs = Needs(lang.library)
    out = []
    for m, label, side, root, same in sides(program):
        name = function_name(m.name, label, side)
        if keep is not None and name not in keep:
            continue
        if same:
            front = function_name(m.name, label, "front")
            sf = SideFunction(m.name, label, side, name, front)
            code = function(name, f"    return {front}(s);")
        else:
            body = side_body(m, root, needs, context, lang)
            sf = SideFunction(m.name, label, side, name, None)
            code = function(name, body)
        out.append((sf, code))
    return out, needs
