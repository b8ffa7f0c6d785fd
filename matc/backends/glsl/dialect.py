"""How the recording namespace spells what it prints, in GLSL.

The recording (``record.Recorder``) decides what is computed and in which
order; a dialect only says how one language writes it: a local, a literal, a
choice, a conversion, a uniform, a texel fetch.  matc.backends.wgsl's dialect
is the second one: the same recording printed as WGSL.

Where a language's ``precise`` cannot be relied on (WGSL has none; naga,
wgpu's SPIR-V reader, drops SPIR-V's NoContraction, so Vulkan GLSL run
through wgpu loses it), the dialect pins the rounding itself: ``exact`` names
the function adding an opaque zero to a value's bits, and ``pins`` is the one
decision of where it goes, which every such dialect (WGSL, Vulkan GLSL) reads.
"""
from __future__ import annotations

from matc.backends.glsl.literals import float32_bits, float_literal, vec3_literal

#: per kind of value: the GLSL declaration of its locals, and their names' prefix
_LOCALS = {"float": ("MATC_PRECISE float", "s"), "int": ("int", "i"), "bool": ("bool", "b"),
           "vec4": ("MATC_PRECISE vec4", "f"), "vec3": ("MATC_PRECISE vec3", "t")}


def pins(op: str, a, b) -> tuple[bool, bool, bool]:
    """(pin ``a``, pin ``b``, pin the result) of float ``a op b`` (record.Expr)
    where the driver may rewrite unmarked arithmetic (Mesa: a*b + c into a
    fused multiply-add, a*b + a*c into a*(b + c), (x + 0.5) + 0.25 into x +
    0.75, x - x into 0, x * 0 into 0).  The result of a product, and of an
    operation on a literal, is pinned, so no rewrite spans two operations; so
    are a zero operand and the second of two equal ones, so that none sees
    x - x or x * 0 either, and an unpinned sum a literal is added to or
    taken from (Mesa moved the literal into it, once nothing else used the
    sum: (x - y) + 1.0, an ulp off; the wgpu engine's fixed environment kind
    left a reflection's sum that one use)."""
    literal = a.value is not None or b.value is not None
    into = op in "+-"
    return (a.value == 0.0 or (into and b.value is not None and getattr(a, "sum", False)),
            b.value == 0.0 or a.text == b.text or (into and a.value is not None and getattr(b, "sum", False)),
            op == "*" or literal)


class Glsl:
    """GLSL text for the recording namespace."""
    name = "GLSL"
    vec3_type = "vec3"
    #: the function pinning a value's rounding (see pins), or "" where the
    #: language's ``precise`` is all the driver needs to be told (OpenGL)
    exact = ""
    #: a chain of choices (a ramp's segment and look-ups) as one assignment
    #: per choice rather than one nested ``c0 ? v0 : c1 ? v1 : ...``: GLSL's
    #: ``?:`` evaluates one side only, so glslang (and Mesa) give each nested
    #: one a branch of its own; SPIRV-Cross then wrote leather's HLSL as 612 KB
    #: of nested ifs.  ``v = c ? k : v`` of plain operands is one select.
    chain_statements = True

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

    def count_loop(self, i: str, bound: str) -> tuple[list, list]:
        """(the lines opening, the lines closing) a loop over ``i`` from 0
        while ``bound`` (an expression of ``i``) holds; the body goes one
        level deeper than the loop, inside the opening's last brace."""
        return [f"for (int {i} = 0; {bound}; {i}++) {{"], ["}"]

    # -- expressions ---------------------------------------------------------
    def arithmetic(self, op: str, a, b) -> tuple[str, str]:
        """(the text of float ``a op b``, a helper it needs; ``a`` and ``b``
        are record.Expr): OpenGL GLSL's locals are ``precise``, which is all the
        driver needs to be told; elsewhere through ``exact`` where pins says."""
        if not self.exact:
            return f"{a.text} {op} {b.text}", ""
        pin_a, pin_b, pin_result = pins(op, a, b)
        left, right = (f"{self.exact}({e.text})" if pin else e.text for e, pin in ((a, pin_a), (b, pin_b)))
        text = f"{left} {op} {right}"
        if pin_result:
            return f"{self.exact}({text})", "classify"
        return text, "classify" if pin_a or pin_b else ""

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
        """Pinned where the text pins (``exact``): a driver seeing 1 / sqrt(x)
        takes its approximate inverse square root."""
        return ("matc_sqrt", "classify") if self.exact else ("sqrt", "")

    def isnan(self) -> tuple[str, str]:
        """(the function, the library helper defining it, or "" for a built-in):
        where the text pins, the bits are looked at (x != x may be folded to
        false under fast-math)."""
        return ("matc_isnan", "classify") if self.exact else ("isnan", "")

    def isfinite(self, x: str) -> tuple[str, str]:
        if self.exact:
            return f"!(matc_isnan({x}) || matc_isinf({x}))", "classify"
        return f"!(isnan({x}) || isinf({x}))", ""

    def uniform(self, name: str) -> str:
        """How code reads the uniform ``name``."""
        return name

    def texture_size(self, sampler: str, axis: str) -> str:
        return f"textureSize({sampler}, 0).{axis}"

    def texel_fetch(self, sampler: str, column: str, row: str) -> str:
        return f"texelFetch({sampler}, ivec2({column}, {row}), 0)"


GLSL = Glsl()


def vulkan_literal(f: float) -> str:
    """float32 ``f`` as the Vulkan dialect writes it: the GLSL literal, but NaN
    and the infinities through ``matc_f32`` (classify.glsl), WGSL's decision:
    no constant may hold them.  naga refuses a NaN constant, and glslang's
    HLSL front end folds SPIRV-Cross's asfloat(0x7fc00000u) into one."""
    text = float_literal(f)
    bits = float32_bits(f)
    if text.startswith("uintBitsToFloat") and (bits >> 23) & 0xFF == 0xFF:
        return f"matc_f32(0x{bits:08x}u)"
    return text


class VulkanGlsl(Glsl):
    """GLSL for Vulkan (--target glsl-vulkan, hence spirv, hlsl, msl): naga,
    wgpu's SPIR-V reader, drops NoContraction, so ``precise`` alone is not
    kept, and the text pins what WGSL's does (classify.glsl: matc_exact adds
    ``matc_exact_zero``, a read-only storage buffer's, to a value's bits)."""
    name = "GLSL (Vulkan)"
    exact = "matc_exact"

    def float_literal(self, f: float) -> str:
        return vulkan_literal(f)

    def vec3_literal(self, values) -> str:
        parts = [vulkan_literal(c) for c in values]
        return f"vec3({parts[0]})" if parts[0] == parts[1] == parts[2] else f"vec3({', '.join(parts)})"

    def library(self) -> dict:
        from matc.backends.glsl.library import vulkan_helpers
        return vulkan_helpers()


VULKAN = VulkanGlsl()
