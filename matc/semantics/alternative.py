"""Alternative: one of two paths, chosen by the renderer (the context's
choice for this fragment), or the other when the chosen one is not linked;
black when neither is.  It reads only the path it takes."""
from __future__ import annotations

from typing import Optional

from matc.ir.fragments import Alternative
from matc.semantics.xp import BLACK


def chosen_field(frag: Alternative, fid: Optional[int], context) -> Optional[str]:
    """``alt_a`` or ``alt_b``: the link followed under ``context`` (None: none is linked)."""
    pick = context.choice(fid, frag.name)
    first, second = ("alt_b", "alt_a") if pick == "b" else ("alt_a", "alt_b")
    if getattr(frag, first) is not None:
        return first
    return second if getattr(frag, second) is not None else None


def alternative_reads(frag: Alternative, fid, context) -> tuple:
    if context is None:                 # no renderer yet: either could be read
        return ("alt_a", "alt_b")
    chosen = chosen_field(frag, fid, context)
    return () if chosen is None else (chosen,)


def alternative_value(xp, frag: Alternative, inputs):
    return next(iter(inputs.values()), BLACK)
