"""The Vulkan dialect of the GLSL forms (``--target glsl-vulkan``): GLSL 4.50
as ``glslangValidator -V`` takes it.  Vulkan has no loose uniforms and no
initialisers, so the scene's values go into one std140 uniform block (set 0,
binding 0) whose layout, offsets and default values the interface gives; the
bitmaps and the environment image follow it in set 0 as sampled images
without a sampler (``texture2D``, GL_EXT_samplerless_texture_functions:
matc only fetches texels, and naga, wgpu's SPIR-V reader, takes no combined
image sampler); what a complete form writes (the compute form's
image, the points form's buffers) is set 1, and its few per-dispatch values
are push constants.  The block has no instance name, so the functions read
``matc_light_count`` and the rest exactly as in the OpenGL dialect.

Last in set 0, always there: ``matc_exact_zero``, the zero the dialect's
``matc_exact`` adds to values' bits (dialect.VulkanGlsl: naga, wgpu's SPIR-V
reader, drops NoContraction), alone in a read-only storage buffer, not in the
scene block: lavapipe inlines a uniform block's values into the shader it
compiles, and would then see through the pin, as it did WGSL's."""
from __future__ import annotations

SCENE_BLOCK = "MatcScene"
SCENE_SET, SCENE_BINDING = 0, 0
OUTPUT_SET = 1
EXACT_BLOCK, EXACT_ZERO = "MatcExact", "matc_exact_zero"

#: std140 (base alignment, size) of each non-opaque uniform type
_STD140 = {"int": (4, 4), "uint": (4, 4), "vec3": (16, 12), "vec4": (16, 16)}


def _round_up(n: int, to: int) -> int:
    return (n + to - 1) // to * to


def std140_layout(members) -> tuple[list[dict], int]:
    """([{name, type, array, offset, stride}], block size) for ``members``
    ((name, type, array length or 0)) under std140: an array's elements are
    each 16 bytes apart, a vec3 starts on 16."""
    out, offset = [], 0
    for name, gtype, array in members:
        align, size = _STD140[gtype]
        if array:
            stride = _round_up(size, 16)
            offset = _round_up(offset, 16)
            out.append({"name": name, "type": gtype, "array": array, "offset": offset, "stride": stride})
            offset += stride * array
        else:
            offset = _round_up(offset, align)
            out.append({"name": name, "type": gtype, "array": None, "offset": offset, "stride": None})
            offset += size
    return out, _round_up(offset, 16)


def scene_declarations(uniforms: dict) -> tuple[str, dict]:
    """(GLSL, interface entry) of the scene's uniforms (scene.declare_uniform's
    entries): the non-opaque ones as the std140 block, then one binding per
    image (the interface's "samplers", each a texture2D), then matc_exact's
    zero (its "exact_zero").  An empty scene declares no block (it would be
    empty)."""
    plain = [u for u in uniforms.values() if u["type"] != "sampler2D"]
    samplers = [u for u in uniforms.values() if u["type"] == "sampler2D"]
    text, info = "", {"scene_block": None, "samplers": []}
    if plain:
        layout, size = std140_layout([(u["name"], u["type"], u["array"] or 0) for u in plain])
        lines = [f"    {u['type']} {u['name']}" + (f"[{u['array']}]" if u["array"] else "") +
                 f";  // offset {m['offset']}" for u, m in zip(plain, layout)]
        text = (f"// The scene's values (defaults: the interface JSON, --interface-out).\n"
                f"layout(std140, set = {SCENE_SET}, binding = {SCENE_BINDING}) uniform {SCENE_BLOCK}\n{{\n"
                + "\n".join(lines) + "\n};\n")
        info["scene_block"] = {"name": SCENE_BLOCK, "set": SCENE_SET, "binding": SCENE_BINDING,
                               "layout": "std140", "size": size, "members": layout}
    if samplers:
        # A sampled image without a sampler: matc only fetches texels (texelFetch,
        # textureSize), and naga, wgpu's SPIR-V reader, takes no combined image sampler.
        text += "#extension GL_EXT_samplerless_texture_functions : require\n"
    for k, u in enumerate(samplers, start=SCENE_BINDING + 1):
        text += f"layout(set = {SCENE_SET}, binding = {k}) uniform texture2D {u['name']};\n"
        info["samplers"].append({"name": u["name"], "set": SCENE_SET, "binding": k, "type": "texture2D"})
    exact, info["exact_zero"] = exact_zero(SCENE_BINDING + 1 + len(samplers))
    return text + exact, info


def exact_zero(binding: int) -> tuple[str, dict]:
    """(GLSL, interface entry) of the buffer holding matc_exact's zero."""
    text = (f"// Always 0 (the engine sets it): matc_exact adds it to values' bits, so that no compiler\n"
            f"// rewrites across them; a storage buffer, whose values no driver inlines.\n"
            f"layout(std430, set = {SCENE_SET}, binding = {binding}) readonly buffer {EXACT_BLOCK}\n"
            f"{{\n    uint {EXACT_ZERO};\n}};\n")
    return text, {"name": EXACT_BLOCK, "set": SCENE_SET, "binding": binding, "layout": "std430",
                  "access": "readonly", "size": 4, "member": EXACT_ZERO, "type": "uint", "offset": 0, "value": 0}


def push_constants(block: str, members) -> tuple[str, dict]:
    """A push-constant block of ``members`` ((name, type)): (GLSL, interface
    entry with its std430 offsets, which for these scalars and vec3s are
    std140's)."""
    layout, size = std140_layout([(n, t, 0) for n, t in members])
    body = "".join(f"    {t} {n};\n" for n, t in members)
    return (f"layout(push_constant) uniform {block}\n{{\n{body}}};\n",
            {"name": block, "size": size, "members": layout})


def image_binding() -> str:
    return f"layout(rgba32f, set = {OUTPUT_SET}, binding = 0)"


def buffer_binding(binding: int) -> str:
    return f"layout(std430, set = {OUTPUT_SET}, binding = {binding})"
