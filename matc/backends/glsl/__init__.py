"""The GLSL back-end: each output side of each material as a self-contained
GLSL function, plus the library helpers it calls (emitted once) and a
documented interface (``MatcSurface`` and the scene uniforms), also as JSON.

What a fragment computes is not written here: ``emit`` runs each fragment's
meaning (matc.semantics) in the recording namespace of ``record``, which
prints every operation, in the evaluator's order, as a ``MATC_PRECISE``
local, so a float32 GPU gets the float32 evaluator's answer.  What is here is
what is genuinely GLSL:

* ``literals``: float32 literals that round-trip exactly (NaN, inf, -0.0 and
  subnormals as ``uintBitsToFloat``);
* ``names``: identifiers and comments made from input names;
* ``scene``: the uniforms of lights, environment, bitmaps and animations;
* ``library``: the helpers in ``lib/*.glsl`` (IEEE division and min/max,
  bitmap and environment look-ups, the noise lattice walks) and the noise
  tables, written from matc.semantics.noise_tables;
* ``forms``: the four shader forms (``functions``, ``fragment``, ``compute``,
  ``points``) and the interface.  See matc-glsl(7).
"""
from matc.backends.glsl.forms import (COMPUTE_MIN_VERSION, FORMS, INTERFACE_SCHEMA, INTERFACE_VERSION,
                                      LOCAL_SIZE, SURFACE_MEMBERS, VERSIONS, GlslResult, bake_directions,
                                      emit_glsl, interface_json)
from matc.backends.glsl.literals import const_literal, float32_bits, float_literal, to_float32, vec3_literal
from matc.backends.glsl.names import (animation_uniform, bitmap_sampler, comment_text, function_name,
                                      layer_field, mangle)
from matc.backends.glsl.scene import BITMAP_COMPONENTS, ENV_KINDS, MAX_LIGHTS

__all__ = ["BITMAP_COMPONENTS", "COMPUTE_MIN_VERSION", "ENV_KINDS", "FORMS", "INTERFACE_SCHEMA",
           "INTERFACE_VERSION", "LOCAL_SIZE", "MAX_LIGHTS", "SURFACE_MEMBERS", "VERSIONS", "GlslResult",
           "animation_uniform", "bake_directions", "bitmap_sampler", "comment_text", "const_literal",
           "emit_glsl", "float32_bits", "float_literal", "function_name", "interface_json", "layer_field",
           "mangle", "to_float32", "vec3_literal"]
