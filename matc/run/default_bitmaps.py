"""The bitmaps a material ships with.

A texture fragment names a bitmap *node* (a scene object), not a file; a
scene file or ``--bitmap NODE=FILE`` binds the node to an image.  A material
that needs a particular image can ship it beside itself instead: node N that
nothing else binds is read from ``bitmaps/N.png`` (or ``bitmaps/N.exr``) in
the directory of the material's source file.  Node ids name scene objects,
so every material of a directory shares one ``bitmaps/`` folder, as they would
share one scene; the stdlib's are in ``matc/data/stdlib_materials/bitmaps/`` (made by
``bench/make_stdlib_bitmaps.py``).  A scene or ``--bitmap`` always wins.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

from matc.ir.fragments import Material
from matc.semantics.table import bitmap_node
from matc.system.inputs import source_path

EXTENSIONS = (".png", ".exr")       # looked for in this order
FOLDER = "bitmaps"


def bitmap_nodes(materials: Iterable[Material]) -> set[int]:
    """The bitmap nodes the texture fragments of ``materials`` read."""
    return {bitmap_node(f) for m in materials for f in m.fragments.values() if bitmap_node(f) is not None}


def default_bitmaps(source, nodes: Iterable[int]) -> dict[int, str]:
    """node -> image file, for each of ``nodes`` that has a file in the
    ``bitmaps/`` folder beside ``source`` (a path; standard input and in-memory
    sources have no folder, so none)."""
    path = source_path(source)
    if path is None:
        return {}
    folder = Path(path).resolve().parent / FOLDER
    got = {}
    for node in sorted(nodes):
        for ext in EXTENSIONS:
            image = folder / f"{node}{ext}"
            if image.is_file():
                got[node] = str(image)
                break
    return got
