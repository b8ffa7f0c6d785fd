"""HLSL and MSL: the SPIR-V module translated by SPIRV-Cross, so that one
printer (the GLSL one, over the one semantics) makes every language and the
translation is a tool's, checked by glslang's HLSL front end.

For the ``function`` form the translation of the harness (spirv.harness) is
cut back to what a person pastes: the top-level declarations that mention the
harness or SPIRV-Cross's entry-point scaffolding are dropped, the scene block's
members get their GLSL names back (SPIRV-Cross prefixes them with an id) and
matc_exact's zero buffer a name (HLSL ``MatcExact``, MSL ``matc_exact_buffer``), the
registers are left to the engine, and HLSL gains the ``<name>_float`` form
Unity's Custom Function node calls."""
from __future__ import annotations

import re

from matc.backends.glsl.vulkan import EXACT_BLOCK
from matc.backends.shaders.spirv import HARNESS
from matc.backends.shaders.tools import run

HLSL_MODELS = ("5.0", "6.0")
MSL_VERSION = "2.0"
#: identifiers only the harness and SPIRV-Cross's entry point hold
_SCAFFOLD = re.compile(rf"\b({HARNESS}\w*|SPIRV_Cross_\w+|frag_main|main0\w*|gl_FrontFacing)\b")
_HLSL_TYPES = {"vec2": "float2", "vec3": "float3"}


def translate(spv: bytes, language: str, target: str, hlsl_model: str = "5.0") -> str:
    """SPIRV-Cross's HLSL (shader model ``hlsl_model``) or MSL (Metal 2) for ``spv``."""
    if language == "hlsl":
        args = ["--hlsl", "--shader-model", hlsl_model.replace(".", "")]
    else:
        args = ["--msl", "--msl-version", "20000"]
    return name_tables(run("spirv-cross", target, ["in.spv", *args, "--output", "out.txt"], {"in.spv": spv},
                           output="out.txt").decode("utf-8"))


def top_level(text: str) -> list[str]:
    """``text`` cut into its top-level declarations (brace depth 0), each with
    the lines (comments, attributes) that lead up to it."""
    chunks, cur, depth = [], [], 0
    for line in text.splitlines():
        if not cur and not line.strip():
            continue
        cur.append(line)
        depth += line.count("{") - line.count("}")
        s = line.strip()
        if depth == 0 and (s.endswith(";") or s.endswith("}")) and not s.startswith("#"):
            chunks.append("\n".join(cur))
            cur = []
    if cur:
        chunks.append("\n".join(cur))
    return chunks


#: an integer table SPIRV-Cross declares, named by its id: HLSL's static const, MSL's spvUnsafeArray
_TABLE = re.compile(r"^(?:static const int|constant spvUnsafeArray<int, \d+>) (_\d+)\b[^=\n]*= [^{\n]*\{([^}]*)\}",
                    re.M)


def name_tables(text: str) -> str:
    """The noise tables under their GLSL names again (glslang keeps no name
    for a constant array; SPIRV-Cross calls it by its id), told by content."""
    from matc.backends.glsl.library import int_tables
    by_values = {values: name for name, values in int_tables().items()}
    renames: dict = {}          # id -> name, each name given once and only where the text has none
    for ident, body in _TABLE.findall(text):
        name = by_values.get(tuple(int(v) for v in body.replace(" ", "").split(",") if v))
        if name is not None and name not in renames.values() \
                and (name not in text or not re.search(rf"\b{name}\b", text)):
            renames.setdefault(ident, name)
    # one pass over the text for every id (a pass an id cost ~5 ms of a 90 KB translation),
    # matching the renamed ids only (a call back at each of SPIRV-Cross's ids was most of it)
    if not renames:
        return text
    return re.sub(rf"\b(?:{'|'.join(map(re.escape, renames))})\b", lambda m: renames[m[0]], text)


def _rename_scene_hlsl(text: str) -> str:
    # cbuffer MatcScene { int _1119_matc_light_count : packoffset(c0); ... }: HLSL's
    # cbuffer members are globals, so the GLSL names are free
    # (one pass for them all, not one a member: each pass read the whole translation)
    text = re.sub(r"\b_\d+_(matc_\w+)\b", r"\1", text)
    # matc_exact's zero (glsl.vulkan.exact_zero): its buffer under its block's name, not an id
    for ident in set(re.findall(r"\bByteAddressBuffer (_\d+)\b", text)):
        text = re.sub(rf"\b{ident}\b", EXACT_BLOCK, text)
    return re.sub(r"\s*:\s*register\([^)]*\)", "", text)


def _rename_scene_msl(text: str) -> str:
    for ident in set(re.findall(r"constant MatcScene& (\w+)", text)):
        text = re.sub(rf"\b{ident}\b", "matc_scene", text)
    for ident in set(re.findall(rf"device {EXACT_BLOCK}& (\w+)", text)):
        text = re.sub(rf"\b{ident}\b", "matc_exact_buffer", text)
    return re.sub(r"\s*\[\[(buffer|texture|sampler)\(\d+\)\]\]", "", text)


def unity_form(function: dict) -> str:
    """``void <name>_float(..., out float3 color)``: what Unity's Custom Function
    node (File mode, name ``<name>``, precision float) calls."""
    params = function["parameters"]
    args = ", ".join(f"{_HLSL_TYPES[p['type']]} {p['name']}" for p in params)
    call = ", ".join(p["name"] for p in params)
    return (f"// Unity Shader Graph Custom Function node (File mode): name {function['name']}\n"
            f"void {function['name']}_float({args}, out float3 color)\n{{\n"
            f"    color = {function['name']}({call});\n}}\n")


def paste_form(text: str, language: str, function: dict) -> str:
    """SPIRV-Cross's translation of the harness, as the function to paste."""
    kept = [c for c in top_level(text) if not _SCAFFOLD.search(c)]
    body = "\n\n".join(kept) + "\n"
    if language == "hlsl":
        return _rename_scene_hlsl(body) + "\n" + unity_form(function)
    return _rename_scene_msl(body)
