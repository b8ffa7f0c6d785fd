"""The fragments a built-in call makes, from its argument values.

matc.frontend.lower_calls checks and lowers a call's arguments; what they
then become is a fact of the built-in alone, so each built-in has its maker here,
in one table, and none of them reports an error: the checks that can fail
(``constants_problem``) run before.  Calls that lower to ramps (sin, pow,
mod, ...) make a placeholder ramp that matc.frontend.approximate resolves
once the whole graph is known.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

from matc.ir import fragments as ir
from matc.ir.fragments import Span
from matc.ir.graph import dependencies_first
from matc.semantics.table import constant_value
from matc.frontend.builtins import ENUM_WORDS, REQUIRED, Param
from matc.frontend import approximate
from matc.frontend.approximate import RAMP_LOWERED, Pending

BT = ir.BlendType


def make_builtin(func: str, v: dict, points: tuple, sp: Span, bld, pending: list) -> int:
    """The fragment ``func``'s call makes in ``bld`` (a Builder), from its
    argument values ``v``; a ramp-lowered call's placeholder joins ``pending``."""
    if func == "pow" and v["exponent"] in (1.0, 2.0, 3.0, 4.0):
        return _small_power(v["x"], v["exponent"], sp, bld)
    if func in RAMP_LOWERED:
        return ramp_lowered(func, v, sp, bld, pending)
    return _MAKERS[func](v, points, sp, bld)


def _small_power(x: int, exponent: float, sp: Span, bld) -> int:
    """x ** 1..4 as products, exact where a ramp would approximate."""
    if exponent == 1.0:
        return x
    sq = bld.add(ir.Blender(BT.MULTIPLY, x, x, None, span=sp))
    if exponent == 3.0:
        return bld.add(ir.Blender(BT.MULTIPLY, sq, x, None, span=sp))
    if exponent == 4.0:
        return bld.add(ir.Blender(BT.MULTIPLY, sq, sq, None, span=sp))
    return sq


def ramp_lowered(func: str, v: dict, sp: Span, bld, pending: list) -> int:
    """A call that lowers to ramps: in a constant, its exact value; in the
    graph, a placeholder ramp that matc.frontend.approximate resolves."""
    x = v["x"]
    consts = _call_constants(func, v)
    if bld.scratch:
        value = _constant_of(bld.fragments, x)
        if value is not None:
            return bld.add(ir.Color(*approximate.exact_value(func, consts, value), span=sp))
    i = bld.add(ir.Ramp(ir.RampType.LINEAR, ir.RampChannel.RED, x, (), span=sp))
    if not bld.scratch:
        pending.append(Pending(i, func, consts, sp))
    return i


def _limited(func: str):
    """min and max: a Clamp where the limit is constant, else
    min(a, b) = a - max(a - b, 0) and max(a, b) = b + max(a - b, 0)."""
    def make(v, points, sp, bld):
        how, limit = v["limit"]
        if how == "const":
            return bld.add(ir.Clamp(func == "min", *limit, v["data"], span=sp))
        a = v["data"]
        d = bld.add(ir.Blender(BT.SUBTRACT, a, limit, None, span=sp))
        m = bld.add(ir.Clamp(False, 0.0, 0.0, 0.0, d, span=sp))
        if func == "min":
            return bld.add(ir.Blender(BT.SUBTRACT, a, m, None, span=sp))
        return bld.add(ir.Blender(BT.ADD, limit, m, None, span=sp))
    return make


def _abs(v, points, sp, bld):          # x - 2 min(x, 0)
    m = bld.add(ir.Clamp(True, 0.0, 0.0, 0.0, v["x"], span=sp))
    twice = bld.add(ir.Matrix(_diagonal((2.0, 2.0, 2.0)), m, span=sp))
    return bld.add(ir.Blender(BT.SUBTRACT, v["x"], twice, None, span=sp))


def _saturate(v, points, sp, bld):
    lo = bld.add(ir.Clamp(True, 1.0, 1.0, 1.0, v["x"], span=sp))
    return bld.add(ir.Clamp(False, 0.0, 0.0, 0.0, lo, span=sp))


def _remap(v, points, sp, bld):
    scale, offset = _remap_affine(v["from_low"], v["from_high"], v["to_low"], v["to_high"])
    scaled = bld.add(ir.Matrix(_diagonal(scale), v["x"], span=sp))
    if offset == (0.0, 0.0, 0.0):
        return scaled
    shift = bld.add(ir.Color(*offset, span=sp))
    return bld.add(ir.Blender(BT.ADD, scaled, shift, None, span=sp))


def _clamp(v, points, sp, bld):
    lo = bld.add(ir.Clamp(True, *v["high"], v["data"], span=sp))
    return bld.add(ir.Clamp(False, *v["low"], lo, span=sp))


def _node(v, key: str) -> int:
    return ir.NO_NODE if v[key] is None else v[key]


#: built-in name -> (argument values, ramp points, span, builder) -> fragment id
_MAKERS: dict[str, Callable] = {
    "rgb": lambda v, pts, sp, bld: bld.add(ir.Color(v["red"], v["green"], v["blue"], span=sp)),
    "linear": lambda v, pts, sp, bld: bld.add(ir.Color(*v["color"], span=sp)),
    "light": lambda v, pts, sp, bld: bld.add(ir.Light(ir.LightType(v["type"]), v["normal_falloff"], _node(v, "brdf"),
                                                      v["brdf_r"], v["brdf_g"], v["brdf_b"], span=sp)),
    "reflection": lambda v, pts, sp, bld: bld.add(ir.Reflection(v["normal_falloff"], span=sp)),
    "transparency": lambda v, pts, sp, bld: bld.add(ir.Transparency(v["normal_falloff"], v["refraction_index"],
                                                                    span=sp)),
    "volume": lambda v, pts, sp, bld: bld.add(ir.Volume(v["diffusion"], *v["color"], span=sp)),
    "view": lambda v, pts, sp, bld: bld.add(ir.View(span=sp)),
    "geometry": lambda v, pts, sp, bld: bld.add(ir.Geometry(v["layer_r"], v["layer_g"], v["layer_b"], span=sp)),
    "texture": lambda v, pts, sp, bld: bld.add(ir.Texture(_node(v, "bitmap"), v["layer_r"], v["layer_g"],
                                                          v["layer_b"], v["filtered"], v["mapping"], span=sp)),
    "noise": lambda v, pts, sp, bld: bld.add(ir.Noise(ir.NoiseType(v["type"]), v["mapping"], span=sp)),
    "mix": lambda v, pts, sp, bld: bld.add(ir.Blender(BT.FADE, v["b"], v["a"], v["t"], span=sp)),
    "fade": lambda v, pts, sp, bld: bld.add(ir.Blender(BT.FADE, v["data_a"], v["data_b"], v["control"], span=sp)),
    "min": _limited("min"),
    "max": _limited("max"),
    "abs": _abs,
    "saturate": _saturate,
    "remap": _remap,
    "clamp": _clamp,
    "matrix": lambda v, pts, sp, bld: bld.add(ir.Matrix(v["matrix"], v["data"], span=sp)),
    "ramp": lambda v, pts, sp, bld: bld.add(ir.Ramp(ir.RampType(v["type"]), ir.RampChannel(v["channel"]),
                                                    v["mapping"], pts, span=sp)),
    "animation": lambda v, pts, sp, bld: bld.add(ir.Animation(v["label"], span=sp)),
    "alternative": lambda v, pts, sp, bld: bld.add(ir.Alternative(v["a"], v["b"], span=sp)),
}


def constants_problem(func: str, v: dict) -> Optional[str]:
    """Why a call's constants are ones it cannot lower (an E107 message), or None."""
    if func == "remap" and any(a == b for a, b in zip(v["from_low"], v["from_high"])):
        return "remap()'s from_low and from_high must differ in every channel"
    if func == "remap" and not all(map(math.isfinite, sum(_remap_affine(
            v["from_low"], v["from_high"], v["to_low"], v["to_high"]), ()))):
        return ("remap()'s scale, (to_high - to_low) / (from_high - from_low), and its offset must be "
                "finite numbers in every channel")
    if func == "mod" and any(y == 0.0 or not math.isfinite(y) for y in v["y"]):
        return "mod()'s y must be a finite constant other than 0 in every channel"
    if func == "smoothstep" and any(a == b for a, b in zip(v["edge0"], v["edge1"])):
        return "smoothstep()'s edge0 and edge1 must differ in every channel"
    for name in ("edge", "edge0", "edge1", "exponent"):
        vals = v.get(name)
        vals = (vals,) if isinstance(vals, float) else vals
        if vals is not None and not all(math.isfinite(c) for c in vals):
            return f"{func}()'s {name} must be finite"
    return None


def neutral_value(p: Param):
    """A value for parameter ``p`` that no check objects to, where its
    argument failed or is missing (its error is reported)."""
    if p.kind.startswith("enum:"):
        words = ENUM_WORDS[p.kind[5:]]
        return words[p.default] if p.default is not REQUIRED else next(iter(words.values()))
    if p.default is not REQUIRED and p.default is not None:
        return p.default
    return {"num": 0.0, "const": (0.0, 0.0, 0.0), "hex": (0.0, 0.0, 0.0), "str": "", "bool": True, "node": 0,
            "list16": ir.IDENTITY16, "sig": ("const", (0.0, 0.0, 0.0))}.get(p.kind)


def _diagonal(d: tuple) -> tuple:
    return (d[0], 0.0, 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, 0.0, d[2], 0.0, 0.0, 0.0, 0.0, 1.0)


def _remap_affine(a: tuple, b: tuple, c: tuple, d: tuple) -> tuple:
    """(scale, offset) per channel of x -> c + (x - a) (d - c) / (b - a); a
    channel whose a == b (reported) scales by 0."""
    scale = tuple((dd - cc) / (bb - aa) if bb != aa else 0.0 for aa, bb, cc, dd in zip(a, b, c, d))
    return scale, tuple(cc - aa * s for aa, cc, s in zip(a, c, scale))


def _call_constants(func: str, v: dict) -> tuple:
    """Per channel, the constants a ramp-lowered call's curve takes."""
    if func in ("pow",):
        return ((v["exponent"],),) * 3
    if func == "mod":
        return tuple((y,) for y in v["y"])
    if func == "step":
        return tuple((e,) for e in v["edge"])
    if func == "smoothstep":
        return tuple(zip(v["edge0"], v["edge1"]))
    return ((),) * 3


def _constant_of(frags: dict, root: int):
    """The value of ``root`` in a scratch graph where all it reads is constant, else None."""
    values: dict = {}
    order = dependencies_first([root] if root in frags else [],
                               lambda i: [r for r in ir.links(frags[i]) if r in frags])
    for i in order:
        val = constant_value(frags[i], values)
        if val is None:
            return None
        values[i] = val
    return values.get(root)
