"""Dead-fragment removal: outputs are the roots; whatever none of them reaches goes."""
from __future__ import annotations

import dataclasses
from typing import Iterable

from matc.ir.fragments import Material, Output
from matc.passes.cycles import links


def reachable(material: Material, roots: Iterable[int]) -> set[int]:
    """Ids of the fragments reachable from ``roots`` by links (roots included),
    ignoring links to fragments that do not exist."""
    frags = material.fragments
    seen: set[int] = set()
    stack = [r for r in roots if r in frags]
    while stack:
        fid = stack.pop()
        if fid in seen:
            continue
        seen.add(fid)
        stack.extend(r for r in links(frags[fid]) if r in frags and r not in seen)
    return seen


def live(material: Material) -> set[int]:
    """The fragments some output reaches."""
    return reachable(material, (fid for fid, f in material.fragments.items() if isinstance(f, Output)))


def prune_dead(material: Material) -> Material:
    """The material without the fragments no output reaches; the rest keep their
    ids and order. Bindings to removed fragments are dropped with them."""
    keep = live(material)
    if len(keep) == len(material.fragments):
        return material
    frags = {fid: f for fid, f in material.fragments.items() if fid in keep}
    bindings = tuple(b for b in material.bindings if b.fragment in keep)
    return dataclasses.replace(material, fragments=frags, bindings=bindings)
