"""Every input matc reads, by kind: language source, matc JSON, protocol
bytes, VML.  Each loader turns its input into materials plus diagnostics and
never raises on bad input."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .diagnostics import Diagnostic, diag
from .report import remember_source

KINDS = ("mat", "json", "bytes", "vml")
_EXT = {".mat": "mat", ".json": "json", ".bin": "bytes", ".bytes": "bytes", ".verse": "bytes",
        ".vml": "vml", ".xml": "vml"}


@dataclass
class Input:
    """One input file, read into materials."""
    path: str                      # as given; "<stdin>" for -
    kind: str
    materials: list = field(default_factory=list)
    diagnostics: list = field(default_factory=list)


def sniff(path: str, data: bytes) -> str:
    ext = Path(path).suffix.lower()
    if ext in _EXT:
        return _EXT[ext]
    head = data.lstrip()[:64]
    if head.startswith(b"{"):
        return "json"
    if head.startswith(b"<"):
        return "vml"
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return "bytes"
    if data[:1] in (b"\x0a", b"\x44"):
        return "bytes"
    return "mat"


def read_input(path: str, kind: Optional[str] = None) -> Input:
    name = "<stdin>" if path == "-" else path
    try:
        data = sys.stdin.buffer.read() if path == "-" else Path(path).read_bytes()
    except OSError as e:
        return Input(name, kind or "mat", [], [diag("E112", f"cannot read {path}: {e.strerror or e}")])
    kind = kind or sniff(path, data)
    if kind == "bytes":
        from .backends.wire_decode import decode_stream
        res = decode_stream(data, source=name)
        return Input(name, kind, list(res.materials), list(res.diagnostics))
    if kind == "vml":
        try:
            from .frontend.vml import load_vml
        except ImportError:
            return Input(name, kind, [], [diag("E901", "this matc cannot read VML yet")])
        res = load_vml(data, name)
        return Input(name, kind, list(res.materials), list(res.diagnostics))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        from .ir import Span
        return Input(name, kind, [], [diag("E112", f"{name} is not UTF-8 text (byte 0x{data[e.start]:02x})",
                                           Span(name, line, col, line, col + 1))])
    remember_source(name, text)
    if kind == "json":
        from .backends.json_graph import from_json
        program, diags = from_json(text, name)
        return Input(name, kind, list(program.materials) if program else [], list(diags))
    from .frontend.loader import load_source
    loaded = load_source(text, name)
    return Input(name, kind, loaded.materials, loaded.diagnostics)
