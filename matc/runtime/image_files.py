"""Image files a bake writes: which encoding a file gets, its attributes, and
a scanline writer.

One function decides a file's encoding, :func:`choose_encoding`, from the file
kind (its extension), the map's role ("color": sRGB-encoded in integer files,
linear in EXR; "data": linear everywhere), and what the user asked for (bits,
pixel type, compression); everything else (the ImageSpec, the pixel
conversion) follows from the :class:`Encoding` it returns.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Optional

import numpy as np

from matc import __version__
from matc.diagnostics import MatcError, diag
from matc.display import json_safe
from matc.system.atomic import write_error

ROLES = ("color", "data")


@dataclass(frozen=True)
class Encoding:
    """How one image file stores its pixels."""
    kind: str                       # "exr" or "png"
    role: str                       # "color" or "data"
    pixel_type: str                 # OpenImageIO's name: "uint8", "half", "float"
    compression: Optional[str]      # EXR: "zip"; None where the format has no choice

    @property
    def srgb(self) -> bool:
        """Whether the values are sRGB-encoded (colour in an integer file)."""
        return self.role == "color" and self.pixel_type.startswith("uint")


def file_kind(path: str) -> str:
    low = path.lower()
    if low.endswith(".exr"):
        return "exr"
    if low.endswith(".png"):
        return "png"
    raise MatcError([diag("E901", f"cannot tell the image format of '{path}': the output must end in .exr or .png")])


def choose_encoding(kind: str, role: str, *, pixel_type: Optional[str] = None) -> Encoding:
    """The encoding of a ``kind`` file holding a ``role`` map; None: the kind's default."""
    if kind == "png":
        return Encoding("png", role, "uint8", None)
    return Encoding("exr", role, pixel_type or "half", "zip")


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1); NaN -> 0."""
    with np.errstate(all="ignore"):
        x = np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0)
        x = np.clip(x, 0.0, 1.0)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def to_file_values(px: np.ndarray, encoding: Encoding) -> np.ndarray:
    """Linear pixels as the file stores them: integers clipped to [0, 1] (NaN
    as 0), sRGB-encoded for colour; floats as they are."""
    if not encoding.pixel_type.startswith("uint"):
        return np.ascontiguousarray(px, dtype=np.float32)
    with np.errstate(all="ignore"):
        if encoding.srgb:
            v = srgb_encode(px)
        else:
            v = np.clip(np.nan_to_num(px.astype(np.float64), nan=0.0), 0.0, 1.0)
        return np.floor(v * 255.0 + 0.5).astype(np.uint8)


def metadata(material, settings, context, source_sha256: Optional[str], engine: str = "") -> dict:
    """A bake's attributes: what made the file.  ``engine``: the engine that
    baked it (settings hold the one asked for, which may be auto)."""
    return {
        "Software": f"matc {__version__}",
        "matc:version": __version__,
        "matc:material": material.name,
        "matc:source_sha256": source_sha256 or "",
        "matc:settings": json_safe(json.dumps({**settings.to_json(), "context": context.to_json()}, sort_keys=True)),
        "matc:engine": engine or settings.engine,
    }


def image_spec(encoding: Encoding, channels: tuple, width: int, height: int, meta: dict):
    import OpenImageIO as oiio
    fmt = {"uint8": oiio.UINT8, "half": oiio.HALF, "float": oiio.FLOAT}[encoding.pixel_type]
    spec = oiio.ImageSpec(width, height, len(channels), fmt)
    spec.channelnames = channels
    if encoding.compression is not None:
        spec.attribute("compression", encoding.compression)
    if encoding.kind == "png":
        spec.attribute("oiio:ColorSpace", "sRGB" if encoding.srgb else "linear")
    for k, v in meta.items():
        spec.attribute(k, v)
    spec.attribute("DateTime", "")      # OpenImageIO would stamp the time: bakes are deterministic
    return spec


class ImageWriter:
    """Scanlines into ``tmp`` (the temporary file); errors name ``path``, the output."""

    def __init__(self, tmp: str, path: str, encoding: Encoding, channels: tuple, width: int, height: int,
                 meta: dict):
        import OpenImageIO as oiio
        self.encoding, self.path = encoding, path
        self.out = oiio.ImageOutput.create(tmp)
        if self.out is None or not self.out.open(tmp, image_spec(encoding, channels, width, height, meta)):
            msg = (self.out.geterror() if self.out is not None else oiio.geterror()) or "unknown error"
            raise write_error(path, msg.strip())

    def write(self, y0: int, y1: int, px: np.ndarray):
        if not self.out.write_scanlines(y0, y1, 0, to_file_values(px, self.encoding)):
            raise write_error(self.path, f"cannot write scanlines: {self.out.geterror().strip()}")

    def close(self):
        if not self.out.close():
            raise write_error(self.path, f"cannot finish the image: {self.out.geterror().strip()}")

    def abandon(self):
        """Close without checking: the file is being discarded."""
        self.out.close()
