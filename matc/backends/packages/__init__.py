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
    ALWAYS, BASE_COLOURS, GLTF_IMAGE_SUFFIXES, HEIGHT_MAX, HEIGHT_MIN, HEIGHT_RANGE, KINDS, NORMAL_CONVENTION,
    SUFFIXES, TILEABLE, WHERE_DISPLACED, WHERE_LOBES, Package, PackageKind, base_colour, check_packages, constant,
    file_kind, height_span, map_problems, needed_maps, package_problems, relative_reference, seam_note,
    set_problems, tileable, uri_reference, usage, with_package_maps)

__all__ = [
    "ALWAYS", "BASE_COLOURS", "GLTF_IMAGE_SUFFIXES", "HEIGHT_MAX", "HEIGHT_MIN", "HEIGHT_RANGE", "KINDS",
    "NORMAL_CONVENTION", "SUFFIXES", "TILEABLE", "WHERE_DISPLACED", "WHERE_LOBES", "Package", "PackageKind",
    "base_colour", "check_packages", "constant", "file_kind", "height_span", "map_problems", "needed_maps",
    "package_problems", "relative_reference", "seam_note", "set_problems", "tileable", "uri_reference", "usage",
    "with_package_maps", "package_bytes", "write_package"]


def package_bytes(package: Package, texture_set) -> bytes:
    """The bytes of ``package`` (what it is from its kind and its file's suffix)."""
    kind = file_kind(package)
    if kind == "mtlx":
        from matc.backends.packages.mtlx import mtlx_document
        return mtlx_document(texture_set, package)
    from matc.backends.packages.gltf import glb_asset, gltf_asset
    return gltf_asset(texture_set, package) if kind == "gltf" else glb_asset(texture_set, package)


def write_package(package: Package, texture_set, *, follow_links: bool = True) -> None:
    """Check, make and atomically write one package (one file: a .gltf's buffer
    is a data URI inside it, so the asset appears whole or not at all).
    ``follow_links`` False for a name made of a pattern (matc.system.atomic)."""
    from matc.system.atomic import write_atomic
    package_problems(package, {m.map: m.path for m in texture_set.maps},
                     {m.map: m.metadata for m in texture_set.maps})
    write_atomic(package.path, package_bytes(package, texture_set), follow_links=follow_links)
