"""Dead-fragment removal: outputs are the roots; whatever none of them reaches goes."""
from __future__ import annotations

import dataclasses

from matc.ir.fragments import Material
from matc.ir.graph import live


def prune_dead(material: Material) -> Material:
    """The material without the fragments no output reaches; the rest keep their
    ids and order. Bindings to removed fragments are dropped with them."""
    keep = live(material)
    if len(keep) == len(material.fragments):
        return material
    frags = {fid: f for fid, f in material.fragments.items() if fid in keep}
    bindings = tuple(b for b in material.bindings if b.fragment in keep)
    return dataclasses.replace(material, fragments=frags, bindings=bindings)
