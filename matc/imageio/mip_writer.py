"""A tiled, mip-mapped texture (.tx, ``--mipmap`` .exr) written in bands.

OpenImageIO's make_texture takes the whole image and holds about 30 bytes a
pixel making the levels (2 GiB at 8192²).  Here level 0 is written as its
bands arrive, a strip of tile rows at a time, and every lower level is made
as they arrive too: each of its rows is the 2 x 2 box mean of two rows of the
level above (the last row and column of an odd size take three), the filter
make_texture was asked for ("box"), so memory is a strip of tiles per level
whatever the size.  Levels 1 and below (a third of level 0 in all) wait in
anonymous temporary files (in memory while small) until level 0 is complete,
and are then appended to the file with OpenImageIO's "AppendMIPLevel".  The
file carries what maketx writes and texture readers look at: 64 x 64 tiles,
``textureformat`` "Plain Texture", ``wrapmodes``, ``fovcot``, and the levels
down to 1 x 1 (sizes rounded down, as OpenEXR's ROUND_DOWN)."""
from __future__ import annotations

import io
import tempfile

import numpy as np

from matc.system.atomic import write_error

TILE = 64                           # maketx's tile size
HELD_BYTES = 4 << 20                # a level of at most this many bytes waits in memory, not in a file


def level_sizes(width: int, height: int) -> list:
    """(width, height) of each level, level 0 first, down to 1 x 1."""
    sizes = [(width, height)]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append((max(1, w // 2), max(1, h // 2)))
    return sizes


def halve_columns(rows: np.ndarray, width: int) -> np.ndarray:
    """(n, W, C) -> (n, width, C), each column the mean of two (the last of
    all that are left: three when W is odd, one when W is 1)."""
    full = rows.shape[1]
    if full == width:
        return rows
    pairs = width - 1
    tail = rows[:, 2 * pairs:].mean(axis=1, dtype=np.float32, keepdims=True)
    if not pairs:
        return tail
    head = rows[:, :2 * pairs].reshape(rows.shape[0], pairs, 2, rows.shape[2]).mean(axis=2, dtype=np.float32)
    return np.concatenate([head, tail], axis=1)


class _Level:
    """One level below 0: its rows, made from the rows of the level above as
    they come (a row left over waits for its pair), spooled until written."""

    def __init__(self, above_height: int, width: int, height: int, channels: int, dtype):
        self.above_height, self.width, self.height = above_height, width, height
        self.row_bytes = width * channels * np.dtype(dtype).itemsize
        self.channels, self.dtype = channels, dtype
        self.waiting = None         # rows of the level above not yet used
        self.taken = 0              # rows of the level above used so far
        self.made = 0               # rows of this level made so far
        self.spool = io.BytesIO() if self.row_bytes * height <= HELD_BYTES else tempfile.TemporaryFile()

    def add(self, rows: np.ndarray) -> np.ndarray:
        """Rows of the level above, in order -> the rows of this level they complete."""
        if self.waiting is not None:
            rows = np.concatenate([self.waiting, rows])
        made = []
        while self.made < self.height:
            last = self.made == self.height - 1
            need = self.above_height - self.taken if last else 2
            if len(rows) < need:
                break
            made.append(rows[:need].mean(axis=0, dtype=np.float32))
            rows = rows[need:]
            self.taken += need
            self.made += 1
        self.waiting = rows if len(rows) else None
        if not made:
            return np.empty((0, self.width, self.channels), np.float32)
        out = halve_columns(np.stack(made), self.width)
        self.spool.write(np.ascontiguousarray(out, dtype=self.dtype).tobytes())
        return out

    def strips(self):
        """The spooled rows, TILE at a time, as float32 (y0, y1, rows)."""
        self.spool.seek(0)
        for y0 in range(0, self.height, TILE):
            y1 = min(self.height, y0 + TILE)
            data = self.spool.read((y1 - y0) * self.row_bytes)
            rows = np.frombuffer(data, dtype=self.dtype).reshape(y1 - y0, self.width, self.channels)
            yield y0, y1, rows.astype(np.float32)
        self.spool.close()


class MipWriter:
    """Scanlines in (``write``, top to bottom, float32 file values), a tiled
    mip-mapped ``tmp`` out; errors name ``path``, the output."""

    def __init__(self, tmp: str, path: str, spec, kind: str, pixel_type: str):
        import OpenImageIO as oiio
        self.tmp, self.path = tmp, path
        w, h, nc = spec.width, spec.height, spec.nchannels
        spec.tile_width = spec.tile_height = TILE
        spec.tile_depth = 1
        spec.attribute("textureformat", "Plain Texture")
        spec.attribute("wrapmodes", "black,black")
        spec.attribute("fovcot", float(w) / float(h))
        if kind == "exr":
            spec.attribute("openexr:levelmode", 1)          # MIPMAP_LEVELS
            spec.attribute("openexr:roundingmode", 0)       # ROUND_DOWN: each level half the size, rounded down
        elif pixel_type == "half":
            spec.attribute("tiff:half", 1)                  # OpenImageIO writes half TIFF as float otherwise
        self.spec = spec
        # OpenEXR has MIP levels; a TIFF texture is a chain of subimages, each
        # half the size, which OpenImageIO's reader (a "Plain Texture") reads as them
        self.append = "AppendMIPLevel" if kind == "exr" else "AppendSubimage"
        self.sizes = level_sizes(w, h)
        store = np.float16 if pixel_type == "half" else np.float32
        self.levels = [_Level(self.sizes[k - 1][1], *self.sizes[k], nc, store) for k in range(1, len(self.sizes))]
        self.strip = np.empty((min(TILE, h), w, nc), np.float32)
        self.strip_y = 0            # the row of level 0 the strip begins at
        self.filled = 0             # rows of the strip filled
        self.out = oiio.ImageOutput.create(tmp)
        if self.out is None:
            raise write_error(path, (oiio.geterror() or "unknown error").strip())
        if not (self.out.supports("tiles") and self.out.supports("mipmap" if kind == "exr" else "multiimage")):
            raise write_error(path, f"OpenImageIO's {self.out.format_name()} writer cannot write mip-maps")
        if not self.out.open(tmp, spec):
            raise write_error(path, (self.out.geterror() or "unknown error").strip())

    def write(self, y0: int, y1: int, values: np.ndarray):
        values = values.reshape(y1 - y0, self.spec.width, self.spec.nchannels)
        rows = values
        for level in self.levels:           # each level's new rows make the next one's
            rows = level.add(rows)
            if not len(rows):
                break
        while len(values):
            take = min(len(values), len(self.strip) - self.filled)
            self.strip[self.filled:self.filled + take] = values[:take]
            self.filled += take
            values = values[take:]
            if self.filled == len(self.strip) or self.strip_y + self.filled == self.spec.height:
                self._tiles(self.spec, self.strip_y, self.strip_y + self.filled, self.strip[:self.filled])
                self.strip_y += self.filled
                self.filled = 0

    def _tiles(self, spec, y0: int, y1: int, rows: np.ndarray):
        if not self.out.write_tiles(0, spec.width, y0, y1, 0, 1, np.ascontiguousarray(rows)):
            raise write_error(self.path, f"cannot write tiles: {self.out.geterror().strip()}")

    def close(self):
        import OpenImageIO as oiio
        for level in self.levels:
            spec = oiio.ImageSpec(self.spec)
            spec.width = spec.full_width = level.width
            spec.height = spec.full_height = level.height
            if not self.out.open(self.tmp, spec, self.append):
                raise write_error(self.path, f"cannot add a mip level: {self.out.geterror().strip()}")
            for y0, y1, rows in level.strips():
                self._tiles(spec, y0, y1, rows)
        if not self.out.close():
            raise write_error(self.path, f"cannot finish the texture: {self.out.geterror().strip()}")

    def abandon(self):
        from matc.imageio.discard import discard_output
        for level in self.levels:
            level.spool.close()
        discard_output(self.out)
