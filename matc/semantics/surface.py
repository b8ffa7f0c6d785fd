"""View, geometry, texture and animation: values the surface or the scene
hands in, read through the namespace.

A geometry channel whose layer name is empty is 0.  A texture looks its
bitmap up (matc.semantics.bitmap) at the mapping's (x, y) = (u, v); which
image channel a layer name reads is the namespace's ``bitmap(frag)`` to
resolve (the evaluator knows the image, a shader knows only its RGBA
sampler).
"""
from __future__ import annotations

from matc.ir.fragments import Animation, Geometry, Texture, View
from matc.semantics.bitmap import lookup
from matc.semantics.xp import BLACK


def view_value(xp, frag: View, inputs):
    return xp.surface("view")


def geometry_value(xp, frag: Geometry, inputs):
    return tuple(xp.layer(name, i) if name else xp.const(0.0)
                 for i, name in enumerate((frag.layer_r, frag.layer_g, frag.layer_b)))


def texture_value(xp, frag: Texture, inputs):
    m = inputs.get("mapping", BLACK)
    image, channels = xp.bitmap(frag)
    return lookup(xp, image, channels, m[0], m[1], bool(frag.filtered), clamp_v=False)


def animation_value(xp, frag: Animation, inputs):
    return xp.animation(frag.label)
