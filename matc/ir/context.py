"""The bake context: everything outside the material that its fragments read.

A material is a function of the surface and the scene around it.  The context
says what that surroundings is when matc evaluates a material without a
renderer: which geometry layers exist and where their values come from, the
normal and the viewer, the lights and the environment, the images bound to
bitmap nodes, which path alternatives take, and the animation time.

Defaults (``BakeContext()``), chosen so that a head-on bake of
``albedo * light()`` reproduces the albedo:

* the bake plane is the unit square z = 0, position (u, v, 0), u rightwards
  and v upwards (pixel (x, y) of a W x H bake has u = (x + 0.5)/W and
  v = 1 - (y + 0.5)/H);
* normal (0, 0, 1); the viewer straight above it, view direction (0, 0, 1);
* layers ``map_u`` = u, ``map_v`` = v, ``vertex`` = position (an XYZ layer);
* one directional light from (0, 0, 1) with colour 0.8, and a uniform
  environment of 0.2 (so direct + ambient = 1 head-on);
* alternatives take path A; time 0; no bitmaps.

Layer sources (``--layer NAME=SOURCE``): ``u``, ``v``, ``x``, ``y``, ``z`` (a
position component), ``position`` or ``normal`` (XYZ layers), a number, or
three numbers ``r,g,b`` (a constant XYZ layer); ``none`` removes a layer.

Nothing here imports numpy at module level: ``matc compile --scene`` reads
contexts too.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Union

from matc.diagnostics import MatcError, diag

Vec3 = tuple[float, float, float]
LayerSource = Union[str, tuple]       # a name from POINT_LAYERS, or a (1,) / (3,) tuple of floats

#: Layer sources read from the surface points.  Vector ones are XYZ layers.
POINT_LAYERS = {"u": "scalar", "v": "scalar", "x": "scalar", "y": "scalar", "z": "scalar",
                "position": "vector", "normal": "vector"}

DEFAULT_LAYERS: dict[str, LayerSource] = {"map_u": "u", "map_v": "v", "vertex": "position"}

#: The studio environment matc ships (matc.run.studio draws it): ``--environment studio``.
STUDIO_ENVIRONMENT = Path(__file__).resolve().parent.parent / "data" / "environments" / "studio.exr"


@dataclass(frozen=True)
class LightSource:
    """A light of the scene.  ``kind`` "directional": ``vector`` points from the
    surface towards the light, no attenuation.  "point": ``vector`` is the
    light's position, attenuation 1/d^2 (physical; the reference used 1/d)."""
    kind: str = "directional"
    vector: Vec3 = (0.0, 0.0, 1.0)
    color: Vec3 = (0.8, 0.8, 0.8)


@dataclass(frozen=True)
class Environment:
    """What reflection, transparency and ambient light see.

    * "uniform": ``color`` in every direction.
    * "sky": a gradient in z, ``ground + (zenith - ground) * (1 + d.z) / 2``.
    * "image": an equirectangular (latitude-longitude) image, z up, u = 0.5 +
      atan2(y, x) / 2pi, v = 0.5 + asin(z) / pi, bilinear, u wraps.
    """
    kind: str = "uniform"
    color: Vec3 = (0.2, 0.2, 0.2)
    zenith: Vec3 = (0.6, 0.7, 0.9)
    ground: Vec3 = (0.2, 0.18, 0.15)
    file: Optional[str] = None


@dataclass(frozen=True)
class BakeContext:
    layers: Mapping[str, LayerSource] = field(default_factory=lambda: dict(DEFAULT_LAYERS))
    normal: Vec3 = (0.0, 0.0, 1.0)
    view: Vec3 = (0.0, 0.0, 1.0)          # unit vector from the surface towards the viewer
    up: Vec3 = (0.0, 1.0, 0.0)            # the camera's up, for the view fragment's eye space
    lights: tuple = (LightSource(),)
    environment: Environment = Environment()
    bitmaps: Mapping[int, str] = field(default_factory=dict)   # bitmap node id -> image file
    alternative: str = "a"                 # "a", "b" for every alternative ...
    alternatives: Mapping = field(default_factory=dict)  # ... or per fragment id / binding name
    time: float = 0.0
    animations: Mapping[str, Vec3] = field(default_factory=dict)   # label -> value
    #: noise fragment id -> matc.semantics.noise.Tiling: the bake plane wraps
    #: (matc bake --tileable; matc.passes.tiling decides them for the material baked)
    noise_tiling: Mapping[int, object] = field(default_factory=dict)
    #: layer name -> per channel (lo, hi): the values a scene promises the layer
    #: takes on any surface (matc.passes.ranges joins them with the bake source's)
    layer_ranges: Mapping[str, tuple] = field(default_factory=dict)

    def replace(self, **changes) -> "BakeContext":
        return dataclasses.replace(self, **changes)

    def choice(self, fid: int, name: Optional[str]) -> str:
        """Which path ("a" or "b") the alternative ``fid`` (binding ``name``) takes."""
        for key in (fid, str(fid), name):
            if key is not None and key in self.alternatives:
                return self.alternatives[key]
        return self.alternative

    def animation(self, label: str) -> Vec3:
        """An animation fragment's value: its label's value if the context has
        one, else the time on every channel."""
        v = self.animations.get(label)
        return tuple(v) if v is not None else (self.time,) * 3

    def to_json(self) -> dict:
        """A JSON-able summary, for bake metadata."""
        return {
            "layers": {k: (list(v) if isinstance(v, tuple) else v) for k, v in sorted(self.layers.items())},
            "normal": list(self.normal), "view": list(self.view),
            "lights": [{"type": l.kind, "vector": list(l.vector), "color": list(l.color)} for l in self.lights],
            "environment": {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in dataclasses.asdict(self.environment).items() if v is not None},
            "bitmaps": {str(k): (v if isinstance(v, str) else getattr(v, "path", str(v)))
                        for k, v in sorted(self.bitmaps.items())},
            "alternative": self.alternative,
            "alternatives": {str(k): v for k, v in sorted(self.alternatives.items(), key=lambda kv: str(kv[0]))},
            "time": self.time, "animations": {k: list(v) for k, v in sorted(self.animations.items())},
            **({"noise_tiling": {str(k): {"period": list(t.period), "scale": list(t.scale)}
                                 for k, t in sorted(self.noise_tiling.items())}} if self.noise_tiling else {}),
            **({"layer_ranges": {k: [list(c) for c in v] for k, v in sorted(self.layer_ranges.items())}}
               if self.layer_ranges else {}),
        }


# --------------------------------------------------------------------------- vectors

def normalize(v, what: str = "vector") -> Vec3:
    x, y, z = (float(c) for c in v)
    n = math.sqrt(x * x + y * y + z * z)
    big = max(abs(x), abs(y), abs(z))
    if not (n > 0.0 and math.isfinite(n)) and 0.0 < big < math.inf:
        # the squares overflowed or underflowed: (1e200, 0, 0) is a direction too
        x, y, z = x / big, y / big, z / big
        n = math.sqrt(x * x + y * y + z * z)
    if not (n > 0.0 and math.isfinite(n)):
        raise MatcError([diag("E901", f"the {what} ({x:g}, {y:g}, {z:g}) has no direction; "
                                      f"give three finite numbers, not all zero")])
    return (x / n, y / n, z / n)


def eye_frame(view: Vec3, up: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """The camera's (right, up, back) axes: back = view, right = up x back."""
    z = normalize(view, "view direction")
    ux, uy, uz = up
    rx, ry, rz = uy * z[2] - uz * z[1], uz * z[0] - ux * z[2], ux * z[1] - uy * z[0]
    if math.sqrt(rx * rx + ry * ry + rz * rz) < 1e-12:   # up parallel to view
        rx, ry, rz = 1.0, 0.0, 0.0
    x = normalize((rx, ry, rz))
    y = (z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0])
    return x, y, z


# --------------------------------------------------------------------------- parsing (command line)

def _usage(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


def parse_numbers(text: str, n: Optional[int], what: str, finite: bool = False) -> tuple:
    """Comma-separated numbers; ``finite``: NaN and infinities are refused too
    (scene geometry and light; a layer's value may be any number)."""
    try:
        vals = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise _usage(f"{what}: '{text}' is not a list of numbers")
    if n is not None and len(vals) != n:
        raise _usage(f"{what}: '{text}' has {len(vals)} numbers, expected {n}")
    if finite and not all(math.isfinite(v) for v in vals):
        raise _usage(f"{what}: '{text}' holds a number that is not finite")
    return vals


def parse_layer_source(text: str, what: str = "layer") -> Optional[LayerSource]:
    """A layer source from its command-line spelling; None for ``none``."""
    t = text.strip()
    if t == "none":
        return None
    if t in POINT_LAYERS:
        return t
    vals = parse_numbers(t, None, f"{what} source")
    if len(vals) not in (1, 3):
        raise _usage(f"{what} source '{text}': give u, v, x, y, z, position, normal, one number or r,g,b")
    return vals


def parse_layer(text: str) -> tuple[str, Optional[LayerSource]]:
    """``NAME=SOURCE`` -> (name, source or None)."""
    name, eq, src = text.partition("=")
    if not eq or not name:
        raise _usage(f"--layer '{text}': expected NAME=SOURCE, e.g. map_u=u or color_r=0.5")
    return name, parse_layer_source(src, f"--layer {name}")


def parse_bitmap(text: str) -> tuple[int, str]:
    """``NODE=FILE`` -> (node id, file)."""
    node, eq, path = text.partition("=")
    if not eq or not path:
        raise _usage(f"--bitmap '{text}': expected NODE=FILE, e.g. 4=wood.png")
    try:
        nid = int(node, 0)
    except ValueError:
        raise _usage(f"--bitmap '{text}': node '{node}' is not a node id (an integer)")
    return nid, path


def parse_light(text: str) -> Optional[LightSource]:
    """``directional:X,Y,Z[:R,G,B]``, ``point:X,Y,Z[:R,G,B]``; None for ``none``."""
    if text.strip() == "none":
        return None
    parts = text.split(":")
    kind = parts[0]
    if kind not in ("directional", "point") or len(parts) not in (2, 3):
        raise _usage(f"--light '{text}': expected directional:X,Y,Z[:R,G,B], point:X,Y,Z[:R,G,B] or none")
    vec = parse_numbers(parts[1], 3, "--light", finite=True)
    if kind == "directional":
        vec = normalize(vec, "light direction")
    color = parse_numbers(parts[2], 3, "--light colour", finite=True) if len(parts) == 3 else (1.0, 1.0, 1.0)
    return LightSource(kind, vec, color)


def parse_environment(text: str) -> Environment:
    """``uniform:R,G,B``, ``sky:ZENITH_RGB:GROUND_RGB``, ``studio`` (the bundled
    studio image), ``image:FILE`` (or a bare file name)."""
    if text == "studio":
        return Environment("image", file=str(STUDIO_ENVIRONMENT))
    kind, sep, rest = text.partition(":")
    if kind == "uniform" and sep:
        return Environment("uniform", color=parse_numbers(rest, 3, "--environment uniform", finite=True))
    if kind == "sky" and sep:
        z, s2, g = rest.partition(":")
        if not s2:
            raise _usage(f"--environment '{text}': expected sky:R,G,B:R,G,B (zenith, ground)")
        return Environment("sky", zenith=parse_numbers(z, 3, "--environment zenith", finite=True),
                           ground=parse_numbers(g, 3, "--environment ground", finite=True))
    if kind == "image" and sep:
        return Environment("image", file=rest)
    if sep and len(kind) > 1:
        raise _usage(f"--environment '{text}': expected uniform:R,G,B, sky:R,G,B:R,G,B, studio or image:FILE")
    return Environment("image", file=text)


def bake_directions(context: BakeContext, side: str) -> tuple[Vec3, Vec3, Vec3]:
    """(normal, eye, view) of the bake plane in float64, which the evaluator's
    plane_points and the GLSL compute form both round once to float32: on the
    back side the plane is seen from behind, so normal and eye are flipped."""
    normal = normalize(context.normal, "normal")
    eye = normalize(context.view, "view direction")
    if side == "back":
        normal = tuple(-c for c in normal)
        eye = tuple(-c for c in eye)
    axes = eye_frame(eye, context.up)
    view = tuple(sum(normal[i] * axis[i] for i in range(3)) for axis in axes)
    return normal, eye, view
