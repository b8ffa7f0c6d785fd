"""The one table of fragment meanings: per fragment type, which links it
reads, whether its value depends on the surface, and its value against an
``xp`` namespace.  The constant folder, the evaluator and the GLSL writer all
look fragments up here, so they cannot disagree."""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable, Optional

from matc.ir.fragments import Fragment, FragmentType, link_fields
from matc.semantics import arithmetic, lighting, noise, ramp, surface
from matc.semantics.alternative import alternative_reads, alternative_value
from matc.semantics.xp import BLACK, SCALAR


@functools.lru_cache(maxsize=None)
def _link_fields(cls) -> tuple:
    return link_fields(cls)


def _every_link(frag, fid=None, context=None) -> tuple:
    return _link_fields(type(frag))


@dataclass(frozen=True)
class Meaning:
    """What one fragment type means."""
    #: (xp, frag, inputs) -> triple; ``inputs`` maps each field that ``reads``
    #: names to its input's triple (an unlinked one reads black)
    value: Optional[Callable]
    #: the value reads the surface or the scene, so it is never constant
    surface_dependent: bool
    #: (frag, fid, context) -> the link fields the value reads (context None:
    #: before a renderer chose, every field that may be read)
    reads: Callable = _every_link
    #: the folder computes it for constant inputs (noise of a constant is
    #: constant too, but the folder leaves it to the evaluator)
    folds: bool = True
    #: (frag, fid, context) -> keyword arguments of ``value`` that the bake
    #: context gives besides the links (noise: how it tiles the bake plane)
    scene_args: Optional[Callable] = None

    @property
    def constant(self) -> bool:
        return not self.surface_dependent and self.folds and self.value is not None


def _blender_reads(frag, fid=None, context=None):
    return arithmetic.blender_reads(frag)


def _matrix_reads(frag, fid=None, context=None):
    return arithmetic.matrix_reads(frag)


MEANINGS: dict[FragmentType, Meaning] = {
    FragmentType.COLOR: Meaning(arithmetic.color_value, False),
    FragmentType.LIGHT: Meaning(lighting.light_value, True),
    FragmentType.REFLECTION: Meaning(lighting.reflection_value, True),
    FragmentType.TRANSPARENCY: Meaning(lighting.transparency_value, True),
    FragmentType.VOLUME: Meaning(lighting.volume_value, True),
    FragmentType.VIEW: Meaning(surface.view_value, True),
    FragmentType.GEOMETRY: Meaning(surface.geometry_value, True),
    FragmentType.TEXTURE: Meaning(surface.texture_value, True),
    FragmentType.NOISE: Meaning(noise.noise_value, False, folds=False, scene_args=noise.tiling_of),
    FragmentType.BLENDER: Meaning(arithmetic.blender_value, False, _blender_reads),
    FragmentType.CLAMP: Meaning(arithmetic.clamp_value, False),
    FragmentType.MATRIX: Meaning(arithmetic.matrix_value, False, _matrix_reads),
    FragmentType.RAMP: Meaning(ramp.ramp_value, False),
    FragmentType.ANIMATION: Meaning(surface.animation_value, True),
    # Which path is taken is the renderer's (or the scene file's) choice: not constant.
    FragmentType.ALTERNATIVE: Meaning(alternative_value, True, alternative_reads),
    FragmentType.OUTPUT: Meaning(None, True, lambda frag, fid=None, context=None: ()),
}


def read_fields(frag: Fragment, fid: Optional[int] = None, context=None) -> tuple:
    """The link fields whose values ``frag``'s value depends on (under ``context``)."""
    return MEANINGS[frag.TYPE].reads(frag, fid, context)


def read_links(frag: Fragment, fid: Optional[int] = None, context=None) -> list[int]:
    """The fragments ``frag``'s value depends on (under ``context``): the ids in
    its read fields, unset links left out (they read as black)."""
    return [r for r in (getattr(frag, n) for n in read_fields(frag, fid, context)) if r is not None]


def value(xp, frag: Fragment, link_value: Callable, fid: Optional[int] = None, context=None):
    """``frag``'s value in namespace ``xp``; ``link_value(id)`` gives an input's triple."""
    inputs = {}
    for name in read_fields(frag, fid, context):
        ref = getattr(frag, name)
        inputs[name] = BLACK if ref is None else link_value(ref)
    meaning = MEANINGS[frag.TYPE]
    extra = meaning.scene_args(frag, fid, context) if meaning.scene_args else {}
    return meaning.value(xp, frag, inputs, **extra)


def constant_value(frag: Fragment, input_values: dict) -> Optional[tuple]:
    """The fragment's value when all its inputs are the constants in
    ``input_values`` (id -> triple), or None when it cannot be known."""
    if not MEANINGS[frag.TYPE].constant:
        return None
    return tuple(float(x) for x in value(SCALAR, frag, lambda ref: input_values.get(ref, BLACK)))
