"""matc import as a library call: VML, protocol bytes or matc JSON -> matc
language source, with the bitmaps a texture reads written as images.

Compiling the source gives the same fragment graphs; :func:`import_source`
checks that before it returns (an E901 "please report this" otherwise).
Nothing here prints or exits."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from matc.semantics.table import bitmap_node
from matc.diagnostics import INPUT, MatcError, Outcome, Severity, dedupe, diag, has_errors
from matc.display import display, display_path
from matc.readers.dispatch import read_input
from matc.system.inputs import ReadError, read_source, sniff, source_name, source_path


@dataclass
class Imported(Outcome):
    """What importing one input gave: the source (None when nothing could be
    read), its materials, the bitmap images written (node id -> path) and
    every diagnostic, in the order to show them."""
    text: Optional[str] = None
    materials: list = field(default_factory=list)
    images: dict = field(default_factory=dict)
    diagnostics: list = field(default_factory=list)


def _load(source, kind: Optional[str], name: str):
    """(materials, diagnostics, bitmaps, headers) of an input; ReadError when
    a VML candidate cannot be read."""
    diags: list = []
    bitmaps: dict = {}
    headers: dict = {}
    if kind is None and source != "-" and Path(name).suffix.lower() in (".vml", ".xml"):
        kind = "vml"
    data = None
    if kind in (None, "vml"):
        data = read_source(source)
        kind = kind or sniff(name, data)
    if kind == "vml":
        from matc.readers.vml import load_vml_scene
        res = load_vml_scene(data, name)
        materials, diags, bitmaps = list(res.materials), _checked(res.materials, res.diagnostics), res.bitmaps
        for k, origin in enumerate(res.origins):
            mine = [d for d in diags if d.span is not None and origin.line <= d.span.line <= origin.end_line]
            headers[k] = [f"VML node {origin.node} \"{origin.name}\" (lines {origin.line}-{origin.end_line})"]
            headers[k] += [f"{d.span.line}: {d.code} {d.message}" for d in mine if d.level >= Severity.WARNING]
    else:
        inp = read_input(source, kind, data)     # data: already read (from stdin, say), or None
        materials, diags = list(inp.materials), _checked(inp.materials, inp.diagnostics)
        for k, m in enumerate(materials):
            headers[k] = []
    return materials, diags, bitmaps, headers


def _checked(materials, diags) -> list:
    """The reader's diagnostics and what lint finds in each graph read (an
    out-of-order ramp, a 16-byte layer, a falloff past 1), at the places in
    the input the graph came from, as ``matc lint`` of the input reports them."""
    from matc.passes import graph_findings
    found = list(diags)
    for m in materials:
        found += graph_findings(m)
    return dedupe(found)


def import_source(source, *, input_format: Optional[str] = None, bitmap_dir: Optional[str] = None,
                  bitmap_stem: Optional[str] = None, no_bitmaps: bool = False, outputs=()) -> Imported:
    """``source`` (a path, "-" or a matc.system.inputs.Source) as matc source.  The
    bitmaps its textures read are written into ``bitmap_dir`` (when given and
    not ``no_bitmaps``) as ``STEM.nID.exr``, STEM ``bitmap_stem`` or the
    input's; the header comments say where, or why not.  ``outputs``: the
    run's other files (the source's -o), checked with the bitmaps' before
    any is written (matc.system.atomic.guard_outputs: E900, no text)."""
    from matc.backends.decompile import decompile
    from matc.ir.graph import same_graph
    name = source_name(source)
    try:
        materials, diags, bitmaps, headers = _load(source, input_format, name)
    except ReadError as e:
        return Imported(diagnostics=[diag("E112", str(e))])

    if not materials:
        nothing = diag("E901", f"{name} holds no material to import")
        if has_errors(diags):       # the input's errors are why: its fault, exit 1
            nothing = dataclasses.replace(nothing, exit_override=INPUT)
        return Imported(diagnostics=diags + [nothing])

    # Bitmaps a texture names, written as images the bake can be pointed at.
    used = sorted({bitmap_node(f) for m in materials for f in m.fragments.values() if bitmap_node(f) in bitmaps})
    images: dict = {}
    if used and not no_bitmaps and bitmap_dir is not None:
        from matc.system.atomic import guard_outputs
        stem = bitmap_stem or Path(name).stem
        try:
            guard_outputs([*outputs, *(_bitmap_path(bitmap_dir, stem, n) for n in used)],
                          [source_path(source)])
        except MatcError as e:
            return Imported(diagnostics=[*diags, *e.diagnostics])
        images = _write_bitmaps([bitmaps[n] for n in used], bitmap_dir, bitmap_stem or Path(name).stem, diags)
    for k, m in enumerate(materials):
        mine = sorted({bitmap_node(f) for f in m.fragments.values() if bitmap_node(f) in bitmaps})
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
    _verify(result, materials, diags, same_graph)
    return Imported(result.text, materials, images, sorted(diags, key=lambda d: d.sort_key()))


def _verify(result, materials, diags, same_graph):
    """Recompile the source (the formatter's own parse of it) and compare
    graphs: the promise of matc import, except for the materials (by index)
    the decompiler says it approximated."""
    from matc.frontend.loader import load_module, load_source
    loaded = (load_module(result.parsed, "<decompiled>", text=result.text) if result.parsed is not None
              else load_source(result.text, "<decompiled>"))
    approximated = result.approximated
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


def _bitmap_path(folder: str, stem: str, node_id: int) -> str:
    return str(Path(folder) / f"{stem}.n{node_id}.exr")


def _write_bitmaps(bitmaps, folder: str, stem: str, diags: list) -> dict:
    """Each bitmap as ``STEM.nID.exr`` (float, linear; channels R, G, B for
    color_r/g/b, other layers by their own names).  node id -> path."""
    import OpenImageIO as oiio
    from matc.imageio.discard import discard_output
    from matc.system.atomic import atomic_path, write_error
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
        path = _bitmap_path(folder, stem, bm.node_id)
        spec = oiio.ImageSpec(bm.width, bm.height, len(channels), "float")
        spec.channelnames = channels
        spec.attribute("compression", "zip")
        spec.attribute("matc:source", f"VML bitmap node n{bm.node_id} {display(bm.name)}")
        spec.attribute("DateTime", "")      # OpenImageIO would stamp the time: two imports must agree
        try:
            # E900 naming ``path`` when it cannot be written; a name matc made, so a link there is replaced
            with atomic_path(path, ".exr", follow_links=False) as tmp:
                o = oiio.ImageOutput.create(tmp)
                if o is None:
                    raise write_error(path, oiio.geterror() or "cannot create the image")
                try:        # opened inside: however early a signal comes, the file is let go before it goes
                    if not o.open(tmp, spec):
                        raise write_error(path, o.geterror() or "cannot create the image")
                    ok = o.write_image(px)
                except BaseException:
                    discard_output(o)
                    raise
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
