"""The recording namespace's text in WGSL (matc.backends.glsl.dialect's
second language): the same operations in the same order, spelt for WebGPU.

What WGSL leaves open and how the text pins it (matc-compile(1), WGSL):

* constants: NaN and infinities are not allowed in WGSL constant expressions
  (a shader-creation error in some implementations), so they are the bit
  pattern passed through ``matc_f32``, a function (never constant-evaluated);
  -0.0 and subnormals are ``bitcast<f32>`` of their bits, exact;
* ``isnan``/``isinf`` do not exist in WGSL, and ``x != x`` may be folded to
  false under fast-math: ``matc_isnan`` and ``matc_isinf`` look at the bits;
* the choice ``c ? a : b`` is ``select(b, a, c)``: both sides are pure
  values, so evaluating both changes nothing;
* scene uniforms are the members of one struct in a read-only storage
  buffer (``matc_scene``), read as ``matc_scene.<name>``; bitmaps are ``texture_2d<f32>`` read by
  ``textureLoad`` (texels are fetched, never filtered).
"""
from __future__ import annotations

from matc.backends.glsl.dialect import Glsl
from matc.backends.wgsl.literals import wgsl_literal

#: per kind of value: its WGSL type and its locals' prefix (not GLSL's i and f: i32 and f16 would be
#: locals shadowing WGSL's types)
TYPES = {"float": ("f32", "s"), "int": ("i32", "k"), "bool": ("bool", "b"), "vec4": ("vec4<f32>", "q"),
         "vec3": ("vec3<f32>", "t")}

SCENE = "matc_scene"

#: scene uniforms a pipeline may fix (GLSL name -> the WGSL override): the text
#: reads them through matc_<member>(), the override where it is set (>= 0)
FIXED = {"matc_env_kind": "matc_fixed_env_kind", "matc_light_count": "matc_fixed_light_count"}


def scene_member(name: str) -> str:
    """The member of the scene struct holding the uniform ``name`` (its GLSL name)."""
    return name[len("matc_"):] if name.startswith("matc_") else name


class Wgsl(Glsl):
    """WGSL has no ``precise``: the text pins the rounding where
    dialect.pins says, through ``matc_exact``, which adds to a value's bits a
    zero read from a storage buffer, which no compiler can see through
    (lavapipe inlines uniform buffers' values into its shaders, and then
    would); sqrt and the classes of a float go through the library's bit
    tests (classify.wgsl)."""
    name = "WGSL"
    vec3_type = "vec3<f32>"
    exact = "matc_exact"
    chain_statements = False        # select() evaluates both sides: a nested one is no branch

    def library(self) -> dict:
        from matc.backends.wgsl.library import helpers
        return helpers()

    def prefix(self, kind: str) -> str:
        return TYPES[kind][1]

    def local(self, kind: str, name: str, text: str) -> str:
        return f"let {name}: {TYPES[kind][0]} = {text};"

    def mutable(self, kind: str, name: str, init: str = "") -> str:
        return f"var {name}: {TYPES[kind][0]}" + (f" = {init};" if init else ";")

    def count_loop(self, i: str, bound: str) -> tuple[list, list]:
        """The loop tested after its body, inside a test before the first
        pass: the same iterations as ``for``, but lavapipe masks SIMD lanes
        rather than branching, so a ``for`` ran its body once more than it
        iterated (the pass whose test every lane failed); here the last
        iteration leaves at once (the default scene's one light: one pass,
        not two; 2048x2048 bench material: ~0.9x the dispatch's CPU time)."""
        return ([f"var {i}: i32 = 0;", f"if ({bound}) {{ loop {{"],
                ["    continuing {", f"        {i}++;", f"        break if !({bound});", "    }", "} }"])

    def float_literal(self, f: float) -> str:
        return wgsl_literal(f)

    def vec3_literal(self, values) -> str:
        parts = [wgsl_literal(c) for c in values]
        if parts[0] == parts[1] == parts[2]:
            return f"vec3<f32>({parts[0]})"
        return f"vec3<f32>({', '.join(parts)})"

    def vec3(self, texts) -> str:
        return f"vec3<f32>({', '.join(texts)})"

    def ivec3(self, texts) -> str:
        return f"vec3<i32>({', '.join(texts)})"

    def select(self, cond: str, a: str, b: str) -> str:
        return f"select({b}, {a}, {cond})"

    def to_int(self) -> str:
        return "i32"

    def to_float(self) -> str:
        return "f32"

    def uniform(self, name: str) -> str:
        if name in FIXED:
            return f"matc_{scene_member(name)}()"
        return f"{SCENE}.{scene_member(name)}"

    def texture_size(self, sampler: str, axis: str) -> str:
        return f"i32(textureDimensions({sampler}, 0).{axis})"

    def texel_fetch(self, sampler: str, column: str, row: str) -> str:
        return f"textureLoad({sampler}, vec2<i32>({column}, {row}), 0)"


WGSL = Wgsl()
