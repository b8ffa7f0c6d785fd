"""Every input matc reads, by kind, read into materials: language source,
matc JSON, protocol bytes, VML.  Each loader turns its input into materials
plus diagnostics and never raises on bad input.

Here, above the front end and the readers it dispatches to, not in
matc.system.inputs (which they all read their files through: the dispatch
there made the two import each other)."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Optional, Sequence

from matc.diagnostics import diag
from matc.display import display_path
from matc.report import remember_source
from matc.system.inputs import ReadError, Source, read_limit, too_large, decode_text, read_source, sniff


@dataclass
class Input:
    """One input file, read into materials."""
    path: str                      # as given; "<stdin>" for -
    kind: str
    materials: list = field(default_factory=list)
    diagnostics: list = field(default_factory=list)
    imports: tuple = ()            # real paths of the files its imports read (.mat only)


def read_input(path, kind: Optional[str] = None, data: Optional[bytes] = None,
               import_path: Sequence[str] = (), *, approx_error: Optional[float] = None,
               range_context=None) -> Input:
    """Read and load ``path`` ("-": stdin; or a Source); ``data``, when given,
    is its content already read (by a command that had to look at it first);
    ``import_path``: more directories a source's imports are looked for in;
    ``approx_error`` and ``range_context``: how source's built-ins lowered to
    ramps are fitted (passed down as they are: matc.frontend.loader.load_source
    resolves None to the defaults)."""
    if isinstance(path, Source):
        path, data = path.name, path.read() if data is None else data
    path = os.fspath(path)
    name = "<stdin>" if path == "-" else path
    if data is None:
        try:
            data = read_source(path, read_limit(kind))
        except ReadError as e:
            return Input(name, kind or "mat", [], [diag("E112", str(e))])
    kind = kind or sniff(path, data)
    if len(data) > read_limit(kind):
        return Input(name, kind, [], [diag("E112", too_large(display_path(name), read_limit(kind)))])
    if kind == "bytes":
        from matc.readers.wire import decode_stream
        res = decode_stream(data, source=name)
        return Input(name, kind, list(res.materials), list(res.diagnostics))
    if kind == "vml":
        try:
            from matc.readers.vml import load_vml
        except ImportError:
            return Input(name, kind, [], [diag("E901", "this matc cannot read VML yet")])
        res = load_vml(data, name)
        return Input(name, kind, list(res.materials), list(res.diagnostics))
    text, errs = decode_text(data, name)
    if text is None:
        return Input(name, kind, [], errs)
    remember_source(name, text)
    if kind == "json":
        from matc.readers.json_graph import from_json
        program, diags = from_json(text, name)
        return Input(name, kind, list(program.materials) if program else [], list(diags))
    from matc.frontend.loader import load_source
    loaded = load_source(text, name, import_path, approx_error, range_context)
    return Input(name, kind, loaded.materials, loaded.diagnostics, loaded.imports)
