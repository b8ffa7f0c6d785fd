"""Shaders every engine runs, from the one recording of each fragment's
meaning: ``glsl`` (OpenGL), ``wgsl`` (WebGPU: the recording's second
printer, matc.backends.wgsl), ``glsl-vulkan`` (GLSL 4.50 for Vulkan: module glsl.vulkan), ``spirv`` (that
compiled by glslang and validated by spirv-val), ``hlsl`` and ``msl`` (the
SPIR-V through SPIRV-Cross).  ``--stage`` picks the form for every target:
``function`` (one function of plain arguments to paste), ``fragment`` or
``compute`` (a complete shader); which tool each target needs: tools.NEEDED.
See matc-compile(1)."""
from __future__ import annotations

from typing import NamedTuple, Optional

from matc.backends.shaders import cross, spirv
from matc.backends.shaders.tools import NEEDED, check_tools
from matc.diagnostics import MatcError, diag

TARGETS = tuple(NEEDED)
STAGES = ("function", "fragment", "compute")
#: the form a target makes when neither --stage nor --glsl-form says (None: --glsl-form's default)
_DEFAULT_FORM = {"glsl": None, "wgsl": None, "glsl-vulkan": None, "spirv": "fragment", "hlsl": "function", "msl": "function"}


class Shader(NamedTuple):
    output: bytes
    interface: dict         # the Vulkan GLSL's interface (matc-glsl(7)) the shader keeps


def _usage(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


def resolve_form(target: str, stage: Optional[str], glsl_form: str = "functions") -> str:
    """The GLSL form ``target`` is made from: ``stage``'s, else ``glsl_form``
    where it is not the default, else the target's own default.  The one place
    --stage and --glsl-form are reconciled and checked against the target."""
    if target not in TARGETS:
        raise _usage(f"no shader target {target!r} (have: {', '.join(TARGETS)})")
    if stage is not None and stage not in STAGES:
        raise _usage(f"stage {stage!r} is not one of {', '.join(STAGES)}")
    form = stage
    if stage is not None and glsl_form not in ("functions", stage):
        raise _usage(f"--stage {stage} and --glsl-form {glsl_form} ask for two different shaders")
    if form is None:
        form = glsl_form if glsl_form != "functions" else _DEFAULT_FORM[target] or glsl_form
    if target == "spirv" and form in ("functions", "function"):
        raise _usage("a SPIR-V module needs an entry point: use --stage fragment or --stage compute "
                     "(--target glsl-vulkan --stage function gives the function to paste)")
    if target == "wgsl" and form == "function":
        raise _usage("--target wgsl has no one-function form yet: --glsl-form functions prints each "
                     "output side as a WGSL function to paste")
    if target in ("hlsl", "msl") and form == "functions":
        raise _usage(f"--target {target} makes one function (--stage function) or a complete shader; "
                     f"--glsl-form functions is GLSL's")
    return form


class _Glsl(NamedTuple):
    """A shader's Vulkan GLSL, made and waiting for the tools."""
    target: str
    form: str
    hlsl_model: str
    res: object             # emit_glsl's result: its source, its interface
    source: str             # what glslang compiles (complete: the function form inside its harness)


def emit_shader(program, target: str, *, stage: Optional[str] = None, glsl_form: str = "functions",
                hlsl_model: str = "5.0", **glsl) -> Shader:
    """``program`` as ``target`` (TARGETS); ``glsl``: emit_glsl's keywords
    (version, material, output, side, context, source_name)."""
    made = _glsl(program, target, stage, glsl_form, hlsl_model, glsl)
    if isinstance(made, Shader):
        return made
    return _finish(made, spirv.compile_spirv(made.source, made.form, target))


def emit_shaders(program, requests: list) -> list:
    """emit_shader's Shader for each of ``requests`` (each a dict of its
    keywords, ``target`` among them), in order: a Unity build's HLSL and an
    Apple build's MSL of one material, say, or each stage's.  Their GLSL is
    compiled together where their stages differ (spirv.compile_spirv_many:
    one glslang run for a fragment and a compute shader) and once where it
    is the same (HLSL and MSL translate one module); the GLSL of requests
    that differ in their target or shader model only is emitted once."""
    emitted: dict = {}
    made = [_glsl(program, r["target"], r.get("stage"), r.get("glsl_form", "functions"), r.get("hlsl_model", "5.0"),
                  {k: v for k, v in r.items() if k not in ("target", "stage", "glsl_form", "hlsl_model")}, emitted)
            for r in requests]
    glsl = [m for m in made if not isinstance(m, Shader)]
    modules = spirv.compile_spirv_many([(m.source, m.form, m.target) for m in glsl])
    return [m if isinstance(m, Shader) else _finish(m, modules[(m.source, m.form)]) for m in made]


def _glsl(program, target: str, stage, glsl_form: str, hlsl_model: str, glsl: dict, emitted=None):
    """The finished Shader of a target the tools have no part in; else its
    _Glsl (its emit_glsl result from ``emitted``, where given, when the same
    form, dialect and keywords were emitted before)."""
    form = resolve_form(target, stage, glsl_form)
    if hlsl_model not in cross.HLSL_MODELS:
        raise _usage(f"HLSL shader model {hlsl_model} is not one of {', '.join(cross.HLSL_MODELS)}")
    check_tools(target)
    if target == "wgsl":
        from matc.backends.wgsl import emit_wgsl
        glsl.pop("version", None)           # WGSL has one
        res = emit_wgsl(program, form=form, **glsl)
        return Shader(res.source.encode("utf-8", "backslashreplace"), res.interface)
    dialect = "opengl" if target == "glsl" else "vulkan"
    res = _emitted(program, form, dialect, glsl, {} if emitted is None else emitted)
    if target in ("glsl", "glsl-vulkan"):
        return Shader(res.source.encode("utf-8", "backslashreplace"), res.interface)
    source = res.source
    if target in ("hlsl", "msl"):
        # SPIRV-Cross writes a Private array's initialiser as stores in the entry
        # point, which the pasted function form has none of: HLSL and MSL start
        # from the const tables (static const in HLSL, MSL's constant)
        from matc.backends.glsl.library import noise_tables
        source = source.replace(noise_tables(private=True), noise_tables())
    if form == "function":
        source = spirv.harness(source, res.interface["function"])
    return _Glsl(target, form, hlsl_model, res, source)


def _emitted(program, form: str, dialect: str, glsl: dict, emitted: dict):
    """emit_glsl's result, once for each form, dialect and keywords in
    ``emitted`` (a context told by its identity); a result used again has an
    interface of its own (a caller may change the one it is given)."""
    import copy
    from matc.backends.glsl import emit_glsl
    key = (form, dialect, tuple(sorted((k, v if isinstance(v, (str, int, float, type(None))) else ("id", id(v)))
                                       for k, v in glsl.items())))
    res = emitted.get(key)
    if res is None:
        res = emitted[key] = emit_glsl(program, form=form, dialect=dialect, **glsl)
        return res
    return res._replace(interface=copy.deepcopy(res.interface))


def _finish(made: _Glsl, spv: bytes) -> Shader:
    """The shader of ``made`` from its validated SPIR-V module ``spv``."""
    if made.target == "spirv":
        return Shader(spv, made.res.interface)
    text = cross.translate(spv, made.target, made.target, made.hlsl_model)
    if made.form == "function":
        text = cross.paste_form(text, made.target, made.res.interface["function"])
    banner = _banner(made.target, made.form, made.hlsl_model, made.res.source)
    return Shader((banner + text).encode("utf-8"), made.res.interface)


def _banner(target: str, form: str, hlsl_model: str, glsl_source: str) -> str:
    """The generated-by line of the GLSL, restated for the translation."""
    made = next((line for line in glsl_source.splitlines()[:3] if line.startswith("// Generated by matc")),
                "// Generated by matc")
    lang = f"HLSL, shader model {hlsl_model}" if target == "hlsl" else f"MSL {cross.MSL_VERSION} (Metal 2)"
    return (f"{made}\n// {lang}, stage {form}: the Vulkan GLSL through glslang and SPIRV-Cross; "
            f"see matc-compile(1).\n\n")
