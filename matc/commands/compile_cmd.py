"""matc compile: materials -> Verse protocol bytes or JSON."""
from __future__ import annotations

import click

from ..compiler import compile_paths, emit
from ..diagnostics import Severity
from .common import INPUT_KINDS, color_option, guard_outputs, input_kind, show, trouble, write_output

TARGETS = ["bytes", "json"]


def _targets():
    # The GLSL back-end registers itself when it is there.
    import importlib.util
    return TARGETS + (["glsl"] if importlib.util.find_spec("matc.backends.glsl") else [])


@click.command("compile")
@click.argument("files", nargs=-1, required=True, type=click.Path(allow_dash=True))
@click.option("-t", "--target", type=click.Choice(_targets()), default="bytes", show_default=True,
              help="Back-end to emit.")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write here (atomically) instead of standard output.")
@click.option("-O", "--opt-level", "opt", type=click.IntRange(0, 1), default=1, show_default=True,
              help="0: only check the graph; 1: also prune, fold constants and merge (-O0 / -O1).")
@click.option("--emit", "emit_what", type=click.Choice(["target", "ir"]), default="target",
              show_default=True, help="ir: print the graph after each pass instead of the target.")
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
@click.option("--glsl-form", type=click.Choice(["functions", "fragment", "compute", "points"]),
              default="functions", show_default=True,
              help="glsl: functions to paste into a shader, or a complete fragment shader, compute "
                   "shader baking an image, or compute shader over a buffer of points (see matc-glsl(7)).")
@click.option("--glsl-output", default="color", show_default=True,
              help="glsl: the output label a complete shader computes.")
@click.option("--glsl-side", type=click.Choice(["front", "back"]), default="front", show_default=True,
              help="glsl: the side a compute shader bakes.")
@click.option("--interface-out", type=click.Path(dir_okay=False),
              help="glsl: also write the interface (surface members, uniforms, functions) as JSON here.")
@click.option("-m", "--material", "materials", multiple=True, help="Compile only this material (repeatable).")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True,
              help="How to read the inputs; auto goes by file extension and content.")
@click.option("--scene", type=click.Path(dir_okay=False),
              help="A scene file (JSON, see matc-bake(1)): keep only the outputs, sides and alternative "
                   "paths that scene renders, and check its layers and bitmaps.")
@color_option
def command(files, target, out, opt, emit_what, node_id, create_node, real64_order, materials,
            input_format, color, glsl_version="450", glsl_form="functions", glsl_output="color",
            glsl_side="front", interface_out=None, scene=None):
    """Compile material FILEs ("-" reads standard input).

    Diagnostics go to standard error.  Exit status: 0 compiled, 1 the input has
    errors (nothing is written), 2 usage or I/O trouble.
    """
    guard_outputs([out, interface_out], [*files, scene])
    res = compile_paths(files, optimise=opt > 0, emit_ir=emit_what == "ir",
                        kind=input_kind(input_format), materials=materials, scene=scene)
    show(res.diagnostics, color)
    if emit_what == "ir":
        text = "".join(f";; {m} after {p}\n{t}\n" for m, p, t in res.ir_dumps)
        write_output(out, text)
        raise SystemExit(1 if res.program is None else 0)
    if res.program is None:
        n = sum(1 for d in res.diagnostics if d.level >= Severity.ERROR)
        click.echo(f"matc: {n} error{'s' if n != 1 else ''}; nothing written", err=True)
        raise SystemExit(2 if trouble(res.diagnostics) else 1)
    if target == "glsl":
        from ..backends.glsl import emit_glsl_cli
        from ..diagnostics import MatcError
        try:
            # the scene's lights, environment, layers and choices become the
            # uniforms' initial values and the compute form's bake plane
            context = None
            if scene:
                from ..scene import load_scene
                context = load_scene(scene).context()
            data = emit_glsl_cli(res.program, version=glsl_version, form=glsl_form,
                                 output=glsl_output, side=glsl_side, interface_out=interface_out,
                                 material=materials[0] if materials else None, context=context)
        except MatcError as e:     # E900 included: --interface-out that cannot be written
            show(list(e.diagnostics), color)
            raise SystemExit(2)
    else:
        from ..diagnostics import MatcError
        try:
            data = emit(res.program, target, node_id=node_id, create_node=create_node,
                        real64_order=real64_order)
        except MatcError as e:   # what the back-end cannot encode (node ids past the last)
            show(list(e.diagnostics), color)
            click.echo("matc: nothing written", err=True)
            raise SystemExit(2 if trouble(e.diagnostics) else 1)
    write_output(out, data, binary=(target == "bytes"))
