"""Common-subexpression merging: fragments that compute the same thing become one.

Two fragments are the same when their ``ir.fragment_key`` (floats by bit
pattern) is equal after their inputs have been merged, so whole identical
subgraphs collapse bottom-up in one topological sweep.

Outputs are never merged, even with an identical twin: renderers use the last
output of each label, and merging ``a, b, a`` (same label) into its first copy
would make ``b`` the last.  Fragments on or behind a cycle are left alone.
"""
from __future__ import annotations

import dataclasses

from matc.ir.fragments import REF, Fragment, Material, Output, fragment_key, relink, wire_fields
from matc.ir.graph import successors, topological_order


_REF_SLOTS: dict[type, tuple[int, ...]] = {}


def _key(frag, cls: dict) -> tuple:
    """``fragment_key(relink(frag, cls))`` without building the remapped copy:
    the key holds each field at its wire position, after the type."""
    key = fragment_key(frag)
    slots = _REF_SLOTS.get(type(frag))
    if slots is None:
        slots = _REF_SLOTS[type(frag)] = tuple(i + 1 for i, wf in enumerate(wire_fields(frag)) if wf.kind == REF)
    if not slots:
        return key
    k = list(key)
    for i in slots:
        r = k[i]
        if type(r) is int and r in cls:
            k[i] = cls[r]
    return tuple(k)


def equivalence_classes(material: Material) -> dict[int, int]:
    """For every fragment id, the id of the fragment it merges into: the first,
    in material order, of the fragments that compute the same thing."""
    frags = material.fragments
    cls: dict[int, int] = {}            # id -> class (the class's first id in topological order)
    first: dict[tuple, int] = {}
    for fid in topological_order(successors(material)):
        frag = frags[fid]
        if isinstance(frag, Output) or not isinstance(frag, Fragment):
            cls[fid] = fid
            continue
        try:
            cls[fid] = first.setdefault(_key(frag, cls), fid)
        except TypeError:  # an unhashable field value: only the validator's business
            cls[fid] = fid
    rep_of_class: dict[int, int] = {}
    rep: dict[int, int] = {}
    for fid in frags:
        c = cls.get(fid)
        rep[fid] = fid if c is None else rep_of_class.setdefault(c, fid)
    return rep


def merge_identical(material: Material) -> Material:
    """The material with each group of identical fragments reduced to its first
    member, links re-pointed to it; the kept fragments keep their order."""
    rep = equivalence_classes(material)
    moved = {fid: r for fid, r in rep.items() if r != fid}
    if not moved:
        return material
    frags = {fid: relink(f, moved) for fid, f in material.fragments.items() if fid not in moved}
    bindings = tuple(dataclasses.replace(b, fragment=moved[b.fragment]) if b.fragment in moved else b
                     for b in material.bindings)
    return dataclasses.replace(material, fragments=frags, bindings=bindings)
