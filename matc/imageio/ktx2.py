"""KTX 2.0 textures supercompressed with Basis Universal, through libktx's
Python binding (PyPI ``pyktx``, the optional extra ``matc[ktx]``) where it
is importable, else through Binomial's own Basis Universal encoder under
Node.js (npm ``@loaders.gl/textures``: matc.imageio.ktx2_basis, which says
how it is found).  Where the second differs, it says so below.

A .ktx2 file is what a GPU engine uploads without decoding a PNG first: the
Basis Universal data transcodes at load time to whatever block format the
GPU has (BC7, ASTC, ETC2...).  Basis has two codecs, ETC1S (small: 0.3-1.25
bits a texel in its documentation, "lower quality") and UASTC ("comparable
to BC7", 8 bits a texel before lossless compression).  Every map matc writes
is UASTC, then Zstandard (level 10): normal maps must be (ETC1S's shared
endpoints bend normals), and for colour the difference is large on matc's
own materials (bench/bench_ktx2.py, 256 x 256 albedo maps of marble, brick,
wood and terrain: ETC1S 26-38 dB PSNR with texels off by up to 129 of 255,
UASTC 41-52 dB, up to 40) at 5-6 times ETC1S's bytes.  UASTC level 1
("faster") is as good as libktx's default level 2 on those maps (40.7
against 40.9 dB on terrain) in a fifth of the time.  Colour maps (albedo,
color, emission, any label) are sRGB-encoded (handed to libktx as vkFormat
R8G8B8_SRGB: the DFD's transfer function sRGB; the file's vkFormat is
UNDEFINED, as KTX 2.0 has it for UASTC), data maps (normal, height,
reflection) linear (UNORM); a one-channel map is R8.  UASTC encodes each 4 x 4 block on its
own, so the bytes do not depend on the number of threads (checked: the same
file with 1 and 2); the encoder uses every core.

Through node: the same codec, level and DFD (UASTC level 1, the transfer
function sRGB for colour, linear for data; vkFormat is UNDEFINED in both,
as KTX 2.0 requires of UASTC), but Zstandard at level 6 (the WebAssembly
build's, which its interface does not let a caller set; on the stdlib's
256 x 256 albedo and normal maps no larger: 2.7% smaller, all eight, than
the zstd 1.5.4 command's -10 of the same levels), one thread (about 0.14 s
of node's CPU a 256 x 256 UASTC level, 7.7 s a 2048 x 2048 one), at most
ktx2_basis.MAX_TEXELS texels a level (its 32-bit memory; E901 before
baking), and a one-channel map is stored as grey RGB (R = G = B: what a
one-channel UASTC file decodes to).
The same input gives the same bytes (checked).  On matc's maps its quality
is libktx's: bench/bench_ktx2.py at 256 x 256 gives UASTC 1 40.7-51.3 dB on
the albedo maps (terrain 40.7, as above), ETC1S 25.9-38.0.

Every file holds the whole mip chain down to 1 x 1 (a compressed texture
cannot be mip-mapped by the GPU at load time, and glTF's sampler asks for
mipmaps): each level the 2 x 2 box mean of the one above, in linear light
(the filter of matc's .tx files, matc.imageio.mip_writer), encoded to 8 bits
after.  Rows are stored as baked, top row first (KTXorientation "rd", the
orientation glTF's top-left texture origin reads).  The base level's sides
must be multiples of 4 (Basis's blocks; KHR_texture_basisu requires it), which
:func:`size_problems` says before a bake starts.  matc's attributes (what
made the file) are KTX2 key/value pairs under their own names; KTXwriter
names matc (libktx adds its own version; through node, "Basis Universal
(@loaders.gl/textures)").  Basis encodes whole levels, so a .ktx2 is held
whole while it is made: the base level at 1 byte a channel, the levels below
as floats (a third of the base's texels), and libktx's and the encoder's own
copies (through node: the levels' RGBA bytes, sent down a pipe, and node's).
"""
from __future__ import annotations

import os
from typing import Callable, Optional

import numpy as np

from matc.version import __version__
from matc.diagnostics import MatcError, diag
from matc.srgb import srgb_decode_array
from matc.system.atomic import write_error

EXTRA = "pip install 'matc[ktx]'"
UASTC_LEVEL, ZSTD_LEVEL = 1, 10         # libktx's KTX_PACK_UASTC_LEVEL_FASTER; see the module's docstring
BLOCK = 4
STRIP_TEXELS = 1 << 20                  # texels of the base decoded to floats at a time


def require_encoder(size: Optional[tuple] = None):
    """The pyktx module, or None where the encoder is Basis Universal's own
    (matc.imageio.ktx2_basis); E901 (exit 2) naming both ways to install one
    where neither is there, or where the one there cannot take a level of
    ``size`` (width, height), before anything is baked."""
    try:
        import pyktx
        return pyktx
    except (ImportError, OSError) as e:
        no_pyktx = e
    from matc.imageio import ktx2_basis
    node, why = ktx2_basis.find()
    if node is None:
        raise MatcError([diag("E901", f".ktx2 textures are written with libktx's Python binding, pyktx, which is not "
                                      f"installed or cannot load libktx ({no_pyktx}): {EXTRA} (pyktx builds against "
                                      f"an installed libktx, KTX-Software 4.3 or later); or with Basis Universal's "
                                      f"own encoder under Node.js, which cannot be run either ({why}): "
                                      f"{ktx2_basis.INSTALL}, or set {ktx2_basis.ENV} to its folder")]) from None
    if size is not None and size[0] * size[1] > ktx2_basis.MAX_TEXELS:
        raise MatcError([diag("E901", f"Basis Universal's WebAssembly encoder ({ktx2_basis.PACKAGE}) takes at most "
                                      f"{ktx2_basis.MAX_TEXELS:,} texels a level: {size[0]}x{size[1]} is more "
                                      f"(pyktx, {EXTRA}, has no such limit)")])
    return None


def size_problems(width: int, height: int) -> list:
    """Why a ``width`` x ``height`` image cannot be a .ktx2 (empty: it can)."""
    if width % BLOCK or height % BLOCK:
        return [f"a .ktx2 texture's sides are multiples of {BLOCK} (Basis Universal's blocks; KHR_texture_basisu "
                f"requires it): {width}x{height} is not (--size {width + -width % BLOCK}x{height + -height % BLOCK})"]
    return []


def halve(level: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W, C) float -> (height, width, C): 2 x 2 box means (an odd side's
    last texel takes three), as mip_writer makes a .tx's levels."""
    from matc.imageio.mip_writer import halve_columns
    cols = halve_columns(level, width)
    return halve_columns(cols.transpose(1, 0, 2), height).transpose(1, 0, 2)


def _vk_format(pyktx, channels: int, srgb: bool):
    names = {1: "R8", 2: "R8G8", 3: "R8G8B8", 4: "R8G8B8A8"}
    return getattr(pyktx.VkFormat, f"VK_FORMAT_{names[channels]}_{'SRGB' if srgb else 'UNORM'}")


class Ktx2Writer:
    """A .ktx2 written to ``tmp`` when it is closed: the base level's 8-bit
    file values are gathered as the bands come, then the levels are made,
    compressed and written (errors name ``path``).  ``encode``: linear pixels
    to the file's values (matc.imageio.files.to_file_values for ``encoding``,
    handed in by its ImageWriter so that neither module imports the other)."""

    def __init__(self, tmp: str, path: str, encoding, channels: tuple, width: int, height: int, meta: dict,
                 encode: Callable[[np.ndarray], np.ndarray]):
        self.pyktx = require_encoder((width, height))
        self.tmp, self.path, self.encoding, self.encode = tmp, path, encoding, encode
        self.width, self.height, self.meta = width, height, meta
        self.base: Optional[np.ndarray] = np.zeros((height, width, len(channels)), np.uint8)

    def write(self, y0: int, y1: int, values: np.ndarray) -> None:
        self.base[y0:y1] = values.reshape(y1 - y0, self.width, -1)

    def _first_halving(self, width: int, height: int) -> np.ndarray:
        """Level 1 in linear light, from the 8-bit base a strip of rows at a time
        (the base is never held as floats: 12 bytes a texel)."""
        ramp = np.arange(256, dtype=np.float64) / 255.0
        decode = (srgb_decode_array(ramp) if self.encoding.srgb else ramp).astype(np.float32)
        alpha = ramp.astype(np.float32)                      # a colour's alpha is linear (to_file_values)
        out = np.empty((height, width, self.base.shape[2]), np.float32)
        step = max(1, STRIP_TEXELS // (2 * self.width))      # rows of level 1 a strip
        for r0 in range(0, height, step):
            r1 = min(height, r0 + step)
            below = self.height if r1 == height else 2 * r1  # the last row of an odd side takes three
            strip = self.base[2 * r0:below]
            texels = decode[strip]
            if self.base.shape[2] == 4:
                texels[..., 3] = alpha[strip[..., 3]]
            out[r0:r1] = halve(texels, width, r1 - r0)
        return out

    def levels(self) -> list:
        """The 8-bit levels, base first, down to 1 x 1."""
        from matc.imageio.mip_writer import level_sizes
        out, linear = [self.base], None
        for w, h in level_sizes(self.width, self.height)[1:]:
            linear = self._first_halving(w, h) if linear is None else halve(linear, w, h)
            out.append(self.encode(linear))
        return out

    def _texture(self, levels: list):
        k = self.pyktx
        info = k.KtxTextureCreateInfo(gl_internal_format=None, base_width=self.width, base_height=self.height,
                                      base_depth=1, vk_format=_vk_format(k, self.base.shape[2], self.encoding.srgb),
                                      num_levels=len(levels))
        tex = k.KtxTexture2.create(info, k.KtxTextureCreateStorage.ALLOC)
        for i, level in enumerate(levels):
            tex.set_image_from_memory(i, 0, 0, np.ascontiguousarray(level).tobytes())
        kv = tex.kv_data
        kv.add_kv_pair("KTXorientation", b"rd\0")
        kv.add_kv_pair("KTXwriter", f"matc {__version__}".encode() + b"\0")     # libktx adds its own version
        for key, value in sorted(self.meta.items()):
            kv.add_kv_pair(str(key), str(value).encode("utf-8") + b"\0")
        return tex

    def close(self) -> None:
        if self.base is None:       # abandoned: the file is being discarded
            return
        try:
            self._encode_pyktx() if self.pyktx is not None else self._encode_basis()
        finally:
            self.base = None

    def _encode_pyktx(self) -> None:
        k = self.pyktx
        try:
            tex = self._texture(self.levels())
            tex.compress_basis(k.KtxBasisParams(uastc=True, thread_count=os.cpu_count() or 1,
                                                uastc_flags=UASTC_LEVEL))
            tex.deflate_zstd(ZSTD_LEVEL)
            tex.write_to_named_file(self.tmp)
        except k.KtxError as e:
            raise write_error(self.path, f"libktx: {e}") from None

    def _encode_basis(self) -> None:
        from matc.imageio import ktx2_basis
        pairs = {"KTXorientation": "rd", **{str(k): str(v) for k, v in self.meta.items()}}
        try:
            data = ktx2_basis.encode(self.levels(), self.encoding.srgb, pairs, f"matc {__version__}; "
                                     f"Basis Universal ({ktx2_basis.PACKAGE})", UASTC_LEVEL)
        except RuntimeError as e:
            raise write_error(self.path, str(e)) from None
        try:
            with open(self.tmp, "wb") as f:
                f.write(data)
        except OSError as e:
            raise write_error(self.path, e.strerror or str(e)) from None

    def abandon(self) -> None:
        self.base = None
