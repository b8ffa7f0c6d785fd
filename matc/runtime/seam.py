"""The seam of a texture repeated side by side: how much its last column
differs from its first (and its last row from its first), against how much
neighbouring pixels inside it differ.  A texture tiles when the first is no
larger than the second: the wrap looks like any other step of the image."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Seam:
    wrap: float          # the largest |last - first| over columns and rows, any channel
    inside: float        # the largest |difference| of two neighbouring pixels inside

    @property
    def ratio(self) -> float:
        """wrap / inside (0 for a constant image, inf for a seam in a flat one)."""
        if self.wrap == 0.0:
            return 0.0
        return self.wrap / self.inside if self.inside > 0.0 else float("inf")

    @property
    def tiles(self) -> bool:
        return self.wrap <= self.inside


def seam(pixels) -> Seam:
    """The seam of an (height, width[, channels]) image, in float64."""
    p = np.asarray(pixels, dtype=np.float64)
    if p.ndim == 2:
        p = p[:, :, None]
    wrap = max(np.abs(p[:, -1] - p[:, 0]).max(), np.abs(p[-1] - p[0]).max())
    steps = [np.abs(np.diff(p, axis=a)) for a in (0, 1) if p.shape[a] > 1]
    inside = max((s.max() for s in steps), default=0.0)
    return Seam(float(wrap), float(inside))
