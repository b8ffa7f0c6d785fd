"""matc compile: materials -> Verse protocol bytes, JSON or a shader."""
from __future__ import annotations

import click

from matc import api
from matc.diagnostics import MatcError, Severity, exit_status
from matc.commands.common import guard_outputs, show, write_file, write_output
from matc.commands.options import INPUT_KINDS, approx_error_option, Renamed, RenamedOptions, color_option, input_kind

TARGETS = ["bytes", "json"]
#: the shader targets (matc.backends.shaders.TARGETS; named here so that --help needs no import of it)
SHADER_TARGETS = ["glsl", "glsl-vulkan", "spirv", "hlsl", "msl", "wgsl"]
#: the targets whose output is binary (refused on a terminal without -o)
BINARY_TARGETS = ("bytes", "spirv")


def _targets():
    # The shader back-ends register themselves when they are there.
    import importlib.util
    return TARGETS + (SHADER_TARGETS if importlib.util.find_spec("matc.backends.glsl") else [])


@click.command("compile", cls=RenamedOptions, renamed=(Renamed("--glsl-output", "--glsl-label"),))
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("-t", "--target", type=click.Choice(_targets()), default="bytes", show_default=True,
              help="Back-end to emit.")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write here (atomically) instead of standard output.")
@click.option("-O", "--opt-level", "opt", type=click.IntRange(0, 1), default=1, show_default=True,
              help="0: only check the graph; 1: also prune, fold constants and merge (-O0 / -O1).")
@click.option("--emit", "emit_what", type=click.Choice(["target", "ir"]), default="target",
              show_default=True, help="ir: print the graph after each pass, with each fragment's value range, instead of the target.")
@click.option("--node-id", type=click.IntRange(0, 0xFFFFFFFE), default=0, show_default=True,
              help="Node id of the first material node in the byte stream; each further material "
                   "takes the next id.")
@click.option("--create-node/--no-create-node", default=False, show_default=True,
              help="Start each material with a node_create command.")
@click.option("--real64-order", type=click.Choice(["reference", "big-endian"]), default="reference",
              show_default=True,
              help="reference: as the Verse reference code on x86 (low word first); "
                   "big-endian: the published reading.")
@click.option("--glsl-version", type=click.Choice(["330", "450"]), default="450", show_default=True,
              help="glsl: the #version the code targets (core profile).")
@click.option("--glsl-form", type=click.Choice(["functions", "function", "fragment", "compute", "points"]),
              default="functions", show_default=True,
              help="glsl, wgsl: functions to paste into a shader, one function of plain arguments (as --stage "
                   "function), or a complete fragment shader, compute shader baking an image, or compute "
                   "shader over a buffer of points (see matc-glsl(7)).")
@click.option("--stage", type=click.Choice(["function", "fragment", "compute"]),
              help="Shader targets: one function of plain arguments to paste (default of hlsl and msl), "
                   "a complete fragment shader (default of spirv) or a compute shader baking an image.")
@click.option("--hlsl-model", type=click.Choice(["5.0", "6.0"]), default="5.0", show_default=True,
              help="hlsl: the shader model the code targets.")
@click.option("--glsl-label", "glsl_output", default="color", show_default=True,
              help="glsl, wgsl: the output label a complete shader computes.")
@click.option("--glsl-side", type=click.Choice(["front", "back"]), default="front", show_default=True,
              help="glsl, wgsl: the side a compute shader bakes.")
@click.option("--interface-out", type=click.Path(dir_okay=False),
              help="glsl, wgsl: also write the interface (surface members, uniforms, functions) as JSON here.")
@click.option("-m", "--material", "materials", multiple=True, help="Compile only this material (repeatable).")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True,
              help="How to read the inputs; auto goes by file extension and content.")
@click.option("--scene", type=click.Path(dir_okay=False),
              help="A scene file (JSON, see matc-bake(1)): keep only the outputs, sides and alternative "
                   "paths that scene renders, check its layers and bitmaps, and take value ranges from its "
                   "lights, environment and declared layer ranges.")
@click.option("-W", "--warnings", "warnings", type=click.Choice(["show", "error"]), default="show",
              show_default=True,
              help="error: treat lint's warnings as errors (exit 1, nothing written), as gcc's -Werror.")
@click.option("-q", "--quiet", is_flag=True, help="Do not print warnings (errors are always printed).")
@approx_error_option
@color_option
def command(files, target, out, opt, emit_what, node_id, create_node, real64_order, materials,
            input_format, color, glsl_version="450", glsl_form="functions", glsl_output="color",
            glsl_side="front", interface_out=None, scene=None, warnings="show", quiet=False, approx_error=None,
            stage=None, hlsl_model="5.0"):
    """Compile material FILEs ("-" reads standard input).

    Diagnostics go to standard error: errors, and the warnings matc lint
    reports (-W error makes them errors, --quiet hides them).  Exit status: 0
    compiled, 1 the input has errors (nothing is written), 2 usage or I/O
    trouble.
    """
    guard_outputs([out, interface_out], [*files, scene])
    res = api.compile(files, target=target, optimise=opt > 0, emit_ir=emit_what == "ir",
                      input_format=input_kind(input_format), materials=materials, scene=scene, node_id=node_id,
                      create_node=create_node, real64_order=real64_order, glsl_version=glsl_version,
                      glsl_form=glsl_form, glsl_output=glsl_output, glsl_side=glsl_side,
                      interface=interface_out is not None, warnings_as_errors=warnings == "error",
                      approx_error=approx_error, stage=stage, hlsl_model=hlsl_model)
    show(res.diagnostics, color, Severity.ERROR if quiet else Severity.NOTE)
    if res.stage == "check" and emit_what != "ir":
        n = sum(1 for d in res.diagnostics if d.level >= Severity.ERROR)
        click.echo(f"matc: {n} error{'s' if n != 1 else ''}; nothing written", err=True)
    elif res.stage == "emit" and target not in SHADER_TARGETS:
        click.echo("matc: nothing written", err=True)
    if res.output is not None:
        try:
            if res.interface is not None:
                write_file(interface_out, res.interface)
        except MatcError as e:     # --interface-out that cannot be written
            show(list(e.diagnostics), color)
            raise SystemExit(exit_status(e.diagnostics))
        write_output(out, res.output, binary=(target in BINARY_TARGETS and emit_what != "ir"))
    raise SystemExit(res.exit_status())
