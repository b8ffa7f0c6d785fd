"""matc bench: the speed/accuracy trade of baking a material, as a table or JSON."""
from __future__ import annotations

import json
import sys

import click

from matc import api
from matc.limits import MAX_IMAGE_SIDE, MAX_SAMPLES
from matc.commands.common import show
from matc.commands.options import (INPUT_KINDS, SIZE, Renamed, RenamedOptions, approx_error_option, color_option,
                                   context_options, input_kind)


def _sizes(text: str) -> list[tuple[int, int]]:
    """--sizes: comma-separated W or WxH."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise click.BadParameter("give at least one size", param_hint="--sizes")
    try:
        sizes = [SIZE.convert(p, None, None) for p in parts]
    except click.BadParameter as e:
        raise click.BadParameter(e.message, param_hint="--sizes") from None
    bad = [f"{w}x{h}" for w, h in sizes if not (w <= MAX_IMAGE_SIDE and h <= MAX_IMAGE_SIDE)]
    if bad:
        raise click.BadParameter(f"{bad[0]} has a side over {MAX_IMAGE_SIDE}", param_hint="--sizes")
    return sizes


def _ints(text: str, what: str, top: int) -> list[int]:
    try:
        vals = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise click.BadParameter(f"'{text}' is not a comma-separated list of integers", param_hint=what)
    if not vals:
        raise click.BadParameter("give at least one value", param_hint=what)
    bad = [v for v in vals if not 1 <= v <= top]
    if bad:
        raise click.BadParameter(f"{bad[0]} is not in the range 1 to {top}", param_hint=what)
    return vals


@click.command("bench", cls=RenamedOptions,
               renamed=(Renamed("--output", "--label"), Renamed("--json", "--format=json")))
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-m", "--material", help="Which material of FILE (needed when it has several).")
@click.option("--label", "label", default="color", show_default=True, help="Output label to bake.")
@click.option("--side", type=click.Choice(["front", "back"]), default="front", show_default=True)
@click.option("--sizes", default="64,128", show_default=True,
              help="Bake sizes, W or WxH pixels, comma-separated.")
@click.option("--samples", "samples_", default="1,4,16", show_default=True,
              help="Samples per pixel to try (squares), comma-separated.")
@click.option("--precision", "precisions", type=click.Choice(["float32", "float64"]), multiple=True,
              help="Only this precision (repeatable; default both).")
@click.option("--repeat", type=click.IntRange(1, 100), default=1, show_default=True,
              help="Time each bake this many times and keep the fastest.")
@click.option("--memory", type=click.Choice(["separate", "inline", "off"]), default="separate",
              show_default=True,
              help="Peak memory from an extra traced run (separate), from the timed run (inline), or not at all.")
@click.option("--target", type=SIZE, default="1024", show_default=True,
              help="The size the material will really be baked at: recommend samples, precision and engine for it.")
@click.option("--target-format", type=click.Choice(["png", "png16", "tif", "exr"]), default="png",
              show_default=True, help="The file it will be baked to (its quantisation step sets the target error).")
@click.option("--quick", is_flag=True,
              help="A small grid: size 64, 1 and 4 samples, memory traced inline.")
@click.option("-f", "--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True,
              help="table: for people; json: format matc-bench, version 1.")
@click.option("--alternative", type=click.Choice(["a", "b"]),
              help="Bench only this path of every alternative (default: both, where the output reads one).")
@context_options
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True)
@approx_error_option
@color_option
def command(file, material, label, side, sizes, samples_, precisions, repeat, memory, target, target_format, quick,
            fmt, alternative, scene, layers, bitmaps, lights, environment, time_, input_format, color,
            approx_error=None):
    """Bake FILE's material at a grid of settings (precision, samples per pixel,
    alternative path, size) and report, per bake, wall time, peak memory, and
    max abs error and PSNR against a float64 64-sample reference; then the
    settings to bake it with at --target size (what --samples auto chooses,
    the cheaper precision where it changes no output step, the engine).

    Exit status: 0 measured, 1 the material has errors or reads what the
    context lacks, 2 usage or I/O trouble.
    """
    size_list = _sizes(sizes)
    sample_list = _ints(samples_, "--samples", MAX_SAMPLES)
    if quick:
        size_list, sample_list, memory = [(64, 64)], [1, 4], "inline"
    options = api.ContextOptions(scene=scene, layers=layers, bitmaps=bitmaps, lights=lights,
                                 environment=environment, time=time_, alternative=alternative,
                                 approx_error=approx_error)
    tty = sys.stderr.isatty()

    def progress(material, text):
        if tty:
            sys.stderr.write(f"\r\033[Kbench {material}: {text}")
            sys.stderr.flush()

    try:
        res = api.bench(file, material=material, context=options, input_format=input_kind(input_format),
                        progress=progress, label=label, side=side, sizes=size_list, samples=sample_list,
                        precisions=list(precisions) or None, repeat=repeat, memory=memory, target=target,
                        target_kind="png" if target_format == "png16" else target_format,
                        target_bits=16 if target_format == "png16" else None)
    finally:
        if tty:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
    show(res.diagnostics, color)
    if res.bench is None:
        raise SystemExit(res.exit_status())
    from matc.run.benchmark import format_table, to_json
    name = None if file == "-" else file
    if fmt == "json":
        from matc.display import json_safe
        click.echo(json_safe(json.dumps(to_json(res.bench, name), indent=2, allow_nan=False)))
    else:
        click.echo(format_table(res.bench, name), nl=False)
