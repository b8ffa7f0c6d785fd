"""Texture sets in each engine's convention, ``matc bake --preset``
(matc-bake(1), PRESETS): which maps the engine's material takes (its packed
mask among them), the normal map's convention, the {map} part of each
file's name, and whether the base map takes opacity in its alpha (Unity's
Lit base map and Godot's albedo do, where the material transmits).  Bit depths are matc's defaults, which are what the importers
take: 8-bit PNG for colour, normal and packed maps (linear for data), a
16-bit height."""
from __future__ import annotations

from dataclasses import dataclass

from matc.diagnostics import MatcError, diag


@dataclass(frozen=True)
class Preset:
    """One engine's texture set."""
    name: str
    maps: tuple                 # the maps, in order (normal and height only where the material displaces)
    files: tuple                # (map, the {map} part of its file name), ...
    normal_convention: str      # "opengl" (+Y) or "directx" (-Y)
    documentation: str          # the engine's page on what its material takes
    opacity_in_alpha: bool = False  # the engine's base map takes opacity in its alpha

    def maps_for(self, displaced: bool, transmits: bool = False) -> tuple:
        """The maps of a material that displaces or not, transmits or not: a base
        colour with opacity in its alpha where the engine reads it there and
        something is transmitted (an opaque material's base map stays RGB)."""
        alpha = self.opacity_in_alpha and transmits
        return tuple("base_color_opacity" if m == "base_color" and alpha else m
                     for m in self.maps if displaced or m not in ("normal", "height"))

    def file_part(self, name: str) -> str:
        files = dict(self.files)
        if name == "base_color_opacity":    # the base map, whichever it is
            name = "base_color"
        return files.get(name, name)


PRESETS = {p.name: p for p in (
    Preset("gltf", ("base_color", "orm", "normal"),
           (), "opengl",
           "glTF 2.0 specification, 3.9 Materials (registry.khronos.org/glTF/specs/2.0/glTF-2.0.html)"),
    Preset("unreal", ("base_color", "orm", "normal", "height"),
           (("base_color", "BC"), ("orm", "ORM"), ("normal", "N"), ("height", "H")), "directx",
           "Unreal Engine: Physically Based Materials; Texture Format Support and Settings "
           "(dev.epicgames.com/documentation)"),
    Preset("unity-hdrp", ("base_color", "hdrp_mask", "normal", "height"),
           (("base_color", "BaseMap"), ("hdrp_mask", "MaskMap"), ("normal", "Normal"), ("height", "Height")),
           "opengl", "Unity HDRP: Lit Shader; Mask and Detail maps (docs.unity3d.com/Packages/"
                     "com.unity.render-pipelines.high-definition@latest)", opacity_in_alpha=True),
    Preset("unity-urp", ("base_color", "urp_metallic", "normal", "height"),
           (("base_color", "BaseMap"), ("urp_metallic", "MetallicMap"), ("normal", "NormalMap"),
            ("height", "HeightMap")),
           "opengl", "Unity URP: Lit Shader, Metallic Map with smoothness in its alpha (docs.unity3d.com/Packages/"
                     "com.unity.render-pipelines.universal@latest)", opacity_in_alpha=True),
    Preset("godot", ("base_color", "orm", "normal", "height"),
           (("base_color", "albedo"), ("height", "heightmap")), "opengl",
           "Godot: Standard Material 3D and ORM Material 3D (docs.godotengine.org/en/stable/tutorials/3d/"
           "standard_material_3d.html)", opacity_in_alpha=True),
)}


def preset(name: str) -> Preset:
    """The preset ``name``; E901 for another."""
    try:
        return PRESETS[name]
    except KeyError:
        raise MatcError([diag("E901", f"no preset '{name}' (presets: {', '.join(PRESETS)})")]) from None
