"""Packages of a baked texture set that engines and DCC tools open as they
are: a glTF 2.0 asset (:mod:`.gltf`) and a MaterialX document (:mod:`.mtlx`).

Each writer is a pure function of a :class:`~matc.run.texture_set.TextureSet`
and the package's own path (image references are relative to it) that
returns the package's bytes; :func:`write_package` writes them atomically.
What a package needs of the set, and what it cannot take, is checked twice
by the same code: before the bake, on the maps the bake plans to write
(:func:`package_problems`), so that a bad combination costs no pixels and
leaves no file; and by the writer itself, on the maps that were written.
"""
from __future__ import annotations

from matc.backends.packages.needs import (
    ALWAYS, BASE_COLOURS, GLTF_IMAGE_SUFFIXES, HEIGHT_MAX, HEIGHT_MIN, HEIGHT_RANGE, NORMAL_CONVENTION, SUFFIXES,
    TILEABLE, WHERE_DISPLACED, WHERE_LOBES, base_colour, check_packages, constant, height_span, map_problems,
    needed_maps, package_kind, package_kind_of, package_problems, relative_reference, seam_note, set_problems,
    tileable, uri_reference, usage, with_package_maps)

__all__ = [
    "ALWAYS", "BASE_COLOURS", "GLTF_IMAGE_SUFFIXES", "HEIGHT_MAX", "HEIGHT_MIN", "HEIGHT_RANGE",
    "NORMAL_CONVENTION", "SUFFIXES", "TILEABLE", "WHERE_DISPLACED", "WHERE_LOBES", "base_colour", "check_packages",
    "constant", "height_span", "map_problems", "needed_maps", "package_kind", "package_kind_of", "package_problems",
    "relative_reference", "seam_note", "set_problems", "tileable", "uri_reference", "usage", "with_package_maps",
    "package_bytes", "write_package"]


def package_bytes(option: str, path: str, texture_set) -> bytes:
    """The bytes of the package at ``path`` (its kind from ``option`` and the suffix)."""
    kind = package_kind(option, path)
    if kind == "mtlx":
        from matc.backends.packages.mtlx import mtlx_document
        return mtlx_document(texture_set, path)
    from matc.backends.packages.gltf import glb_asset, gltf_asset
    return gltf_asset(texture_set, path) if kind == "gltf" else glb_asset(texture_set)


def write_package(option: str, path: str, texture_set, *, follow_links: bool = True) -> None:
    """Check, make and atomically write one package (one file: a .gltf's buffer
    is a data URI inside it, so the asset appears whole or not at all).
    ``follow_links`` False for a name made of a pattern (matc.system.atomic)."""
    from matc.system.atomic import write_atomic
    package_problems(option, path, {m.map: m.path for m in texture_set.maps},
                     {m.map: m.metadata for m in texture_set.maps})
    write_atomic(path, package_bytes(option, path, texture_set), follow_links=follow_links)
