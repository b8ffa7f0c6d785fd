"""The seam of a texture repeated side by side: how much its last column
differs from its first (and its last row from its first), against how much
neighbouring pixels inside it differ.  A texture tiles when the first is no
larger than the second: the wrap looks like any other step of the image.

Two measures: the largest difference of one pixel (``wrap`` against
``inside``), lenient where the image has hard edges of its own (a brick's
mortar line is as large a step as any seam), and per line, the mean
difference across each wrap against the largest mean difference of two
neighbouring lines inside (``lines``): a seam that runs the whole edge
shows there even between hard edges.  A texture *meets* itself when both
hold; --tileable's packages trust that only where the analysis could not
decide (matc.backends.packages).  :class:`SeamMeter` measures band by band,
as a bake streams its rows."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class Seam:
    wrap: float          # the largest |last - first| over columns and rows, any channel
    inside: float        # the largest |difference| of two neighbouring pixels inside
    #: per wrap (across u: last column against first; across v: last row
    #: against first), (the mean |difference| across it, the largest mean
    #: |difference| of two neighbouring lines inside that run the same way)
    lines: tuple = ()

    @property
    def ratio(self) -> float:
        """wrap / inside (0 for a constant image, inf for a seam in a flat one)."""
        return _ratio(self.wrap, self.inside)

    @property
    def line_ratio(self) -> float:
        """The worse wrap's mean difference over its lines' largest inside."""
        return max((_ratio(w, i) for w, i in self.lines), default=0.0)

    @property
    def tiles(self) -> bool:
        return self.wrap <= self.inside

    @property
    def meets(self) -> bool:
        """No pixel and no line across the wraps steps more than inside."""
        return self.tiles and self.line_ratio <= 1.0

    def text(self) -> str:
        return (f"wrap {self.wrap:.4g} against {self.inside:.4g} inside; mean per line "
                + " and ".join(f"{w:.4g} against {i:.4g}" for w, i in self.lines))


def _ratio(wrap: float, inside: float) -> float:
    if wrap == 0.0:
        return 0.0
    return wrap / inside if inside > 0.0 else float("inf")


def seam(pixels) -> Seam:
    """The seam of an (height, width[, channels]) image, in float64."""
    meter = SeamMeter()
    meter.add(pixels)
    return meter.seam()


class SeamMeter:
    """The seam of an image given band by band, top to bottom (O(width) kept)."""

    def __init__(self):
        self.first: Optional[np.ndarray] = None     # the first row
        self.last: Optional[np.ndarray] = None      # the last row so far
        self.wrap = 0.0                             # columns' largest |last - first| so far
        self.inside = 0.0
        self.column_wrap = 0.0                      # sum of |last column - first column|
        self.column_steps: Optional[np.ndarray] = None   # per neighbouring column pair, the sum of |difference|
        self.row_steps: list = []                   # per neighbouring row pair, the mean |difference|
        self.rows = 0

    def add(self, band) -> None:
        p = np.asarray(band, dtype=np.float64)
        if p.ndim == 2:
            p = p[:, :, None]
        if p.shape[0] == 0:
            return
        if self.first is None:
            self.first = p[0].copy()
        else:
            p = np.concatenate([self.last[None], p])     # the step from the band before
        with np.errstate(invalid="ignore"):
            across = np.abs(p[:, 1:] - p[:, :-1])           # columns' neighbours
            down = np.abs(p[1:] - p[:-1])                   # rows' neighbours
            own = p[1:] if self.rows else p                 # this band's own rows
            self.wrap = max(self.wrap, _max(np.abs(own[:, -1] - own[:, 0])))
            self.column_wrap += float(np.abs(own[:, -1] - own[:, 0]).sum())
            steps = (across[1:] if self.rows else across).sum(axis=(0, 2))
            self.column_steps = steps if self.column_steps is None else self.column_steps + steps
            self.inside = max(self.inside, _max(across[1:] if self.rows else across), _max(down))
            self.row_steps.extend(down.mean(axis=(1, 2)).tolist())
        self.rows += own.shape[0]
        self.last = p[-1].copy()

    def seam(self) -> Seam:
        if self.first is None:
            return Seam(0.0, 0.0)
        with np.errstate(invalid="ignore"):
            rows_wrap = np.abs(self.last - self.first)
        count = self.rows * self.first.shape[1]            # pixels x channels of one column
        lines = ((self.column_wrap / count, _max(self.column_steps / count)),
                 (float(rows_wrap.mean()), max(self.row_steps, default=0.0)))
        return Seam(max(self.wrap, _max(rows_wrap)), self.inside, lines)


def _max(a) -> float:
    """The largest value (NaN where there is one: such an image does not tile); 0 of none."""
    a = np.asarray(a)
    return float(a.max()) if a.size else 0.0
