"""Image files a bake writes: which encoding a file gets, its attributes, and
a scanline writer.

One function decides a file's encoding, :func:`choose_encoding`, from the file
kind (its extension), the map's role ("color": sRGB-encoded in integer files,
linear in EXR; "data": linear everywhere), and what the user asked for (bits,
pixel type, compression); everything else (the ImageSpec, the pixel
conversion) follows from the :class:`Encoding` it returns.
"""
from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Optional

import numpy as np

from matc.version import __version__
from matc.diagnostics import MatcError, diag
from matc.imageio.discard import discard_output
from matc.display import json_safe
from matc.srgb import srgb_encode
from matc.system.atomic import write_error

ROLES = ("color", "data")

#: The role of each map a set can hold: colour maps are sRGB-encoded in
#: integer files, data maps linear everywhere.  Any other output label is a
#: colour.  (Here, below the engines and the run layer, because both ask it.)
MAP_ROLES = {"color": "color", "albedo": "color", "reflection": "data", "height": "data", "normal": "data",
             "displacement": "data", "base_color": "color", "specular": "color", "metallic": "data",
             "roughness": "data", "transmission": "data", "ior": "data", "opacity": "data", "orm": "data",
             "hdrp_mask": "data", "urp_metallic": "data", "base_color_opacity": "color"}


def map_role(name: str) -> str:
    return MAP_ROLES.get(name, "color")

#: extension -> file kind; ".tx" is OpenImageIO's tiled, mip-mapped TIFF texture; ".ktx2" a KTX 2.0
#: texture in Basis Universal, written through libktx (the optional extra matc[ktx]) or Basis Universal's own
#: encoder under Node.js (matc.imageio.ktx2, ktx2_basis).
KINDS = {".exr": "exr", ".png": "png", ".tif": "tiff", ".tiff": "tiff", ".tx": "tx", ".ktx2": "ktx2"}

#: What each kind may hold: bit depths of integer pixels, float pixel types,
#: compressions (the first is the default), and the default pixel type.
BITS = {"png": (8, 16), "tiff": (8, 16), "exr": (), "tx": (), "ktx2": (8,)}
PIXEL_TYPES = {"png": (), "tiff": ("float",), "exr": ("half", "float"), "tx": ("half", "float"), "ktx2": ()}
COMPRESSIONS = {"png": (), "tiff": ("zip", "none"), "exr": ("zip", "piz", "dwaa", "none"), "tx": ("zip", "none"),
                "ktx2": ()}             # always UASTC, then Zstandard (matc.imageio.ktx2 says why)
DEFAULT_PIXEL_TYPE = {"png": "uint8", "tiff": "uint16", "exr": "half", "tx": "half", "ktx2": "uint8"}
MIPMAPPED = ("exr", "tx")           # kinds written tiled and mip-mapped (mip_writer); .tx always is

#: Rec.709 / sRGB primaries and the D65 white point, as EXR's chromaticities
#: (red x, y, green x, y, blue x, y, white x, y).
REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)

#: oiio:ColorSpace names OpenImageIO's built-in config resolves (and writes as
#: the PNG sRGB chunk, or gAMA 1.0 for linear).  PNG cannot say "raw data": OIIO
#: reads a PNG with neither chunk as sRGB, so a PNG data map says linear.
SRGB, LINEAR, RAW = "srgb_rec709_scene", "lin_rec709_scene", "Raw"

#: How a PNG is compressed (OpenImageIO's png:filter and png:compressionLevel hints, which the file does
#: not record): every row filtered by the row above (PNG's Up), not libpng's trial of all five filters per
#: row, then zlib's level 4, not 6.  On the stdlib's maps (albedo, normal, 16-bit height and ORM of marble,
#: gold, brick, wood, terrain and car paint at 1024², CPU seconds to encode, best of two) libpng's choice at
#: level 6 took 1.99 s for 7.38 MB; Up at 6 1.41 s, 6.98 MB (Sub 1.33 s, 7.54 MB); Up at 5 0.86 s, 7.16 MB;
#: Up at 4 0.62 s, 7.36 MB; at 3 0.63 s, 7.84 MB; at 1 0.38 s, 8.53 MB.  Level 4 is the quickest that keeps
#: the files the size they were.  A set encodes one PNG per map, so this is most of what it costs beyond
#: its one evaluation.
PNG_FILTER_UP = 32
PNG_ZLIB_LEVEL = 4


@dataclass(frozen=True)
class Encoding:
    """How one image file stores its pixels."""
    kind: str                       # "exr", "png", "tiff", "tx" or "ktx2" (KINDS)
    role: str                       # "color" or "data" (ROLES)
    pixel_type: str                 # OpenImageIO's name: "uint8", "uint16", "half", "float"
    compression: Optional[str]      # None where the format has no choice (PNG)
    mipmap: bool = False            # tiled and mip-mapped (matc.imageio.mip_writer)

    @property
    def integer(self) -> bool:
        return self.pixel_type.startswith("uint")

    @property
    def srgb(self) -> bool:
        """Whether the values are sRGB-encoded: a colour map in an integer file."""
        return self.role == "color" and self.integer

    @property
    def color_space(self) -> str:
        """The file's oiio:ColorSpace."""
        if self.srgb:
            return SRGB
        return RAW if self.role == "data" and self.kind != "png" else LINEAR


def file_kind(path: str) -> str:
    low = path.lower()
    for ext, kind in KINDS.items():
        if low.endswith(ext):
            return kind
    *most, last = KINDS
    raise MatcError([diag("E901", f"cannot tell the image format of '{path}': the output must end in "
                                  f"{', '.join(most)} or {last}")])


def pixel_type_for(path: str, pixel_type: Optional[str]) -> Optional[str]:
    """``pixel_type`` where ``path``'s kind has pixel types, else None: a build
    manifest's one format key applies to its EXR targets, not its PNG ones."""
    kind = next((k for ext, k in KINDS.items() if path.lower().endswith(ext)), None)
    return pixel_type if kind is not None and pixel_type in PIXEL_TYPES[kind] else None


def _choice(what: str, value, allowed: tuple, kind: str) -> list:
    if value is None or value in allowed:
        return []
    if not allowed:
        return [f"{what} {value} does not apply to .{kind} files"]
    return [f"{what} {value} is not one a .{kind} file takes ({', '.join(map(str, allowed))})"]


def choose_encoding(kind: str, role: str, *, bits: Optional[int] = None, pixel_type: Optional[str] = None,
                    compression: Optional[str] = None, mipmap: bool = False,
                    size: Optional[tuple] = None) -> Encoding:
    """The encoding of a ``kind`` file holding a ``role`` map, from what was
    asked (None: the kind's default).  A request the kind cannot honour, or
    two that contradict each other, is E901 (a usage error), never ignored;
    so is a .ktx2 of a (width, height) ``size`` Basis cannot hold, or without
    an encoder (pyktx or Basis Universal's own: the one place both are asked,
    for every bake, before any pixel)."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, not {role!r}")
    bad = _choice("--bits", bits, BITS[kind], kind) + _choice("--pixel-type", pixel_type, PIXEL_TYPES[kind], kind)
    bad += _choice("--compression", compression, COMPRESSIONS[kind], kind)
    if bits is not None and pixel_type is not None and not bad:
        bad.append(f"--bits {bits} and --pixel-type {pixel_type} contradict each other (one is an integer, "
                   "the other a float pixel)")
    if mipmap and kind not in MIPMAPPED and kind != "ktx2":       # a .ktx2 always holds its mip chain
        bad.append(f"--mipmap does not apply to .{kind} files (it writes .exr or .tx)")
    if kind == "ktx2":
        from matc.imageio.ktx2 import require_encoder, size_problems
        bad += size_problems(*size) if size is not None else []
        if not bad:
            require_encoder(size)
    if bad:
        raise MatcError([diag("E901", m) for m in bad])
    chosen = pixel_type or (f"uint{bits}" if bits else DEFAULT_PIXEL_TYPE[kind])
    comp = compression or (COMPRESSIONS[kind][0] if COMPRESSIONS[kind] else None)
    return Encoding(kind, role, chosen, comp, kind in MIPMAPPED and (mipmap or kind == "tx"))


def to_file_values(px: np.ndarray, encoding: Encoding) -> np.ndarray:
    """Linear pixels as the file stores them: integers clipped to [0, 1] (NaN
    as 0), sRGB-encoded for colour; floats as they are.  float32 colour to
    8 bits goes by table (:func:`_bytes_of_float32`), the same bytes: 0.04
    CPU s a 2048² RGB map, not 0.31 (numpy's power); linear data in float64
    arithmetic of fewer passes (:func:`_linear_values`), quicker than by table."""
    if not encoding.integer:
        with np.errstate(over="ignore"):        # a float64 value past float32's range is inf in the file
            return np.ascontiguousarray(px, dtype=np.float32)
    if encoding.srgb and encoding.pixel_type == "uint8" and px.dtype == np.float32 and \
            None not in (_byte_tables(True), _byte_tables(False)):
        values = _bytes_of_float32(px, encoding.srgb)
        if encoding.srgb and px.shape[-1] == 4:     # alpha linear, as below
            values[..., 3] = _bytes_of_float32(px[..., 3], False)
        return values
    if not encoding.srgb and px.dtype in (np.float32, np.float64):
        return _linear_values(px, encoding)
    return _file_values(px, encoding)


def _linear_values(px: np.ndarray, encoding: Encoding) -> np.ndarray:
    """_file_values of linear data in fewer passes, the same values: fmax and fmin clip in the
    pixels' own type and take NaN to 0 (nan_to_num's 0, then clip's; inf and -inf are clip's 1 and
    0 as nan_to_num's largest floats were), exactly, so the float64 product and sum are
    _file_values's; a sum at least 0.5 truncates as floor does.  0.018 CPU s a 2048² RGB map to 8
    or 16 bits, not 0.036 (a set's normal, roughness, metallic, ORM and 16-bit height: 9 planes)."""
    top = 255.0 if encoding.pixel_type == "uint8" else 65535.0
    zero, one = px.dtype.type(0), px.dtype.type(1)
    v = np.multiply(np.fmin(np.fmax(px, zero), one), top, dtype=np.float64)
    v += 0.5
    return v.astype(np.dtype(encoding.pixel_type))


def _file_values(px: np.ndarray, encoding: Encoding) -> np.ndarray:
    """to_file_values in float64 arithmetic, for any pixels: the definition the tables follow."""
    top = 255.0 if encoding.pixel_type == "uint8" else 65535.0
    with np.errstate(all="ignore"):
        if encoding.srgb:
            v = srgb_encode(px)
            if px.shape[-1] == 4:   # a colour's alpha (opacity) is linear: PNG's and every importer's
                v[..., 3] = np.clip(np.nan_to_num(px[..., 3].astype(np.float64), nan=0.0), 0.0, 1.0)
        else:
            v = np.clip(np.nan_to_num(px.astype(np.float64), nan=0.0), 0.0, 1.0)
        return np.floor(v * top + 0.5).astype(np.dtype(encoding.pixel_type))


def _bytes_of_float32(px: np.ndarray, srgb: bool) -> np.ndarray:
    """_file_values's 8-bit values of float32 pixels, from tables of the
    float32 bit patterns' top 16 bits (a sign, an exponent, 7 bits of
    mantissa): each such bucket holds at most one level's first value, so a
    pixel's level is the bucket's below it or the next at and above it.  A
    few passes over a band, and no power."""
    low, high, cut = _byte_tables(srgb)
    x = np.ascontiguousarray(px)
    b = np.right_shift(x.view(np.uint32), 16)
    return np.where(x >= cut.take(b), high.take(b), low.take(b))


@functools.cache
def _byte_tables(srgb: bool) -> Optional[tuple]:
    """(low, high, cut) per bucket of 65536: the level of the bucket's first
    value, the level at and above ``cut`` (inf where the bucket holds no
    level's first value), from _file_values itself: each level's first float32
    in [0, 1] found by bisection over the bit patterns, in which order
    non-negative floats sort.  Negative values and NaN are 0, 1 and above
    and inf 255; inf shares its bucket with NaNs, so its level is its cut's."""
    enc = Encoding("png", "color" if srgb else "data", "uint8", None)

    def level(bits):
        x = np.asarray(bits, dtype=np.uint32).view(np.float32).astype(np.float64)
        return _file_values(np.repeat(x[:, None], 3, axis=1), enc)[:, 0].astype(np.int64)
    ks = np.arange(1, 256)
    lo, hi = np.zeros(255, np.int64), np.full(255, 0x3F800000, np.int64)
    while (lo < hi).any():
        mid = (lo + hi) // 2
        ok = level(mid) >= ks
        lo, hi = np.where(ok, lo, mid + 1), np.where(ok, mid, hi)
    first = np.append(hi, 1 << 40)                     # bits of each level's first value, 1 to 255; then none
    start = np.arange(1 << 16, dtype=np.int64) << 16
    unit = start < 0x3F800000
    lev = np.searchsorted(hi, start[unit], side="right")
    if not np.array_equal(lev, level(start[unit])) or (first[np.minimum(lev + 1, 255)] <= start[unit] + 0xFFFF).any():
        return None         # two levels begin in one bucket, or the levels do not grow with the value
    low = np.where(start < 0x7F800000, 255, 0).astype(np.uint8)
    low[unit] = lev
    high = low.copy()
    high[unit] = np.minimum(lev + 1, 255)
    cut = np.full(1 << 16, np.inf, dtype=np.float32)
    inside = first[lev] <= start[unit] + 0xFFFF
    cut[np.flatnonzero(unit)[inside]] = first[lev][inside].astype(np.uint32).view(np.float32)
    low[0x7F80], high[0x7F80] = 0, 255                  # inf (its first value, at its cut of inf) and NaNs
    return low, high, cut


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
        **({"matc:samples_auto": json.dumps(settings.sampling.to_json(), sort_keys=True)}
           if getattr(settings, "sampling", None) is not None else {}),
    }


def image_spec(encoding: Encoding, channels: tuple, width: int, height: int, meta: dict):
    """The ImageSpec of a file: pixels, compression, colour space, ``meta``."""
    import OpenImageIO as oiio
    spec = oiio.ImageSpec(width, height, len(channels), encoding.pixel_type)
    spec.channelnames = channels
    spec.attribute("oiio:ColorSpace", encoding.color_space)
    spec.attribute("matc:role", encoding.role)
    if "A" in channels:     # a packed map's A is data (smoothness), not coverage to premultiply by
        spec.attribute("oiio:UnassociatedAlpha", 1)
    if encoding.compression is not None:
        spec.attribute("compression", encoding.compression)
    if encoding.kind == "png":
        spec.attribute("png:filter", PNG_FILTER_UP)
        spec.attribute("png:compressionLevel", PNG_ZLIB_LEVEL)
    if encoding.kind == "exr":
        spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), REC709_CHROMATICITIES)
    for k, v in meta.items():
        spec.attribute(k, v)
    if encoding.kind in ("tiff", "tx"):
        # TIFF keeps no attributes of its own names (nor a linear colour space):
        # they go into its ImageDescription, as JSON.
        said = {"oiio:ColorSpace": encoding.color_space, "matc:role": encoding.role, **meta}
        spec.attribute("ImageDescription", json.dumps(said, sort_keys=True))
    spec.attribute("DateTime", "")      # OpenImageIO would stamp the time: bakes are deterministic
    return spec


class ImageWriter:
    """Scanlines into ``tmp`` (the temporary file); errors name ``path``, the
    output.  A mip-mapped file is written in bands too, its lower levels made
    as the bands come (matc.imageio.mip_writer)."""

    def __init__(self, tmp: str, path: str, encoding: Encoding, channels: tuple, width: int, height: int,
                 meta: dict):
        import OpenImageIO as oiio
        self.encoding, self.path, self.tmp = encoding, path, tmp
        # a .tx / --mipmap file and a .ktx2 are written by writers of their own, with the same calls
        self.own_writer = encoding.mipmap or encoding.kind == "ktx2"
        if encoding.kind == "ktx2":
            from matc.imageio.ktx2 import Ktx2Writer
            self.out = Ktx2Writer(tmp, path, encoding, channels, width, height, meta,
                                  lambda px: to_file_values(px, encoding))
            return
        self.spec = image_spec(encoding, channels, width, height, meta)
        if encoding.mipmap:
            from matc.imageio.mip_writer import MipWriter
            self.out = MipWriter(tmp, path, self.spec, encoding.kind, encoding.pixel_type)
            return
        self.out = oiio.ImageOutput.create(tmp)
        try:
            opened = self.out is not None and self.out.open(tmp, self.spec)
        except BaseException:           # a signal while it opened: nothing holds the writer to abandon it
            if self.out is not None:
                discard_output(self.out)
            raise
        if not opened:
            msg = (self.out.geterror() if self.out is not None else oiio.geterror()) or "unknown error"
            raise write_error(path, msg.strip())

    def write(self, y0: int, y1: int, px: np.ndarray):
        self.write_values(y0, y1, to_file_values(px, self.encoding))

    def write_values(self, y0: int, y1: int, values: np.ndarray):
        """Rows of values as the file stores them (:func:`to_file_values`'s)."""
        if self.own_writer:
            self.out.write(y0, y1, values)
        elif not self.out.write_scanlines(y0, y1, 0, values):
            raise write_error(self.path, f"cannot write scanlines: {self.out.geterror().strip()}")

    def close(self):
        if self.own_writer:
            self.out.close()
        elif not self.out.close():
            raise write_error(self.path, f"cannot finish the image: {self.out.geterror().strip()}")

    def abandon(self):
        """Close without checking: the file is being discarded."""
        self.out.abandon() if self.own_writer else discard_output(self.out)


class BehindWriter:
    """ImageWriters fed from one thread of their own: bands are handed over in order
    and written while the engine computes the next ones (the GL engine's
    dispatch blocks the calling thread, so writing there would leave the
    write's CPU time serial; OpenImageIO releases the GIL while it encodes).
    A texture set's files share the one thread, each band's maps written in
    turn: a thread a file (six for a PNG set of albedo, normal, height,
    roughness, metallic and ORM) spent their time passing the GIL between them
    (bench_pbr's set at 2048², CPU s, best of 6 on a loaded two-core host:
    1.98 with six threads, 1.74 with one, wall 2.40 and 1.76 s); a set's height, encoded once its range is known, has a
    thread of its own beside it (matc.run.set_baker).  At most ``depth`` bands wait, so memory stays bounded.  A
    writer's error is raised on the calling thread, at the next band or at finish."""

    def __init__(self, *writers: ImageWriter, depth: int = 2, converted: bool = False):
        import queue
        import threading
        self.writers = writers
        self.converted = converted      # bands handed over as the files' values (ImageWriter.write_values)
        self.waiting = queue.Queue(maxsize=depth)
        self.error: Optional[BaseException] = None
        self.dropping = False           # abandoned: take bands off the queue, write none
        self.thread = threading.Thread(target=self._drain, name="matc-write", daemon=True)
        self.thread.start()

    #: How often a waiting writer thread looks whether it was abandoned (seconds).
    POLL = 0.25

    def _drain(self):
        import queue
        while True:
            try:
                # a timeout, not a bare get: a signal's exception raised in the calling thread
                # inside Queue.put can leave this thread unwoken with the None of abandon queued
                band = self.waiting.get(timeout=self.POLL)
            except queue.Empty:
                if self.dropping:
                    return
                continue
            if band is None:
                return
            if self.error is None and not self.dropping:
                try:
                    y0, y1, pixels = band
                    for writer, px in zip(self.writers, pixels):
                        px = px() if callable(px) else px
                        writer.write_values(y0, y1, px) if self.converted else writer.write(y0, y1, px)
                except BaseException as e:      # handed to the calling thread
                    self.error = e

    def _raise(self):
        if self.error is not None:
            raise self.error

    def write(self, y0: int, y1: int, *pixels: np.ndarray):
        """Rows ``y0`` to ``y1`` of each writer's image, in the writers' order: an array, or a function
        that makes it, called on the writer thread."""
        self._raise()
        self.waiting.put((y0, y1, pixels))

    def finish(self):
        """Wait until every band is written; raise the writer's error."""
        self.waiting.put(None)
        self.thread.join()
        self._raise()

    def abandon(self):
        """Stop writing (the file is discarded) and wait for the thread, which
        leaves at its next look whether or not the None reaches it."""
        import queue
        self.dropping = True
        try:
            self.waiting.put_nowait(None)
        except queue.Full:          # it drops what waits, then sees dropping
            pass
        self.thread.join()
