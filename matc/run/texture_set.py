"""A texture set: the maps one bake run writes for one material, described the
way engines and packagers (glTF, MaterialX) need to know them.

``role`` decides the encoding: "color" maps (lit colour, albedo, emission) are
sRGB-encoded in 8- and 16-bit files and linear in EXR; "data" maps (normal,
height, masks) are linear everywhere and never sRGB-decoded by an engine.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Optional


@dataclass(frozen=True)
class WrittenMap:
    """One map file a bake wrote."""
    material: str
    map: str                        # "albedo", "normal", "height", "color", or an output label
    path: str                       # the file written, as the user named it
    role: str                       # "color" or "data"
    width: int
    height: int
    channels: tuple                 # ("R", "G", "B") or ("Y",)
    metadata: Mapping = field(default_factory=dict)   # what the file records (height's original range...)
    #: matc.run.seam.Seam of the pixels, measured where --tileable's
    #: analysis could not show that the map tiles (its metadata says false)
    seam: Optional[object] = None
    #: the value of every pixel (per channel) where they are all equal: a
    #: package writes it as a factor instead of the texture
    constant: Optional[tuple] = None


@dataclass(frozen=True)
class TextureSet:
    """Every map written for one material, in the order they were asked for."""
    material: str
    maps: tuple = ()                # WrittenMap, ...

    def get(self, name: str) -> Optional[WrittenMap]:
        return next((m for m in self.maps if m.map == name), None)
