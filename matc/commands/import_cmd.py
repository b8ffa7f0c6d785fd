"""matc import: VML, protocol bytes or matc JSON -> matc language source."""
from __future__ import annotations

from pathlib import Path

import click

from .. import ir
from ..diagnostics import Severity, diag, has_errors
from ..display import display, display_path
from .common import INPUT_KINDS, color_option, guard_outputs, input_kind, show, trouble, write_output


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
    from ..decompile import decompile, same_graph
    from ..inputs import ReadError, read_file, read_input, sniff

    guard_outputs([out], [file])
    kind = input_kind(input_format)
    name = "<stdin>" if file == "-" else file
    diags: list = []
    bitmaps: dict = {}
    headers: dict = {}
    if kind is None and file != "-" and Path(file).suffix.lower() in (".vml", ".xml"):
        kind = "vml"
    data = None
    if kind in (None, "vml"):
        try:
            data = read_file(file)
        except ReadError as e:
            show([diag("E112", str(e))], color)
            raise SystemExit(2)
        kind = kind or sniff(file, data)
    if kind == "vml":
        from ..frontend.vml import load_vml_scene
        res = load_vml_scene(data, name)
        materials, diags, bitmaps = list(res.materials), list(res.diagnostics), res.bitmaps
        for k, origin in enumerate(res.origins):
            mine = [d for d in diags if d.span is not None and origin.line <= d.span.line <= origin.end_line]
            headers[k] = [f"VML node {origin.node} \"{origin.name}\" (lines {origin.line}-{origin.end_line})"]
            headers[k] += [f"{d.span.line}: {d.code} {d.message}" for d in mine if d.level >= Severity.WARNING]
    else:
        inp = read_input(file, kind, data)     # data: already read (from stdin, say), or None
        materials, diags = list(inp.materials), list(inp.diagnostics)
        for k, m in enumerate(materials):
            headers[k] = []

    if not materials:
        show(diags + [diag("E901", f"{name} holds no material to import")], color)
        raise SystemExit(2 if trouble(diags) or not has_errors(diags) else 1)

    # Bitmaps a texture names, written as images the bake can be pointed at.
    used = sorted({f.bitmap for m in materials for f in m.fragments.values()
                   if isinstance(f, ir.Texture) and f.bitmap in bitmaps})
    where = bitmap_dir or (str(Path(out).parent) if out not in (None, "-") else None)
    images: dict = {}
    if used and not no_bitmaps and where is not None:
        images = _write_bitmaps([bitmaps[n] for n in used], where, Path(out).stem if out not in (None, "-")
                                else Path(name).stem, diags)
    for k, m in enumerate(materials):
        mine = sorted({f.bitmap for f in m.fragments.values() if isinstance(f, ir.Texture) and f.bitmap in bitmaps})
        for n in mine:
            bm = bitmaps[n]
            if n in images:
                headers[k].append(f"bitmap node n{n} \"{bm.name}\" ({bm.width}x{bm.height}, layers "
                                  f"{', '.join(bm.layers)}): bake with --bitmap {n}={images[n]}")
            else:
                how = ("not written (--no-bitmaps)" if no_bitmaps
                       else "matc import -o FILE.mat (or --bitmaps DIR) writes it as an image")
                headers[k].append(f"bitmap node n{n} \"{bm.name}\" ({bm.width}x{bm.height}) is in "
                                  f"{Path(name).name}; {how}")

    title = f"Imported from {display_path(Path(name).name)} by matc import."
    result = decompile(materials, title=title, headers=headers)
    diags += result.diagnostics
    _verify(result.text, materials, result.approximated, diags, same_graph)
    show(sorted(diags, key=lambda d: d.sort_key()), color)
    write_output(out, result.text)
    if out not in (None, "-"):
        click.echo(f"matc import: {len(materials)} material{'s' if len(materials) != 1 else ''} from "
                   f"{display_path(name)} -> {display_path(out)}" + (f" (+{len(images)} bitmap image{'s' if len(images) != 1 else ''})" if images else ""),
                   err=True)
    raise SystemExit(1 if has_errors(diags) else 0)


def _verify(text, materials, approximated, diags, same_graph):
    """Recompile the source and compare graphs: the promise of matc import,
    except for the materials (by index) the decompiler says it approximated."""
    from ..frontend.loader import load_source
    loaded = load_source(text, "<imported>")
    if len(loaded.materials) != len(materials):
        diags.append(diag("E901", "internal error: the imported source does not compile back "
                                  f"({len(loaded.materials)} of {len(materials)} materials); please report this"))
        return
    for k, (a, b) in enumerate(zip(materials, loaded.materials)):
        if k in approximated:
            continue
        if not same_graph(a, b):
            diags.append(diag("E901", f"internal error: material '{a.name}' does not compile back to the same "
                                      "graph; please report this"))


def _write_bitmaps(bitmaps, folder: str, stem: str, diags: list) -> dict:
    """Each bitmap as ``STEM.nID.exr`` (float, linear; channels R, G, B for
    color_r/g/b, other layers by their own names).  node id -> path."""
    import OpenImageIO as oiio
    from ..atomic import atomic_path, write_error
    from ..diagnostics import MatcError
    out = {}
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        diags.append(diag("E900", f"cannot create {folder}: {e.strerror or e}"))
        return out
    for bm in bitmaps:
        if not bm.layers or bm.width == 0 or bm.height == 0:
            continue
        px, channels = bm.image(0)
        path = str(Path(folder) / f"{stem}.n{bm.node_id}.exr")
        spec = oiio.ImageSpec(bm.width, bm.height, len(channels), "float")
        spec.channelnames = channels
        spec.attribute("compression", "zip")
        spec.attribute("matc:source", f"VML bitmap node n{bm.node_id} {display(bm.name)}")
        spec.attribute("DateTime", "")      # OpenImageIO would stamp the time: two imports must agree
        try:
            with atomic_path(path, ".exr") as tmp:      # E900 naming ``path`` when it cannot be written
                o = oiio.ImageOutput.create(tmp)
                if o is None or not o.open(tmp, spec):
                    raise write_error(path, oiio.geterror() or "cannot create the image")
                ok = o.write_image(px)
                o.close()
                if not ok:
                    raise write_error(path, oiio.geterror() or "cannot write the image")
        except MatcError as e:
            diags.extend(e.diagnostics)
            continue
        if bm.depth > 1:
            diags.append(diag("W620", f"bitmap node n{bm.node_id} has {bm.depth} slices; {path} holds the first"))
        out[bm.node_id] = path
    return out
