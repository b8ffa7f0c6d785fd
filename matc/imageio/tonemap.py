"""From the preview's linear light to a picture: an OpenColorIO display
transform, as OpenImageIO applies it (ImageBufAlgo.ociodisplay).  matc
writes no tone curve of its own.

The preview computes linear Rec.709 (sRGB primaries) radiance; the default
is OCIO's built-in CG configuration (``ocio://default``), display
"sRGB - Display", view "ACES 2.0 - SDR 100 nits (Rec.709)", which rolls
highlights above 1 off instead of clipping them.  ``exposure`` (stops)
scales the linear values first.  What was used goes into the image's
metadata (``metadata()``), so a picture says how it was made.  numpy and
OpenImageIO load only when a transform is checked or applied (``matc preview
--help`` reads the defaults here).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from matc.diagnostics import MatcError, diag

DEFAULT_CONFIG = "ocio://default"
DEFAULT_DISPLAY = "sRGB - Display"
DEFAULT_VIEW = "ACES 2.0 - SDR 100 nits (Rec.709)"
SCENE_SPACE = "Linear Rec.709 (sRGB)"       # what the evaluator's numbers are


#: Pixels a display transform converts at once (DisplayTransform.apply).
BAND_PIXELS = 1 << 18


@dataclass(frozen=True)
class DisplayTransform:
    config: str = DEFAULT_CONFIG
    display: str = DEFAULT_DISPLAY
    view: str = DEFAULT_VIEW
    exposure: float = 0.0                    # stops, applied to the linear values

    def check(self) -> None:
        """E901 naming what the configuration offers when a name is not in it."""
        import OpenImageIO as oiio
        cfg = oiio.ColorConfig(self.config)
        displays = list(cfg.getDisplayNames())
        if not displays:
            why = cfg.geterror().strip() or "it has no displays"
            raise MatcError([diag("E901", f"cannot use the OpenColorIO configuration '{self.config}': {why} "
                                          f"(the built-in ones include ocio://default and "
                                          f"ocio://studio-config-latest)")])
        if self.display not in displays:
            raise MatcError([diag("E901", f"display '{self.display}' is not in {self.config}; "
                                          f"its displays are: {', '.join(displays)}")])
        views = list(cfg.getViewNames(self.display))
        if self.view not in views:
            raise MatcError([diag("E901", f"view '{self.view}' is not a view of display '{self.display}' in "
                                          f"{self.config}; its views are: {', '.join(views)}")])
        if SCENE_SPACE not in cfg.getColorSpaceNames():
            raise MatcError([diag("E901", f"the OpenColorIO configuration '{self.config}' has no colour space "
                                          f"'{SCENE_SPACE}', which the preview's linear values are in")])
        if not math.isfinite(self.exposure):
            raise MatcError([diag("E901", f"exposure must be a finite number of stops, not {self.exposure}")])

    def metadata(self) -> dict:
        return {"matc:ocio_config": self.config, "matc:ocio_display": self.display,
                "matc:ocio_view": self.view, "matc:exposure": f"{self.exposure:g}"}

    def apply(self, linear):
        """(H, W, 3) linear -> (H, W, 3) uint8 display code values: OIIO's
        ociodisplay, then OIIO's own conversion to 8 bits.  Per pixel, so it
        runs over bands of BAND_PIXELS: its float copies (some 50 bytes a
        pixel) stay a band's, not the image's."""
        import numpy as np
        linear = np.asarray(linear)
        h, w = linear.shape[:2]
        out = np.empty((h, w, 3), dtype=np.uint8)
        step = max(1, BAND_PIXELS // max(1, w))
        for y0 in range(0, h, step):
            out[y0:y0 + step] = self._apply(linear[y0:y0 + step])
        return out

    def _apply(self, linear):
        import numpy as np
        import OpenImageIO as oiio
        px = np.ascontiguousarray(np.nan_to_num(np.asarray(linear, dtype=np.float32), nan=0.0), dtype=np.float32)
        if self.exposure:
            px = px * np.float32(2.0 ** self.exposure)
        out = oiio.ImageBufAlgo.ociodisplay(oiio.ImageBuf(px), self.display, self.view, fromspace=SCENE_SPACE,
                                            nthreads=1, **_named(self.config))
        if out.has_error:
            raise MatcError([diag("E901", f"OpenColorIO display transform failed: {out.geterror().strip()}")])
        h, w = px.shape[:2]
        return np.asarray(out.get_pixels(oiio.UINT8)).reshape(h, w, -1)[..., :3]


def _named(config: str) -> dict:
    """ociodisplay's ``colorconfig`` for ``config``: none where it is
    OpenImageIO's default configuration (OCIO's built-in one unless $OCIO
    names another), the one OpenImageIO keeps, with its processors, for the
    process; a name opens the configuration anew and makes its processor at
    every call (~30 CPU ms, where a 256x256 frame's Raw view takes 2: each
    frame of an animation, each band of a sheet)."""
    import OpenImageIO as oiio
    return {} if oiio.ColorConfig.default_colorconfig().configname() == config else {"colorconfig": config}
