"""Constant folding and exact algebraic identities.

Every value the folder computes comes from ``matc.semantics`` (``table.constant_value``
and the meanings it is built from): there is one table of what fragments compute,
and the evaluator and the GLSL writer read the same one.  So a fold to NaN or inf (``0/0``,
``inf - inf``, a ramp looked up at NaN) is exactly the value the runtime would
produce, and the folder keeps it rather than refusing or "fixing" it.

Rules, applied to each fragment once its inputs are done (topological order):

1. A fragment whose value cannot depend on the surface becomes one ``color``
   fragment with that value, in the same slot (same id, span and name).
   Only the inputs the fragment reads count: a non-fade blender ignores its
   control, and a matrix whose 3x3 block is all zeros ignores its input.
2. Identities, only where the result is bitwise the input for every input, NaN
   and -0.0 included, so folding can never change what a renderer shows:
   ``x*1``, ``1*x``, ``x/1``, ``x-(+0)``, ``x+(-0)``, ``(-0)+x``; fade with a
   control exactly 1 (gives A) or exactly 0 (gives B; ``-0.0 == 0`` selects B in
   semantics.arithmetic's FADE too); ``min(x, +inf)``, ``max(x, -inf)``; a matrix whose 3x3
   block is the identity (semantics.arithmetic.matrix is exact there).  Each constant
   must hold the identity value in all three channels.
   NOT identities, deliberately: ``x+(+0)`` (``-0.0 + 0.0`` is ``+0.0``),
   ``x-(-0)`` (the same sum), ``x*0`` (NaN and inf), ``0/x``.  Which identities
   hold is the semantics table's fact (``Meaning.identity``), beside the values.
   The fragment is then replaced by re-pointing every link to it at its input.
3. A clamp of a clamp in the same direction becomes one clamp with the tighter
   limit: IEEE minimum (maximum) is associative, NaN propagating and -0 < +0
   included, so ``min(min(x, a), b) == min(x, min(a, b))`` bit for bit.

Fragments replaced by re-pointing stay in the graph, now unlinked; the prune
pass after this one removes them (and the inputs only they used).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from matc.ir.fragments import Clamp, Color, Fragment, Material, Output, relink
from matc.ir.graph import successors, topological_order
from matc.semantics.arithmetic import clamp as clamp_value
from matc.semantics.table import MEANINGS, constant_value, identity_input, read_fields
from matc.semantics.xp import SCALAR


@dataclass(frozen=True)
class FoldStats:
    """What fold_constants did, for tests and benchmarks."""
    constants: int = 0     # fragments replaced by a color
    identities: int = 0    # fragments bypassed by an exact identity
    clamps: int = 0        # clamp-of-clamp pairs combined

    @property
    def total(self) -> int:
        return self.constants + self.identities + self.clamps


def fold_constants_counted(material: Material) -> tuple[Material, FoldStats]:
    """``fold_constants`` and how many of each rule it applied."""
    folded, stats, _ = _fold(material)
    return folded, stats


def known_constants(material: Material) -> dict[int, tuple]:
    """Every fragment whose value the folder knows, id -> its float64 triple:
    colours, the fragments it folds, and those an identity bypasses onto a
    constant (a fade of a surface value and a constant with control 0).  The
    evaluator and the GLSL writer take these values as they are, so a graph at
    -O0 shows, in any precision, what its optimised graph shows: one rounding
    of the exact value, never float32 arithmetic on the way to it."""
    return _fold(material)[2]


def _fold(material: Material) -> tuple[Material, FoldStats, dict[int, tuple]]:
    frags = material.fragments
    alias: dict[int, int] = {}          # replaced id -> the id its users now link to
    const: dict[int, tuple] = {}        # id -> value, for fragments now known constant
    new: dict[int, object] = {}
    n_const = n_ident = n_clamp = 0
    for fid in topological_order(successors(material)):
        if not isinstance(frags[fid], Fragment):
            continue
        frag = relink(frags[fid], alias)
        if isinstance(frag, Color):
            const[fid] = frag.rgb
            new[fid] = frag
            continue
        if MEANINGS[frag.TYPE].constant:
            reads = [getattr(frag, n) for n in read_fields(frag)]
            if all(r is None or r in const for r in reads):
                value = constant_value(frag, const)
                frag = Color(*value, span=frag.span, name=frag.name)
                const[fid] = value
                new[fid] = frag
                n_const += 1
                continue
        target = identity_input(frag, const.get)
        if target is not None and target in frags and not isinstance(frags[target], Output):
            alias[fid] = target
            if target in const:
                const[fid] = const[target]
            n_ident += 1
        elif isinstance(frag, Clamp) and isinstance(new.get(frag.data), Clamp) \
                and new[frag.data].min is frag.min:
            inner = new[frag.data]
            limit = clamp_value(SCALAR, frag, inner.limit)
            frag = dataclasses.replace(frag, red=limit[0], green=limit[1], blue=limit[2], data=inner.data)
            n_clamp += 1
        new[fid] = frag
    if n_const + n_ident + n_clamp == 0:
        return material, FoldStats(), const
    out = {fid: new[fid] if fid in new else relink(f, alias) for fid, f in frags.items()}
    bindings = tuple(b if b.fragment not in alias else dataclasses.replace(b, fragment=alias[b.fragment])
                     for b in material.bindings)
    folded = dataclasses.replace(material, fragments=out, bindings=bindings)
    return folded, FoldStats(n_const, n_ident, n_clamp), const


def fold_constants(material: Material) -> Material:
    """The material with constant subgraphs folded to colors and exact identities
    bypassed (see the module docstring for the rules and why each is exact)."""
    return fold_constants_counted(material)[0]
