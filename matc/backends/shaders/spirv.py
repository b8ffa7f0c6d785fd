"""SPIR-V: the Vulkan GLSL compiled by glslang and validated by spirv-val.
The ``function`` form, which has no entry point, is compiled inside a
fragment shader that calls it (harness) for SPIRV-Cross to translate; the
harness is cut off again there (cross)."""
from __future__ import annotations

from matc.backends.shaders.tools import run

#: every identifier the harness declares starts so (cross drops what holds it)
HARNESS = "matc_harness"
#: glslang's stage for each complete form
STAGES = {"fragment": "frag", "compute": "comp", "points": "comp", "function": "frag"}


def harness(source: str, function: dict) -> str:
    """A fragment shader around a ``function`` form: one input per argument."""
    decls, args = [], []
    for k, p in enumerate(function["parameters"]):
        decls.append(f"layout(location = {k}) in {p['type']} {HARNESS}_{p['name']};")
        args.append(f"{HARNESS}_{p['name']}")
    return ("#version 450 core\n" + source + "\n" + "\n".join(decls) +
            f"\nlayout(location = 0) out vec4 {HARNESS}_color;\n\nvoid main()\n{{\n"
            f"    {HARNESS}_color = vec4({function['name']}({', '.join(args)}), 1.0);\n}}\n")


def compile_spirv(source: str, form: str, target: str) -> bytes:
    """The SPIR-V module of a complete Vulkan GLSL shader, validated."""
    stage = STAGES[form]
    spv = run("glslangValidator", target, ["-V", "--target-env", "vulkan1.0", "-S", stage, "-o", "out.spv",
                                           f"shader.{stage}"],
              {f"shader.{stage}": source.encode("utf-8")}, output="out.spv")
    run("spirv-val", target, ["--target-env", "vulkan1.0", "out.spv"], {"out.spv": spv})
    return spv
