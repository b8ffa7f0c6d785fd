"""The one table of fragment meanings: per fragment type, which links it
reads and needs, whether its value depends on the surface, its value against
an ``xp`` namespace, and the facts that follow from that value (which exact
identities bypass it, in which inputs it is affine, what it reads from the
scene).  The constant folder, the evaluator, the GLSL writer, the validator,
the decompiler and the map planner all look fragments up here, so they
cannot disagree."""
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


def _nothing(*args):
    return ()


def _no_identity(frag, constant) -> None:
    return None


def _never_affine(frag, varying) -> bool:
    return False


def _always_affine(frag, varying) -> bool:
    return True


def _data(frag) -> tuple:
    return ("data",)


def _mapping(frag) -> tuple:
    return ("mapping",)


def _geometry_layers(frag) -> tuple:
    return tuple(n for n in (frag.layer_r, frag.layer_g, frag.layer_b) if n)


def _bitmap_node(frag) -> Optional[int]:
    return frag.bitmap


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
    #: frag -> the link fields that must be linked (E210: the value reads them,
    #: and the language cannot leave them out)
    required: Callable = _nothing
    #: (frag, constant) -> the link field whose value the fragment's is, bit
    #: for bit and for every input, given ``constant(ref)`` (a link's triple
    #: or None); None where no exact identity holds
    identity: Callable = _no_identity
    #: (frag, varying) -> whether the value is an affine function of the
    #: link fields named in ``varying``, the other inputs held fixed
    affine: Callable = _never_affine
    #: the value is light reaching the surface (a lit colour is a sum of
    #: products with these; an albedo map replaces them by constants)
    lighting: bool = False
    #: the value reads the scene's environment (so its image must be usable)
    reads_environment: bool = False
    #: frag -> the geometry layers it reads from the bake context or scene
    #: (E700 where one lacks them); for a texture, its bitmap node
    layers: Callable = _nothing
    bitmap: Callable = lambda frag: None
    #: the lobe of a physically based surface a lighting fragment stands for
    #: ("diffuse", "specular", "transmission"): matc.run.pbr derives the
    #: metallic, roughness, transmission and ior maps from each lobe's weight
    lobe: Optional[str] = None
    #: frag -> (roughness, index of refraction or None) of its lobe
    #: (matc.semantics.lighting.lobe_shape); None for a diffuse lobe
    lobe_shape: Callable = lambda frag: None

    @property
    def constant(self) -> bool:
        return not self.surface_dependent and self.folds and self.value is not None


def _blender_reads(frag, fid=None, context=None):
    return arithmetic.blender_reads(frag)


def _matrix_reads(frag, fid=None, context=None):
    return arithmetic.matrix_reads(frag)


_DIFFUSE = dict(lighting=True, lobe="diffuse")
_ENV_DIFFUSE = dict(lighting=True, reads_environment=True, lobe="diffuse")
_SPECULAR = dict(lighting=True, reads_environment=True, lobe="specular", lobe_shape=lighting.lobe_shape)
_TRANSMISSION = dict(lighting=True, reads_environment=True, lobe="transmission", lobe_shape=lighting.lobe_shape)

MEANINGS: dict[FragmentType, Meaning] = {
    FragmentType.COLOR: Meaning(arithmetic.color_value, False),
    FragmentType.LIGHT: Meaning(lighting.light_value, True, **_ENV_DIFFUSE),
    FragmentType.REFLECTION: Meaning(lighting.reflection_value, True, **_SPECULAR),
    FragmentType.TRANSPARENCY: Meaning(lighting.transparency_value, True, **_TRANSMISSION),
    FragmentType.VOLUME: Meaning(lighting.volume_value, True, **_DIFFUSE),
    FragmentType.VIEW: Meaning(surface.view_value, True),
    FragmentType.GEOMETRY: Meaning(surface.geometry_value, True, layers=_geometry_layers),
    FragmentType.TEXTURE: Meaning(surface.texture_value, True, required=_mapping, bitmap=_bitmap_node),
    FragmentType.NOISE: Meaning(noise.noise_value, False, folds=False, scene_args=noise.tiling_of,
                                required=_mapping),
    FragmentType.BLENDER: Meaning(arithmetic.blender_value, False, _blender_reads,
                                  required=arithmetic.blender_reads, identity=arithmetic.blender_identity,
                                  affine=arithmetic.blender_affine),
    FragmentType.CLAMP: Meaning(arithmetic.clamp_value, False, required=_data,
                                identity=arithmetic.clamp_identity),
    FragmentType.MATRIX: Meaning(arithmetic.matrix_value, False, _matrix_reads, required=_data,
                                 identity=arithmetic.matrix_identity, affine=_always_affine),
    FragmentType.RAMP: Meaning(ramp.ramp_value, False, required=_mapping),
    FragmentType.ANIMATION: Meaning(surface.animation_value, True),
    # Which path is taken is the renderer's (or the scene file's) choice: not
    # constant.  It is the path it takes, so affine in it.
    FragmentType.ALTERNATIVE: Meaning(alternative_value, True, alternative_reads, affine=_always_affine),
    FragmentType.OUTPUT: Meaning(None, True, _nothing),
}


#: What a value that is no fragment means (an invalid graph, which the
#: validator reports): nothing, so the checks that ask stay robust.
_NO_MEANING = Meaning(None, True, _nothing)


def meaning(frag) -> Meaning:
    """``frag``'s entry of the table (_NO_MEANING for what is no fragment)."""
    return MEANINGS.get(getattr(frag, "TYPE", None), _NO_MEANING) if isinstance(frag, Fragment) else _NO_MEANING


def required_links(frag: Fragment) -> tuple:
    """The link fields ``frag`` must have linked (E210)."""
    return meaning(frag).required(frag)


def identity_input(frag: Fragment, constant: Callable) -> Optional[int]:
    """The input ``frag`` equals bit for bit, given ``constant(ref)`` (a
    link's constant triple or None), or None."""
    name = meaning(frag).identity(frag, constant)
    return None if name is None else getattr(frag, name)


def affine_in(frag: Fragment, varying) -> bool:
    """Whether ``frag``'s value is affine in the link fields ``varying``."""
    return meaning(frag).affine(frag, varying)


def geometry_layers(frag: Fragment) -> tuple:
    """The geometry layers ``frag`` reads (empty names read 0, not a layer)."""
    return meaning(frag).layers(frag)


def bitmap_node(frag: Fragment) -> Optional[int]:
    """The bitmap node ``frag`` looks up (a texture's, NO_NODE when it names
    none, which the validator reports); None for the other types."""
    return meaning(frag).bitmap(frag)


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
