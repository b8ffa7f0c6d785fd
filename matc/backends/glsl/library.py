"""The GLSL library: the helper functions a shader may call, one file each in
``lib/`` (package data, checked one by one by glslangValidator), plus the
noise tables, which are written from matc.semantics.noise_tables.

A file may start with ``// needs: a b``: the helpers it calls, which are
emitted before it.  Helpers spell out what GLSL's built-ins leave open (``min``
with NaN, the sign of zero) and what compilers fold wrongly (``x / 0.0``), and
hold the environment's atan2 and asin kernels and the lattice walks of noise.
"""
from __future__ import annotations

import functools
import re

from importlib import resources
from typing import NamedTuple

from matc.backends.glsl.literals import float_literal
from matc.semantics import noise_tables as nt

#: every helper, in emission order (each after those it needs)
ORDER = ("noise_tables", "divide", "minimum", "maximum", "relu", "trig", "noise", "perlin", "point",
         "noise_at")


class Helper(NamedTuple):
    code: str
    needs: tuple = ()


def _int_array(name: str, values, storage: str) -> str:
    rows = [", ".join(str(v) for v in values[i:i + 16]) for i in range(0, len(values), 16)]
    body = ",\n    ".join(rows)
    return f"{storage}int {name}[{len(values)}] = int[{len(values)}](\n    {body});\n"


def int_tables() -> dict[str, tuple]:
    """The integer tables of matc.semantics.noise_tables, by their GLSL names."""
    return {"matc_perm": tuple(nt.PERM), "matc_grad": tuple(c for g in nt.GRADIENTS for c in g),
            "matc_point_salt": (*nt.POINT_JITTER_SALT, nt.POINT_VALUE_SALT)}


@functools.lru_cache(maxsize=None)
def noise_tables(private: bool = False) -> str:
    """The tables of matc.semantics.noise_tables as GLSL constants; the
    integer arrays, with ``private``, as global variables that nothing writes
    (the Vulkan dialect's: glslang copies a const array into a function
    variable at every index with a variable, 256 stores that LLVM, lavapipe's
    compiler, took 11 s of CPU to compile for marble; a Private variable is
    indexed in place, as WGSL's var<private> is)."""
    assert nt.PERIOD == len(nt.PERM) == 256, "the GLSL noise masks with & 255"
    tables = int_tables()
    salts = tables["matc_point_salt"]
    storage = "" if private else "const "
    return ("// Noise tables: matc.semantics.noise_tables (Perlin's improved-noise permutation and "
            "gradients).\n"
            + _int_array("matc_perm", tables["matc_perm"], storage)
            + _int_array("matc_grad", tables["matc_grad"], storage)
            + f"const float matc_period = {float_literal(float(nt.PERIOD))};\n"
            + f"{storage}int matc_point_salt[4] = int[4]({', '.join(str(s) for s in salts)});\n"
            + f"const float matc_point_jitter_scale = {float_literal(nt.POINT_JITTER_SCALE)};\n"
            + f"const float matc_point_value_scale = {float_literal(nt.POINT_VALUE_SCALE)};\n")


def library_file(name: str) -> str:
    """The text of ``lib/<name>.glsl``."""
    return resources.files("matc.backends.glsl").joinpath("lib", f"{name}.glsl").read_text("utf-8")


def parse_helper(text: str) -> Helper:
    """A library file's text: its ``// needs:`` line, if any, and its code."""
    first, _, rest = text.partition("\n")
    if first.startswith("// needs:"):
        return Helper(rest, tuple(first.split(":", 1)[1].split()))
    return Helper(text)


_HELPERS: dict[str, Helper] = {}
_VULKAN_HELPERS: dict[str, Helper] = {}
#: the Vulkan dialect's helpers (dialect.VulkanGlsl): classify first, then ORDER
VULKAN_ORDER = ("classify", *ORDER)
#: the helpers whose arithmetic the Vulkan dialect pins: their own files in lib/vulkan/
VULKAN_OWN = ("classify", "divide", "trig", "noise", "perlin", "point")
_CLASS_TESTS = re.compile(r"\bis(nan|inf)\(")
#: NaN and the infinities as constants, which the Vulkan dialect makes at run time (matc_f32)
_NON_FINITE = re.compile(r"\buintBitsToFloat\((0x[7f]f[8c]00000u)\)")


def _vulkan_helper(name: str) -> Helper:
    """A helper as the Vulkan dialect emits it: its own file where it pins
    arithmetic, else the OpenGL one testing classes by their bits
    (classify's matc_isnan and matc_isinf, overloaded as isnan and isinf are)
    and making NaN and the infinities by matc_f32."""
    if name == "noise_tables":
        return Helper(noise_tables(private=True))
    if name in VULKAN_OWN:
        return parse_helper(library_file(f"vulkan/{name}"))
    helper = parse_helper(library_file(name))
    code = _NON_FINITE.sub(r"matc_f32(\1)", _CLASS_TESTS.sub(r"matc_is\1(", helper.code))
    return Helper(code, ("classify", *helper.needs) if code != helper.code else helper.needs)


def vulkan_helpers() -> dict[str, Helper]:
    """Every helper of the Vulkan dialect by name, in emission order."""
    if not _VULKAN_HELPERS:
        for name in VULKAN_ORDER:
            _VULKAN_HELPERS[name] = _vulkan_helper(name)
    return _VULKAN_HELPERS


def helpers() -> dict[str, Helper]:
    """Every helper by name, in emission order (read on first use)."""
    if not _HELPERS:
        for name in ORDER:
            _HELPERS[name] = Helper(noise_tables()) if name == "noise_tables" else parse_helper(library_file(name))
    return _HELPERS
