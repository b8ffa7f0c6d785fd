"""SPIR-V: the Vulkan GLSL compiled by glslang and validated by spirv-val.
The ``function`` form, which has no entry point, is compiled inside a
fragment shader that calls it (harness) for SPIRV-Cross to translate; the
harness is cut off again there (cross)."""
from __future__ import annotations

from matc.backends.shaders.tools import recall, remember, run, run_outputs
from matc.diagnostics import MatcError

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


def _glslang(stage: str, source: str) -> tuple:
    """(arguments, inputs, output) of glslang's run on one shader."""
    return (["-V", "--target-env", "vulkan1.0", "-S", stage, "-o", "out.spv", f"shader.{stage}"],
            {f"shader.{stage}": source.encode("utf-8")}, "out.spv")


def compile_spirv(source: str, form: str, target: str) -> bytes:
    """The SPIR-V module of a complete Vulkan GLSL shader, validated."""
    spv = run("glslangValidator", target, *_glslang(STAGES[form], source))
    run("spirv-val", target, ["--target-env", "vulkan1.0", "out.spv"], {"out.spv": spv})
    return spv


def compile_spirv_many(shaders: list) -> dict:
    """{(source, form): module} of several complete shaders (``(source,
    form, target)``), each validated, as compile_spirv makes it: shaders of
    different stages compiled together, in one glslang run (a run's start,
    the GLSL 4.50 built-ins of every stage, costs ~0.1 CPU s, about what a
    material's shader does).  Two of one stage would be linked into one
    module, so they go to different runs."""
    todo: dict = {}         # stage -> the sources not compiled yet
    for source, form, target in shaders:
        stage = STAGES[form]
        if source not in todo.get(stage, ()) and recall("glslangValidator", target, *_glslang(stage, source)) is None:
            todo.setdefault(stage, []).append(source)
    for k in range(max(map(len, todo.values()), default=0)):
        together = {stage: sources[k] for stage, sources in todo.items() if k < len(sources)}
        if len(together) > 1:
            _compile_together(together, shaders[0][2])
    return {(source, form): compile_spirv(source, form, target) for source, form, target in shaders}


def _compile_together(by_stage: dict, target: str) -> None:
    """One glslang run over one shader a stage (each file's stage read from
    its suffix, as -S sets it; each stage's module written as <stage>.spv,
    the bytes of a run of its own), each module remembered as its own run's
    answer.  A run that fails leaves each to a run of its own, whose error
    names its shader."""
    inputs = {f"shader.{stage}": source.encode("utf-8") for stage, source in by_stage.items()}
    try:
        modules = run_outputs("glslangValidator", target, ["-V", "--target-env", "vulkan1.0", *inputs], inputs,
                              tuple(f"{stage}.spv" for stage in by_stage))
    except MatcError:
        return
    for (stage, source), spv in zip(by_stage.items(), modules):
        remember("glslangValidator", target, *_glslang(stage, source), spv)
