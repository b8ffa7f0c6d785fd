"""The preview's default environment: a small photographic studio that matc
draws itself, so that every preview has highlights and nothing is downloaded.

The image is equirectangular in the evaluator's convention
(matc.ir.context.Environment, "image": z up, u = 0.5 + atan2(y, x) / 2pi,
v = 0.5 + asin(z) / pi, row 0 at the top).  The preview's camera looks down
-z, so the environment's +z is behind the camera and its y is the picture's
up.  In it:

* a room whose radiance grows from a dark floor (-y, 0.03) to a lit ceiling
  (+y, 0.18), a soft horizon between;
* a key soft box (radiance 10) in the direction of the preview's key light,
  upper left front, so a mirror shows its highlight where diffuse shading is
  brightest;
* a fill box (radiance 1.2) on the right front and a rim strip (radiance 3)
  behind, in the direction of the preview's back light, which refraction and
  the back sides see.

Values above 1 are deliberate: the highlights are what tone mapping rolls
off.  ``studio_pixels`` is pure numpy in float64, rounded once to half
float, so the file is the same bytes wherever it is generated
(bench/make_studio_env.py writes it; a test regenerates and compares).
"""
from __future__ import annotations

import numpy as np

from matc.ir.context import STUDIO_ENVIRONMENT
from matc.imageio.envmap import texel_directions

STUDIO_SIZE = (256, 128)        # width, height: 2:1, lat-long

KEY = (-0.5, 0.6, 0.65)         # the preview's key light direction (matc.run.preview.PREVIEW_LIGHTS)
FILL = (0.75, 0.05, 0.65)
RIM = (0.4, 0.3, -0.85)         # the preview's back light direction

#: (centre direction, half-width, half-height (tangent-plane units), edge softness, radiance RGB)
BOXES = (
    (KEY, 0.22, 0.16, 0.05, (10.0, 9.7, 9.2)),
    (FILL, 0.25, 0.35, 0.12, (1.2, 1.3, 1.4)),
    (RIM, 0.08, 0.50, 0.04, (3.0, 3.0, 3.0)),
)
FLOOR = np.array([0.03, 0.027, 0.024])
CEILING = np.array([0.18, 0.18, 0.19])


def _smoothstep(x):
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _box_weight(d, centre, half_w, half_h, soft):
    """How much of a rectangular soft box, facing the origin from ``centre``,
    each direction ``d`` sees: 1 inside, 0 outside, a smooth edge between."""
    c = np.asarray(centre, dtype=np.float64)
    c = c / np.linalg.norm(c)
    up = np.array([0.0, 1.0, 0.0]) if abs(c[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(up, c)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(c, t1)
    facing = d @ c
    with np.errstate(all="ignore"):
        s = np.where(facing > 0.0, (d @ t1) / facing, np.inf)
        t = np.where(facing > 0.0, (d @ t2) / facing, np.inf)
    return (_smoothstep((half_w - np.abs(s)) / soft + 0.5) * _smoothstep((half_h - np.abs(t)) / soft + 0.5))


def studio_pixels(width: int = STUDIO_SIZE[0], height: int = STUDIO_SIZE[1]) -> np.ndarray:
    """The studio's linear radiance, (height, width, 3) float32 holding half-float values."""
    d = texel_directions(width, height)
    room = _smoothstep((d[..., 1] + 0.25) / 0.5)[..., None]
    px = FLOOR + (CEILING - FLOOR) * room
    for centre, hw, hh, soft, colour in BOXES:
        w = _box_weight(d, centre, hw, hh, soft)[..., None]
        px = px * (1.0 - w) + np.asarray(colour) * w
    return px.astype(np.float16).astype(np.float32)


def write_studio(path: str = str(STUDIO_ENVIRONMENT)) -> None:
    """Write the studio as a half-float, zip-compressed EXR (atomically); by
    default over the bundled file, matc/data/environments/studio.exr."""
    from matc.run.preview import write_image
    write_image(studio_pixels(), path, {"matc:environment": "studio"})
