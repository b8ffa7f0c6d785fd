"""Texture sets in each engine's convention, ``matc bake --preset``
(matc-bake(1), PRESETS): which maps the engine's material takes (its packed
mask among them), the normal map's convention, and the {map} part of each
file's name.  Bit depths are matc's defaults, which are what the importers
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

    def maps_for(self, displaced: bool) -> tuple:
        return tuple(m for m in self.maps if displaced or m not in ("normal", "height"))

    def file_part(self, name: str) -> str:
        return dict(self.files).get(name, name)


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
                     "com.unity.render-pipelines.high-definition@latest)"),
    Preset("unity-urp", ("base_color", "urp_metallic", "normal", "height"),
           (("base_color", "BaseMap"), ("urp_metallic", "MetallicMap"), ("normal", "NormalMap"),
            ("height", "HeightMap")),
           "opengl", "Unity URP: Lit Shader, Metallic Map with smoothness in its alpha (docs.unity3d.com/Packages/"
                     "com.unity.render-pipelines.universal@latest)"),
    Preset("godot", ("base_color", "orm", "normal", "height"),
           (("base_color", "albedo"), ("height", "heightmap")), "opengl",
           "Godot: Standard Material 3D and ORM Material 3D (docs.godotengine.org/en/stable/tutorials/3d/"
           "standard_material_3d.html)"),
)}


def preset(name: str) -> Preset:
    """The preset ``name``; E901 for another."""
    try:
        return PRESETS[name]
    except KeyError:
        raise MatcError([diag("E901", f"no preset '{name}' (presets: {', '.join(PRESETS)})")]) from None
