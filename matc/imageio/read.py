"""Images read for a bake: bitmaps and image environments, decoded to linear
float32 with OpenImageIO, bounded in texels before their pixels are read, and
cached by path and mtime.  The evaluator, the value-range pass and the run
layer all read images through here (so it sits below all three)."""
from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from typing import Optional

import numpy as np

from matc.diagnostics import MatcError, diag
from matc.display import display
from matc.imageio.envmap import irradiance_coefficients
from matc.limits import MAX_BITMAP_TEXELS, MAX_ENVIRONMENT_TEXELS
from matc.srgb import srgb_decode_array

@dataclass(frozen=True)
class Image:
    """A decoded image: ``pixels`` (H, W, C) float32, linear (8/16-bit sRGB images
    are decoded with the sRGB curve, alpha excepted), row 0 at the top."""
    path: str
    pixels: np.ndarray
    channels: tuple

    @property
    def width(self) -> int:
        return self.pixels.shape[1]

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    def channel(self, layer: str) -> Optional[int]:
        """Which channel a bitmap layer name reads: an exact channel name (R, G,
        B, A, Y, ...), or the Verse names color_r/g/b/a (a one-channel image
        serves all three colours)."""
        names = [c.upper() for c in self.channels]
        if layer.upper() in names:
            return names.index(layer.upper())
        conv = {"color_r": "R", "color_g": "G", "color_b": "B", "color_a": "A", "alpha": "A"}.get(layer)
        if conv is None:
            return None
        if conv in names:
            return names.index(conv)
        if conv in "RGB" and len(names) in (1, 2):   # grey or grey + alpha
            return 0
        return None


def srgb_to_linear(c):
    """The sRGB decoding curve, in float64 rounded once to float32 (numpy's
    float32 power differs in the last bit between CPUs)."""
    return srgb_decode_array(np.asarray(c, dtype=np.float32).astype(np.float64)).astype(np.float32)


_IMAGES: dict = {}


def load_environment(path: str) -> Image:
    """An image environment (load_image): at most MAX_ENVIRONMENT_TEXELS, E703 above."""
    return load_image(path, max_texels=MAX_ENVIRONMENT_TEXELS, what="environment")


def load_image(path: str, *, max_texels: Optional[int] = None, what: str = "bitmap") -> Image:
    """Read an image with OpenImageIO (any format it reads); cached by path and
    mtime.  One of more than ``max_texels`` texels (default MAX_BITMAP_TEXELS,
    looked up at the call: every bitmap, from --bitmap, a scene file or a
    material's bitmaps/ folder, comes through here) is E703 once its header
    is read, before its pixels are (they are held whole as float32)."""
    max_texels = MAX_BITMAP_TEXELS if max_texels is None else max_texels
    from matc.display import display_path
    shown = display_path(path)      # a scene file may name anything, control characters included
    try:
        st = os.stat(path)
    except (OSError, ValueError) as e:       # ValueError: a NUL in the name
        reason = "its name holds a NUL character" if isinstance(e, ValueError) else (e.strerror or str(e))
        raise MatcError([diag("E703", f"cannot read image {shown}: {reason}")])
    if not stat.S_ISREG(st.st_mode):      # a FIFO or a device would block or never end
        raise MatcError([diag("E703", f"cannot read image {shown}: it is not a regular file")])
    key = (os.path.abspath(path), st.st_mtime_ns, st.st_size)
    got = _IMAGES.get(key)
    if got is not None:
        _check_texels(shown, got.pixels.shape[1], got.pixels.shape[0], max_texels, what)
        return got
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = oiio.geterror() or "not an image OpenImageIO can read"
        raise MatcError([diag("E703", f"cannot read image {shown}: {display(msg.strip())}")])
    try:
        spec = inp.spec()
        _check_texels(shown, spec.width, spec.height, max_texels, what)
        px = _read_pixels(inp, spec)
    finally:
        inp.close()
    if px is None:
        raise MatcError([diag("E703", f"cannot decode image {path}")])
    names = tuple(spec.channelnames) or tuple(str(i) for i in range(spec.nchannels))
    cs = (spec.get_string_attribute("oiio:ColorSpace") or "").lower()
    integer = str(spec.format) in ("uint8", "uint16", "int8", "int16")
    if integer and "srgb" in cs:
        if not px.flags.writeable:
            px = px.copy()
        for c, name in enumerate(names):
            if name.upper() != "A":
                px[..., c] = srgb_to_linear(px[..., c])
    img = Image(path, px, names)
    if len(_IMAGES) > 16:
        _IMAGES.clear()
    _IMAGES[key] = img
    return img


def _read_pixels(inp, spec) -> Optional[np.ndarray]:
    """The image's pixels as (height, width, channels) float32, or None.  A
    scanline image is read in bands of rows into the one array (read_image
    would hold the image twice: its own buffer, then numpy's copy)."""
    if spec.tile_width or spec.depth > 1 or spec.height * spec.width <= (1 << 20):
        px = inp.read_image(0, 0, 0, spec.nchannels, "float")
        return None if px is None else np.asarray(px, dtype=np.float32).reshape(spec.height, spec.width,
                                                                                 spec.nchannels)
    px = np.empty((spec.height, spec.width, spec.nchannels), dtype=np.float32)
    step = max(1, (1 << 20) // spec.width)
    for y0 in range(spec.y, spec.y + spec.height, step):
        y1 = min(spec.y + spec.height, y0 + step)
        band = inp.read_scanlines(0, 0, y0, y1, 0, 0, spec.nchannels, "float")
        if band is None:
            return None
        px[y0 - spec.y:y1 - spec.y] = np.asarray(band, dtype=np.float32).reshape(y1 - y0, spec.width, -1)
    return px


def _check_texels(shown: str, width: int, height: int, max_texels: int, what: str) -> None:
    if width * height > max_texels:
        square = math.isqrt(max_texels)
        # an environment is 2:1 (latitude-longitude), a bitmap as likely square
        side = f"{square}x{square}" if square * square == max_texels else \
            f"{2 * math.isqrt(max_texels // 2)}x{math.isqrt(max_texels // 2)}"
        raise MatcError([diag("E703", f"{what} {shown} is {width}x{height}, {width * height} texels: at most "
                                      f"{max_texels} ({side}), as it is held in memory as float; "
                                      f"scale it down")])


_IRRADIANCE: dict = {}      # id(image) -> (image, its coefficients)


def image_irradiance(img: Image) -> tuple:
    """envmap.irradiance_coefficients of ``img``, computed once per image."""
    got = _IRRADIANCE.get(id(img))
    if got is None or got[0] is not img:
        if len(_IRRADIANCE) > 16:
            _IRRADIANCE.clear()
        got = _IRRADIANCE[id(img)] = (img, irradiance_coefficients(img.pixels))
    return got[1]
