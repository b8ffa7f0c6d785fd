"""What a package needs of a texture set, and what it cannot take: the maps
it is made of, the file names and images it accepts, the metadata it reads
(matc.backends.packages makes and writes the packages; the writers, :mod:`.gltf`
and :mod:`.mtlx`, read this module, not the package, which imports them)."""
from __future__ import annotations

import os
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Mapping, Optional

from matc.diagnostics import MatcError, diag
from matc.display import display_path, unsafe

#: The kinds of package: a glTF 2.0 asset, a MaterialX document.
PackageKind = Literal["gltf", "mtlx"]
KINDS: tuple = ("gltf", "mtlx")
#: Which file names make which package.
SUFFIXES = {"gltf": (".gltf", ".glb"), "mtlx": (".mtlx",)}
#: The maps each package is made of: base colour always; the normal (and, for
#: MaterialX's displacement shader, the height) where the material displaces.
#: glTF has no displacement.
ALWAYS = ("albedo",)
WHERE_DISPLACED = {"gltf": ("normal",), "mtlx": ("normal", "height")}
#: The maps of a physically based surface each package holds where the
#: material's colour has the lobe (matc.run.pbr.surface_lobes); base_color
#: then takes the albedo's place as the base colour.  Without either lobe the
#: surface is a rough dielectric, metallic 0 and roughness 1: factors.
WHERE_LOBES = {"gltf": {"specular": ("base_color", "orm", "specular"),
                        "transmission": ("base_color", "orm", "transmission")},
               "mtlx": {"specular": ("base_color", "metallic", "roughness", "specular"),
                        "transmission": ("base_color", "roughness", "transmission")}}
BASE_COLOURS = ("base_color", "albedo")
#: glTF 2.0's core image formats, and KTX2 (Basis Universal) through the KHR_texture_basisu extension.
GLTF_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ktx2")
KTX2_SUFFIX = ".ktx2"

#: What a written map's metadata says about it (matc.run.texture_set.WrittenMap.metadata).
NORMAL_CONVENTION = "matc:normal_convention"      # "opengl" (+Y) or "directx" (-Y)
TILEABLE = "matc:tileable"                        # true when opposite edges meet
HEIGHT_RANGE = "matc:height_range"                # "normalized" (from [min, max] to [0, 1]) or "absolute"
HEIGHT_MIN, HEIGHT_MAX = "matc:height_min", "matc:height_max"
IOR = "matc:ior"                                  # a transmission map's refraction index
DEFAULT_IOR = 1.5                                 # glTF's and standard_surface's own


@dataclass(frozen=True)
class Package:
    """A package a run writes: its ``kind``, its file (in a set's run, a
    pattern that may hold {material}) and ``named``, what its messages call
    it: the caller's own word for it (matc bake's option --gltf, a build
    manifest's key 'gltf'), by default the library's argument,
    packages["gltf"].  Nothing below the commands spells an option."""
    kind: PackageKind
    path: str
    named: str = ""

    @property
    def said(self) -> str:
        return self.named or f'packages["{self.kind}"]'


def _said_tileable(m) -> bool:
    """A map's metadata says it tiles (a file's attribute reads back as text,
    so "1" and "true" count, "0" does not)."""
    return str(m.metadata.get(TILEABLE, "")).lower() in ("1", "true")


def tileable(texture_set) -> bool:
    """Whether every map of the set tiles: its metadata says so (the tiling
    analysis showed it), or, where the analysis could not, the seam the bake
    measured meets (matc.run.seam: no pixel and no line across the wraps
    steps more than inside).  The one place both packages' samplers come from."""
    return bool(texture_set.maps) and all(_said_tileable(m) or (m.seam is not None and m.seam.meets)
                                          for m in texture_set.maps)


def seam_note(texture_set) -> Optional[str]:
    """What the measured seams decided for the set's packages (None where
    nothing was measured): the note that --tileable's bake prints (N722)."""
    measured = [m for m in texture_set.maps if not _said_tileable(m) and m.seam is not None]
    if not measured:
        return None
    seams = "; ".join(f"{m.map}: {m.seam.text()}" for m in measured)
    if tileable(texture_set):
        return (f"the tiling analysis could not show that {texture_set.material}'s maps tile (W720), but their "
                f"seams measure no larger than the steps inside them ({seams}): the packages repeat them")
    return (f"{texture_set.material}'s maps do not tile: their seams measure larger than the steps inside them "
            f"({seams}): the packages clamp them to the edge")


def height_span(metadata: Mapping):
    """(low, high) that a normalised height map's [0, 1] stands for; None for absolute heights."""
    if metadata.get(HEIGHT_RANGE) != "normalized":
        return None
    return float(metadata[HEIGHT_MIN]), float(metadata[HEIGHT_MAX])


def needed_maps(kind: str, displaced: bool, lobes=()) -> tuple:
    """The maps a ``kind`` package of a material is made of (``displaced``:
    the material has a displacement output; ``lobes``: those its colour has)."""
    lobed = [m for lobe in ("specular", "transmission") if lobe in lobes for m in WHERE_LOBES[kind][lobe]]
    return tuple(dict.fromkeys([*(lobed or ALWAYS), *(WHERE_DISPLACED[kind] if displaced else ())]))


def with_package_maps(maps, kinds, displaced: bool, lobes=()) -> tuple:
    """``maps`` (asked for) and, after them, those the packages of ``kinds``
    ("gltf", "mtlx") are made of that were not asked for."""
    wanted = list(maps)
    for kind in kinds:
        wanted += [m for m in needed_maps(kind, displaced, lobes) if m not in wanted]
    return tuple(wanted)


def base_colour(texture_set):
    """The map a package's base colour is: base_color where the set has it, else the albedo."""
    return next((m for m in (texture_set.get(n) for n in BASE_COLOURS) if m is not None), None)


def constant(m, default=None):
    """The one value of every pixel of map ``m`` (a tuple), or None; ``default`` where there is no map."""
    return default if m is None else m.constant


def usage(message: str) -> MatcError:
    return MatcError([diag("E901", message)])


def file_kind(package: Package) -> str:
    """"gltf", "glb" or "mtlx": what ``package``'s file is; E901 for a suffix its kind has not."""
    kind = package.kind
    suffix = Path(package.path).suffix.lower()
    if suffix not in SUFFIXES[kind]:
        raise usage(f"{package.said} {display_path(package.path)}: the package must end in "
                    f"{' or '.join(SUFFIXES[kind])}")
    return "glb" if suffix == ".glb" else kind


def map_problems(package: Package, maps: Mapping[str, str], metadata: Mapping[str, Mapping] = {}) -> None:
    """Refuse (E901) a set of ``maps`` (map name -> its file; ``metadata``: map
    name -> what its file records) that ``package`` cannot be made of: no
    base colour, an image glTF cannot hold, a DirectX normal map (glTF and
    MaterialX's normalmap both read +Y)."""
    kind, said = package.kind, package.said
    if not any(m in maps for m in BASE_COLOURS):
        raise usage(f"{said}: the package's base colour is the base_color or the albedo map, and the bake "
                    "writes neither")
    if kind == "gltf":
        for name, written in maps.items():
            if Path(written).suffix.lower() not in GLTF_IMAGE_SUFFIXES:
                raise usage(f"{said}: glTF 2.0 images are PNG or JPEG, or KTX2 through KHR_texture_basisu; the "
                            f"{name} map is {display_path(written)} (bake it to .png or .ktx2)")
    else:
        for name, written in maps.items():
            if Path(written).suffix.lower() == KTX2_SUFFIX:
                raise usage(f"{said}: MaterialX renderers read images through OpenImageIO and the like, which do "
                            f"not read KTX2; the {name} map is {display_path(written)} (bake it to .png or .exr)")
    convention = str(metadata.get("normal", {}).get(NORMAL_CONVENTION, "opengl"))
    if convention.lower() != "opengl":
        raise usage(f"{said}: the package reads OpenGL (+Y) normal maps, and the normal map is {convention} "
                    "(bake it with the opengl convention)")


def package_problems(package: Package, maps: Mapping[str, str], metadata: Mapping[str, Mapping] = {},
                     inputs=()) -> None:
    """Refuse (MatcError) ``package`` made of ``maps`` before anything
    is written: a wrong suffix (E901), a path that is an input or one of the
    maps (E900, atomic.guard_outputs: links followed, so before any of them
    exists), a directory that is missing or not writable (E900), then what
    :func:`map_problems` refuses."""
    from matc.system.atomic import guard_outputs, write_error
    path = package.path
    kind = file_kind(package)
    guard_outputs([*maps.values(), path], inputs)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise write_error(path, "its directory does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise write_error(path, "its directory is not writable")
    if kind != "glb":
        for written in maps.values():
            relative_reference(written, path)
    map_problems(package, maps, metadata)


def relative_reference(target: str, package: str) -> str:
    """``target``'s path relative to the directory of ``package``, with forward
    slashes (what glTF URIs and MaterialX file names hold); E901 where there
    is none (another drive)."""
    try:
        rel = os.path.relpath(os.path.abspath(target), os.path.dirname(os.path.abspath(package)))
    except ValueError:
        raise usage(f"{display_path(target)} has no path relative to {display_path(package)} "
                    "(another drive); put the package beside its maps") from None
    if any(unsafe(c) for c in rel):
        raise usage(f"{display_path(target)}: a package cannot refer to a file name with control characters "
                    "or bytes that are not UTF-8; rename the map")
    return Path(rel).as_posix()


def uri_reference(target: str, package: str) -> str:
    """A relative URI reference (RFC 3986) to ``target`` from ``package``."""
    return urllib.parse.quote(relative_reference(target, package), safe="/")


def set_problems(package: Package, texture_set) -> None:
    """map_problems of the maps that were written."""
    map_problems(package, {m.map: m.path for m in texture_set.maps}, {m.map: m.metadata for m in texture_set.maps})


def check_packages(packages, maps: Mapping[str, str], metadata: Mapping[str, Mapping] = {}, inputs=()) -> None:
    """package_problems for each :class:`Package` of ``packages``, after
    atomic.guard_outputs of them all with the maps (two packages that are
    one file, a package over a map or an input).  A caller with several
    sets guards every set's outputs at once first (matc.run.set_run)."""
    from matc.system.atomic import guard_outputs
    for package in packages:
        file_kind(package)
    guard_outputs([*maps.values(), *(p.path for p in packages)], inputs)
    for package in packages:
        package_problems(package, maps, metadata, inputs)
