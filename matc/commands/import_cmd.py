"""matc import: VML, protocol bytes or matc JSON -> matc language source."""
from __future__ import annotations

from pathlib import Path

import click

from matc import api
from matc.display import display_path
from matc.system.inputs import source_name
from matc.commands.common import guard_outputs, show, write_output
from matc.commands.options import INPUT_KINDS, color_option, input_kind


@click.command("import")
@click.argument("file", type=click.Path(allow_dash=True))
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write the source here (atomically) instead of standard output.")
@click.option("--bitmaps", "bitmap_dir", type=click.Path(file_okay=False),
              help="VML: write each bitmap node a texture reads as an EXR image into this folder "
                   "(default: beside -o OUT.mat; not written when the source goes to standard output).")
@click.option("--no-bitmaps", is_flag=True, help="VML: do not write bitmap images.")
@click.option("--input-format", type=INPUT_KINDS, default="auto", show_default=True,
              help="How to read FILE; auto goes by file extension and content.")
@color_option
def command(file, out, bitmap_dir, no_bitmaps, input_format, color):
    """Turn FILE (a VML scene, a Verse byte stream or matc JSON) into matc
    language source: one material per material node, with readable binding
    names, expressions where a fragment is used once and colour literals.
    Compiling the result gives the same fragment graphs (checked before
    anything is written).

    Exit status: 0 imported, 1 the input had errors (what could be read is
    still written), 2 usage or I/O trouble.
    """
    guard_outputs([out], [file])
    to_file = out not in (None, "-")
    res = api.import_(file, input_format=input_kind(input_format),
                      bitmap_dir=bitmap_dir or (str(Path(out).parent) if to_file else None),
                      bitmap_stem=Path(out).stem if to_file else None, no_bitmaps=no_bitmaps,
                      outputs=[out] if to_file else [])
    show(res.diagnostics, color)
    if res.text is None:
        raise SystemExit(res.exit_status())
    write_output(out, res.text)
    if to_file:
        n, k = len(res.materials), len(res.images)
        click.echo(f"matc import: {n} material{'s' if n != 1 else ''} from {display_path(source_name(file))} -> "
                   f"{display_path(out)}" + (f" (+{k} bitmap image{'s' if k != 1 else ''})" if k else ""), err=True)
    raise SystemExit(res.exit_status())
