"""The WGSL library: the helpers of matc.backends.glsl.library in WGSL, one
file each in ``lib/`` (package data), plus the noise tables, written from
matc.semantics.noise_tables.  ``classify`` (the bits of NaN and infinity, and
their tests) is emitted with every shader."""
from __future__ import annotations

from importlib import resources

from matc.backends.glsl.library import Helper, parse_helper
from matc.backends.wgsl.literals import wgsl_literal
from matc.semantics import noise_tables as nt

#: every helper, in emission order (each after those it needs)
ORDER = ("classify", "noise_tables", "divide", "minimum", "maximum", "relu", "trig", "noise", "perlin", "point",
         "noise_at")
ALWAYS = ("classify",)


def _int_array(name: str, values) -> str:
    rows = [", ".join(str(v) for v in values[i:i + 16]) for i in range(0, len(values), 16)]
    body = ",\n    ".join(rows)
    # private, not const: indexed at run time, a const array is copied into each function that reads it
    return f"var<private> {name}: array<i32, {len(values)}> = array<i32, {len(values)}>(\n    {body});\n"


def _packed_perm() -> str:
    """The permutation four entries a word (entry i: byte i & 3 of word i >> 2)
    and its reader.  lavapipe fills a private array again for every pass over
    a work group, before the first read: 64 words are a quarter of the stores
    of 256, and the shift and mask they add to each read cost less (the
    2048x2048 bench material's dispatch: ~0.86x the CPU time).  The same
    integers either way."""
    assert sorted(nt.PERM) == list(range(256)), "each entry a byte"
    words = [sum(nt.PERM[4 * w + b] << (8 * b) for b in range(4)) for w in range(64)]
    rows = [", ".join(f"0x{v:08x}u" for v in words[i:i + 8]) for i in range(0, 64, 8)]
    body = ",\n    ".join(rows)
    return ("// private, not const: indexed at run time, a const array is copied into each function that reads it\n"
            f"var<private> matc_perm4: array<u32, 64> = array<u32, 64>(\n    {body});\n\n"
            "// matc_perm[i & 255]: Perlin's permutation, the byte of its word.\n"
            "fn matc_perm(i: i32) -> i32\n{\n    let k = u32(i & 255);\n"
            "    return i32((matc_perm4[k >> 2u] >> ((k & 3u) * 8u)) & 255u);\n}\n")


def _gradient_words() -> str:
    """The gradients as three words, one an axis, two bits a gradient (its
    component + 1): matc_gradient reads a component with a shift and a mask
    where an array would be a load (lavapipe: each indexed table read is a
    gather, 24 of them in a Perlin noise; the same integers either way)."""
    assert len(nt.GRADIENTS) == 16 and all(c in (-1, 0, 1) for g in nt.GRADIENTS for c in g)
    out = ""
    for axis, name in enumerate("xyz"):
        word = sum((g[axis] + 1) << (2 * h) for h, g in enumerate(nt.GRADIENTS))
        out += f"const matc_grad_{name}: u32 = 0x{word:08x}u;\n"
    return out


def noise_tables() -> str:
    """The tables of matc.semantics.noise_tables as WGSL."""
    assert nt.PERIOD == len(nt.PERM) == 256, "the WGSL noise masks with & 255"
    salts = (*nt.POINT_JITTER_SALT, nt.POINT_VALUE_SALT)
    return ("// Noise tables: matc.semantics.noise_tables (Perlin's improved-noise permutation and "
            "gradients).\n"
            + _packed_perm()
            + _gradient_words()
            + f"const matc_period: f32 = {wgsl_literal(float(nt.PERIOD))};\n"
            + _int_array("matc_point_salt", salts)
            + f"const matc_point_jitter_scale: f32 = {wgsl_literal(nt.POINT_JITTER_SCALE)};\n"
            + f"const matc_point_value_scale: f32 = {wgsl_literal(nt.POINT_VALUE_SCALE)};\n")


def library_file(name: str) -> str:
    """The text of ``lib/<name>.wgsl``."""
    return resources.files("matc.backends.wgsl").joinpath("lib", f"{name}.wgsl").read_text("utf-8")


_HELPERS: dict[str, Helper] = {}


def helpers() -> dict[str, Helper]:
    """Every helper by name, in emission order (read on first use)."""
    if not _HELPERS:
        for name in ORDER:
            _HELPERS[name] = Helper(noise_tables()) if name == "noise_tables" else parse_helper(library_file(name))
    return _HELPERS
