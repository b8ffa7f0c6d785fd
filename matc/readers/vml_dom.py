"""A small DOM for VML: the document as Elements with the lines and columns
diagnostics point at, read with xml.parsers.expat (standard library only)."""
from __future__ import annotations

import re
import xml.parsers.expat as expat
from dataclasses import dataclass, field
from typing import Optional

from matc.diagnostics import Note, diag
from matc.ir.fragments import Span


@dataclass(eq=False)
class Element:
    tag: str
    attrs: dict
    line: int
    col: int                      # 1-based
    children: list = field(default_factory=list)
    parts: list = field(default_factory=list)   # character data
    closed: bool = False
    text_line: int = 0            # where the character data starts (line, 1-based column)
    text_col: int = 0
    end_line: int = 0             # the line of the end tag

    @property
    def text(self) -> str:
        return "".join(self.parts)

    def span(self, file: str) -> Span:
        return Span(file, self.line, self.col, self.line, self.col + len(self.tag) + 1)

    def find(self, tag: str) -> Optional["Element"]:
        for c in self.children:
            if c.tag == tag:
                return c
        return None


def _parse_xml(data: bytes, file: str, diags: list) -> tuple[Optional[Element], str]:
    """The document as Elements, and its text (for carets under diagnostics)."""
    from matc.system.inputs import without_bom
    data = without_bom(data)    # expat would count it as a column of line 1
    encoding = None
    if not _declares_encoding(data):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as e:
            line = data[:e.start].count(b"\n") + 1
            diags.append(diag("W609", f"{file} declares no encoding and is not UTF-8 (byte 0x{data[e.start]:02x} "
                                      f"on line {line}); read as Latin-1",
                              Span(file, line, 1, line, 2)))
            encoding = "ISO-8859-1"
    root_holder: list[Element] = []
    stack: list[Element] = []
    p = expat.ParserCreate(encoding)

    def start(tag, attrs):
        el = Element(tag, attrs, p.CurrentLineNumber, p.CurrentColumnNumber + 1)
        if stack:
            stack[-1].children.append(el)
        else:
            root_holder.append(el)
        stack.append(el)

    def end(tag):
        el = stack.pop()
        el.closed = True
        el.end_line = p.CurrentLineNumber

    def chars(text):
        if stack:
            el = stack[-1]
            if not el.parts:
                el.text_line, el.text_col = p.CurrentLineNumber, p.CurrentColumnNumber + 1
            el.parts.append(text)

    p.StartElementHandler = start
    p.EndElementHandler = end
    p.CharacterDataHandler = chars
    # Unbuffered: with buffering, expat reports the position of the event that
    # flushes the text (the end tag), not where the text starts.
    p.buffer_text = False
    try:
        p.Parse(data, True)
    except expat.ExpatError as e:
        cut = [el for el in stack if el.tag == "node-material"]
        notes = [Note(f"material node {el.attrs.get('id', '?')} is cut off by this error and is not converted",
                      el.span(file)) for el in cut]
        diags.append(diag("E600", f"the XML is not well formed: {expat.ErrorString(e.code)}; "
                                  f"what comes before line {e.lineno} still converts",
                          Span(file, e.lineno, e.offset + 1, e.lineno, e.offset + 2), notes))
    try:
        text = data.decode(encoding or _declared_encoding(data) or "utf-8", errors="replace")
    except LookupError:
        text = data.decode("latin-1")
    return (root_holder[0] if root_holder else None), text


_DECL = re.compile(rb"^\s*<\?xml[^>]*encoding\s*=\s*[\"']([A-Za-z0-9._-]+)[\"']")


def _declared_encoding(data: bytes) -> Optional[str]:
    m = _DECL.match(data[:200])
    return m.group(1).decode("ascii") if m else None


def _declares_encoding(data: bytes) -> bool:
    return _declared_encoding(data) is not None or data[:2] in (b"\xff\xfe", b"\xfe\xff")
