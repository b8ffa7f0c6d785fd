"""VML bitmap nodes: the bitmaps a texture fragment is baked with, kept as
the tiles the file gives, and their reading (mixed into matc.readers.vml._Reader)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from matc.display import display
from matc.ir.fragments import Span
from matc.limits import MAX_BITMAP_TEXELS, MAX_VML_BITMAP_VALUES
from matc.readers.vml_dom import Element
from matc.readers.vml_values import _hint, _id_number, _short

_LAYER_TYPES = {"layer-uint1": ("uint1", 1.0), "layer-uint8": ("uint8", 255.0),
                "layer-uint16": ("uint16", 65535.0), "layer-real32": ("real32", None),
                "layer-real64": ("real64", None)}
TILE = 8


@dataclass(frozen=True)
class BitmapLayer:
    """One layer, as the tiles the file gives (a tile it does not give reads
    as 0): memory follows what the file holds, not the size it declares."""
    name: str
    type: str                 # uint1, uint8, uint16, real32, real64
    width: int
    height: int
    depth: int
    tiles: dict               # (tile_x, tile_y, tile_z) -> TILE*TILE floats, row by row
    scale: Optional[float]    # integer layers: the type's maximum; None for real layers
    span: Optional[Span] = None

    @property
    def values(self) -> tuple:
        """width*height*depth floats, index x + width*(y + height*z)."""
        w, h = self.width, self.height
        out = [0.0] * (w * h * self.depth)
        for (x0, y0, z), v in self._placed():
            for j, row in enumerate(v):
                base = x0 + w * (y0 + j + h * z)
                out[base:base + len(row)] = row
        return tuple(out)

    def _placed(self):
        """((x0, y0, z), rows) for each tile, cut to the bitmap's edges."""
        for (tx, ty, tz), vals in self.tiles.items():
            x0, y0 = tx * TILE, ty * TILE
            cols, rows = min(TILE, self.width - x0), min(TILE, self.height - y0)
            yield (x0, y0, tz), [vals[j * TILE:j * TILE + cols] for j in range(rows)]

    def normalised(self) -> tuple:
        """Values as a texture lookup sees them: integer layers divided by
        the type's maximum, as the published text says for integer layers."""
        return self.values if self.scale is None else tuple(v / self.scale for v in self.values)

    def fill(self, out, z: int) -> None:
        """Write slice ``z``, normalised, into the (height, width) array ``out``."""
        import numpy as np
        for (x0, y0, tz), rows in self._placed():
            if tz == z and rows and rows[0]:
                block = np.asarray(rows, dtype=np.float64)
                out[y0:y0 + block.shape[0], x0:x0 + block.shape[1]] = (
                    block if self.scale is None else block / self.scale)


@dataclass(frozen=True)
class Bitmap:
    node_id: int
    name: str
    width: int
    height: int
    depth: int
    layers: dict              # name -> BitmapLayer, in file order
    span: Optional[Span] = None

    #: image channel names for the conventional layer names (what matc's evaluator reads them as)
    CHANNELS = {"color_r": "R", "color_g": "G", "color_b": "B", "color_a": "A"}

    def image(self, z: int = 0):
        """Slice ``z`` as an image: (pixels, channel names), pixels a float32
        array of shape (height, width, layers), row y of the bitmap as row y;
        color_r/g/b/a first as R, G, B, A, other layers under their own names."""
        import numpy as np
        conv = self.CHANNELS
        order = sorted(self.layers, key=lambda n: list(conv).index(n) if n in conv else len(conv))
        px = np.zeros((self.height, self.width, len(order)), dtype=np.float32)
        for k, n in enumerate(order):
            self.layers[n].fill(px[:, :, k], z)
        return px, tuple(conv.get(n, n) for n in order)

    def as_array(self, layer: str):
        """One layer, normalised, as a float64 array of shape (depth, height, width)."""
        import numpy as np
        out = np.zeros((self.depth, self.height, self.width), dtype=np.float64)
        for z in range(self.depth):
            self.layers[layer].fill(out[z], z)
        return out


class BitmapReading:
    """Bitmap nodes, checked against matc's limits before anything is
    allocated; warn, text_span, reals and _last_of_each come from _Reader."""

    def bitmap(self, n: Element):
        nid_text = n.attrs.get("id", "")
        nid = _id_number(nid_text)
        if nid is None:
            self.warn("E608", f"bitmap node id '{_short(nid_text)}' is not a letter followed by digits; "
                              "the bitmap is skipped", n)
            return
        dims_el = n.find("dimensions")
        dims = self.reals(dims_el, "<dimensions>", 3) if dims_el is not None else None
        if dims is None or any(not 0 <= d <= 65535 or d != int(d) for d in dims):   # inf, NaN: no int()
            self.warn("E601", f"bitmap node {_short(nid_text)} has no usable <dimensions> (three sizes, "
                              "width height depth); the bitmap is skipped", dims_el or n)
            return
        w, h, d = (int(x) for x in dims)
        d = max(d, 1)
        lay_el = n.find("layers")
        elements = []
        for lay in (lay_el.children if lay_el is not None else []):
            if lay.tag in _LAYER_TYPES:
                elements.append((lay.attrs.get("name", ""), lay))
            else:
                self.warn("W604", f"unknown bitmap layer element <{display(lay.tag)}> ignored"
                          + _hint(lay.tag, _LAYER_TYPES), lay)
        last = self._last_of_each(elements, lambda name, count: f"bitmap node {_short(nid_text)} has {count} "
                                                                f"layers named '{display(name)}'; the last is used")
        if not self._fits(nid_text, w, h, d, len(last), dims_el):
            return
        layers = {}
        for lname, lay in elements:
            if last[lname] is lay:
                layers[lname] = self.bitmap_layer(lay, lname, w, h, d)
        self.res.bitmaps[nid] = Bitmap(nid, n.attrs.get("name", ""), w, h, d, layers, self.sp(n))

    def _fits(self, nid_text, w, h, d, n_layers, dims_el) -> bool:
        """Whether a bitmap of w x h x d texels and n_layers layers is within
        the limits (checked before anything is allocated: a 190-byte file may
        declare 65535^3 texels)."""
        texels = w * h * d
        if texels > MAX_BITMAP_TEXELS:
            self.warn("E601", f"bitmap node {_short(nid_text)} declares {w} x {h} x {d} = {texels} texels, "
                              f"more than the {MAX_BITMAP_TEXELS} matc reads; the bitmap is skipped",
                      self.text_span(dims_el))
            return False
        if self.bitmap_values + texels * n_layers > MAX_VML_BITMAP_VALUES:
            self.warn("E601", f"bitmap node {_short(nid_text)} would take the file's bitmaps past "
                              f"{MAX_VML_BITMAP_VALUES} texel values (texels x layers, all bitmap nodes "
                              "together); the bitmap is skipped", self.text_span(dims_el))
            return False
        self.bitmap_values += texels * n_layers
        return True

    def bitmap_layer(self, lay: Element, lname: str, w: int, h: int, d: int) -> BitmapLayer:
        ltype, scale = _LAYER_TYPES[lay.tag]
        tiles_el = lay.find("tiles")
        tiles: dict = {}
        for t in (tiles_el.children if tiles_el is not None else []):
            if t.tag != "tile":
                continue
            try:
                at = tuple(int(t.attrs.get(k, "")) for k in ("tile_x", "tile_y", "tile_z"))
            except ValueError:
                self.warn("E601", "<tile> needs integer tile_x, tile_y and tile_z; the tile is skipped", t)
                continue
            vals = self.reals(t, f"<tile> of layer '{display(lname)}'", TILE * TILE)
            if vals is None:
                continue
            tx, ty, tz = at
            if 0 <= tx * TILE < w and 0 <= ty * TILE < h and 0 <= tz < d:
                tiles[at] = tuple(vals)       # a tile given again replaces the earlier
            else:
                self.warn("W605", f"<tile> {tx} {ty} {tz} of layer '{display(lname)}' lies outside the "
                                  f"{w} x {h} x {d} bitmap; ignored", t)
        need = -(-w // TILE) * -(-h // TILE) * d
        if len(tiles) < need:
            self.warn("W605", f"bitmap layer '{display(lname)}' has {len(tiles)} of its {need} tiles; "
                              "the rest read as 0", lay)
        return BitmapLayer(lname, ltype, w, h, d, tiles, scale, self.sp(lay))
