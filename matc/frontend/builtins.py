"""The language's built-in calls: which fragment each makes and its parameters.

Parameter kinds:
  frag   an expression, lowered to a fragment link
  const  a constant colour (number, rgb(...), #rrggbb, or any constant expression)
  num    a constant number (a colour whose three channels are the same)
  str    a string literal (layer names, labels)
  node   a node id: an integer, or ``none``
  bool   ``true`` or ``false``
  enum:K one of the words of ENUM_WORDS[K]
  list16 a list of 16 constant numbers
  hex    a #rrggbb literal, its digits read as linear values (k / 255)
  sig    an expression that may be constant: a constant makes a cheaper
         fragment (min/max's limit: one clamp), else it is a fragment link
"""
from __future__ import annotations

from dataclasses import dataclass

from matc.ir.fragments import LightType, NoiseType, RampChannel, RampType
from matc.semantics.arithmetic import BLEND_OPS

REQUIRED = object()


@dataclass(frozen=True)
class Param:
    """One parameter of a built-in call."""
    name: str
    kind: str
    default: object = REQUIRED
    aliases: tuple = ()


@dataclass(frozen=True)
class Builtin:
    """A built-in call: its parameters and what it makes."""
    name: str
    params: tuple
    summary: str
    block: bool = False         # takes a { position: colour ... } block (ramp)


ENUM_WORDS: dict[str, dict[str, int]] = {
    "light": {
        "direct": LightType.DIRECT, "ambient": LightType.AMBIENT,
        "direct_and_ambient": LightType.DIRECT_AND_AMBIENT,
        "back": LightType.BACK_DIRECT, "back_direct": LightType.BACK_DIRECT,
        "back_ambient": LightType.BACK_AMBIENT,
        "back_direct_and_ambient": LightType.BACK_DIRECT_AND_AMBIENT,
    },
    "noise": {
        "perlin": NoiseType.PERLIN_ZERO_TO_ONE, "perlin_zero_to_one": NoiseType.PERLIN_ZERO_TO_ONE,
        "perlin_signed": NoiseType.PERLIN_MINUS_ONE_TO_ONE,
        "perlin_minus_one_to_one": NoiseType.PERLIN_MINUS_ONE_TO_ONE,
        "point": NoiseType.POINT_ZERO_TO_ONE, "point_zero_to_one": NoiseType.POINT_ZERO_TO_ONE,
        "point_signed": NoiseType.POINT_MINUS_ONE_TO_ONE,
        "point_minus_one_to_one": NoiseType.POINT_MINUS_ONE_TO_ONE,
    },
    "ramp_type": {"square": RampType.SQUARE, "linear": RampType.LINEAR, "smooth": RampType.SMOOTH},
    "ramp_channel": {"red": RampChannel.RED, "green": RampChannel.GREEN, "blue": RampChannel.BLUE},
}

#: The canonical word for each enum value (used when writing source back out).
CANONICAL_WORDS: dict[str, dict[int, str]] = {
    "light": {LightType.DIRECT: "direct", LightType.AMBIENT: "ambient",
              LightType.DIRECT_AND_AMBIENT: "direct_and_ambient", LightType.BACK_DIRECT: "back_direct",
              LightType.BACK_AMBIENT: "back_ambient",
              LightType.BACK_DIRECT_AND_AMBIENT: "back_direct_and_ambient"},
    "noise": {NoiseType.PERLIN_ZERO_TO_ONE: "perlin", NoiseType.PERLIN_MINUS_ONE_TO_ONE: "perlin_signed",
              NoiseType.POINT_ZERO_TO_ONE: "point", NoiseType.POINT_MINUS_ONE_TO_ONE: "point_signed"},
    "ramp_type": {RampType.SQUARE: "square", RampType.LINEAR: "linear", RampType.SMOOTH: "smooth"},
    "ramp_channel": {RampChannel.RED: "red", RampChannel.GREEN: "green", RampChannel.BLUE: "blue"},
}

_falloff = Param("normal_falloff", "num", 0.0, ("falloff",))

BUILTINS: dict[str, Builtin] = {b.name: b for b in (
    Builtin("rgb", (Param("red", "num", aliases=("r",)), Param("green", "num", aliases=("g",)),
                    Param("blue", "num", aliases=("b",))), "a constant colour (color fragment)"),
    Builtin("linear", (Param("color", "hex"),),
            "a #rrggbb literal whose digits are linear values, not sRGB (color fragment)"),
    Builtin("light", (Param("type", "enum:light", "direct_and_ambient"), _falloff,
                      Param("brdf", "node", None), Param("brdf_r", "str", ""),
                      Param("brdf_g", "str", ""), Param("brdf_b", "str", "")),
            "light falling on the surface (light fragment)"),
    Builtin("reflection", (_falloff,), "the environment reflected at the surface (reflection fragment)"),
    Builtin("transparency", (_falloff, Param("refraction_index", "num", 1.0, ("ior",))),
            "what lies behind the surface (transparency fragment)"),
    Builtin("volume", (Param("diffusion", "num", 0.0), Param("color", "const", (0.0, 0.0, 0.0), ("col",))),
            "light through non-clear air (volume fragment)"),
    Builtin("view", (), "the direction from the surface to the viewer (view fragment)"),
    Builtin("geometry", (Param("layer_r", "str", "", ("r",)), Param("layer_g", "str", "", ("g",)),
                         Param("layer_b", "str", "", ("b",))),
            "geometry layers as a colour (geometry fragment)"),
    Builtin("texture", (Param("bitmap", "node"), Param("mapping", "frag", aliases=("uv",)),
                        Param("layer_r", "str", "color_r", ("r",)), Param("layer_g", "str", "color_g", ("g",)),
                        Param("layer_b", "str", "color_b", ("b",)), Param("filtered", "bool", True)),
            "a bitmap node looked up at the mapping (texture fragment)"),
    Builtin("noise", (Param("type", "enum:noise", "perlin"), Param("mapping", "frag")),
            "noise looked up at the mapping (noise fragment)"),
    Builtin("mix", (Param("a", "frag"), Param("b", "frag"), Param("t", "frag")),
            "a*(1-t) + b*t, as GLSL's mix (blender fade with A=b, B=a, control=t)"),
    Builtin("fade", (Param("data_a", "frag", aliases=("a",)), Param("data_b", "frag", aliases=("b",)),
                     Param("control", "frag")),
            "A*control + B*(1-control), the blender fade as the protocol defines it"),
    Builtin("min", (Param("data", "frag"), Param("limit", "sig")),
            "per-channel min: with a constant, one clamp; of two signals a - max(a - b, 0), "
            "a clamp and two blenders (exact)"),
    Builtin("max", (Param("data", "frag"), Param("limit", "sig")),
            "per-channel max: with a constant, one clamp; of two signals b + max(a - b, 0), "
            "a clamp and two blenders (exact)"),
    Builtin("clamp", (Param("data", "frag"), Param("low", "const"), Param("high", "const")),
            "max(min(data, high), low): two clamp fragments"),
    Builtin("abs", (Param("x", "frag"),), "per-channel |x| = x - 2 min(x, 0): a clamp, a matrix and a blender (exact)"),
    Builtin("saturate", (Param("x", "frag"),), "clamp(x, 0, 1): two clamps (exact)"),
    Builtin("remap", (Param("x", "frag"), Param("from_low", "const"), Param("from_high", "const"),
                      Param("to_low", "const"), Param("to_high", "const")),
            "x taken linearly from [from_low, from_high] to [to_low, to_high], not clamped: "
            "a matrix, a colour and a blender (exact)"),
    Builtin("step", (Param("edge", "const"), Param("x", "frag")),
            "0 where x < edge, else 1, per channel: a three-point ramp per channel (exact)"),
    Builtin("smoothstep", (Param("edge0", "const"), Param("edge1", "const"), Param("x", "frag")),
            "GLSL's smoothstep, per channel: a two-point smooth ramp per channel (exact)"),
    Builtin("floor", (Param("x", "frag"),),
            "the largest integer <= x: linear ramps over x's proven range (exact; two points a step)"),
    Builtin("fract", (Param("x", "frag"),),
            "x - floor(x): linear ramps over x's proven range (exact; two points a step)"),
    Builtin("mod", (Param("x", "frag"), Param("y", "const")),
            "x - y floor(x / y), y constant, as GLSL's mod: linear ramps over x's proven range "
            "(exact; two points a step)"),
    Builtin("sin", (Param("x", "frag"),),
            "sine (radians): linear ramps over x's proven range, error <= --approx-error, reported by lint"),
    Builtin("cos", (Param("x", "frag"),),
            "cosine (radians): linear ramps over x's proven range, error <= --approx-error, reported by lint"),
    Builtin("pow", (Param("x", "frag"), Param("exponent", "num")),
            "x to a constant power: exponents 0 to 4 in whole numbers multiply (exact); others are "
            "linear ramps over x's proven range, error <= --approx-error, reported by lint"),
    Builtin("sqrt", (Param("x", "frag"),),
            "square root, pow(x, 0.5): linear ramps over x's proven range, error <= --approx-error, "
            "reported by lint"),
    Builtin("matrix", (Param("data", "frag"), Param("matrix", "list16")),
            "16 numbers, row-major, output = matrix x colour (matrix fragment)"),
    Builtin("ramp", (Param("mapping", "frag"), Param("channel", "enum:ramp_channel", "red"),
                     Param("type", "enum:ramp_type", "linear", ("mode",))),
            "a look-up table over one channel (ramp fragment)", block=True),
    Builtin("animation", (Param("label", "str"),), "an animated value (animation fragment)"),
    Builtin("alternative", (Param("a", "frag", aliases=("alt_a",)), Param("b", "frag", aliases=("alt_b",))),
            "path A, or the simpler path B where A cannot be rendered (alternative fragment)"),
)}

OUTPUT_PARAMS = (Param("front", "frag", None), Param("back", "frag", None))

#: Names usable as values anywhere.
CONSTANT_NAMES = {"nan": float("nan"), "inf": float("inf")}

BLEND_SYMBOLS = {op.operator: t.name for t, op in BLEND_OPS.items() if op.operator}
