"""How the recording namespace spells what it prints, in GLSL.

The recording (``record.Recorder``) decides what is computed and in which
order; a dialect only says how one language writes it: a local, a literal, a
choice, a conversion, a uniform, a texel fetch.  matc.backends.wgsl's dialect
is the second one: the same recording printed as WGSL.
"""
from __future__ import annotations

from matc.backends.glsl.literals import float_literal, vec3_literal

#: per kind of value: the GLSL declaration of its locals, and their names' prefix
_LOCALS = {"float": ("MATC_PRECISE float", "s"), "int": ("int", "i"), "bool": ("bool", "b"),
           "vec4": ("MATC_PRECISE vec4", "f"), "vec3": ("MATC_PRECISE vec3", "t")}


class Glsl:
    """GLSL text for the recording namespace."""
    name = "GLSL"
    vec3_type = "vec3"

    def library(self) -> dict:
        from matc.backends.glsl.library import helpers
        return helpers()

    # -- statements ----------------------------------------------------------
    def prefix(self, kind: str) -> str:
        return _LOCALS[kind][1]

    def local(self, kind: str, name: str, text: str) -> str:
        """A local bound once to ``text``."""
        return f"{_LOCALS[kind][0]} {name} = {text};"

    def mutable(self, kind: str, name: str, init: str = "") -> str:
        """A local assigned again later (accumulators, a branch's result)."""
        return f"{_LOCALS[kind][0]} {name}" + (f" = {init};" if init else ";")

    def count_loop(self, i: str, bound: str) -> str:
        """``for`` over ``i`` from 0 while ``bound`` (an expression of ``i``) holds."""
        return f"for (int {i} = 0; {bound}; {i}++) {{"

    # -- expressions ---------------------------------------------------------
    def arithmetic(self, op: str, a, b) -> tuple[str, str]:
        """(the text of float ``a op b``, a helper it needs; ``a`` and ``b``
        are record.Expr): GLSL's locals are ``precise``, which is all the driver
        needs to be told."""
        return f"{a.text} {op} {b.text}", ""

    def float_literal(self, f: float) -> str:
        return float_literal(f)

    def vec3_literal(self, values) -> str:
        return vec3_literal(values)

    def vec3(self, texts) -> str:
        return f"vec3({', '.join(texts)})"

    def ivec3(self, texts) -> str:
        return f"ivec3({', '.join(texts)})"

    def select(self, cond: str, a: str, b: str) -> str:
        return f"{cond} ? {a} : {b}"

    def to_int(self) -> str:
        return "int"

    def to_float(self) -> str:
        return "float"

    def sqrt(self) -> tuple[str, str]:
        return "sqrt", ""

    def isnan(self) -> tuple[str, str]:
        """(the function, the library helper defining it, or "" for a built-in)."""
        return "isnan", ""

    def isfinite(self, x: str) -> tuple[str, str]:
        return f"!(isnan({x}) || isinf({x}))", ""

    def uniform(self, name: str) -> str:
        """How code reads the uniform ``name``."""
        return name

    def texture_size(self, sampler: str, axis: str) -> str:
        return f"textureSize({sampler}, 0).{axis}"

    def texel_fetch(self, sampler: str, column: str, row: str) -> str:
        return f"texelFetch({sampler}, ivec2({column}, {row}), 0)"


GLSL = Glsl()
