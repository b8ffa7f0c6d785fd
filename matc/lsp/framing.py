"""Reading Language Server Protocol messages off a byte stream, forgivingly.

pygls's reader wants ``Content-Length: N\\r\\n`` exactly and, on anything
else, waits for ever: one bad frame silenced the server.  This reader takes
header names in any case, with or without the space, lines ended by LF
alone, and a body whose declared length is wrong: a body is the JSON value
that follows the headers, and the declared length only says where to look
first.  What cannot be read as a message is skipped up to the next
``Content-Length`` header, and said once (``Frame.notes``).  A frame it
cannot make sense of still yields an ``Invalid`` (with the request id when one
can be seen), so that the client hears a -32700 instead of waiting.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any, Optional

from matc.limits import MAX_TEXT_BYTES

#: The largest message read: a document at matc's size limit, escaped into
#: JSON (a newline or a quote takes two bytes), with room for the envelope.
MAX_MESSAGE = 2 * MAX_TEXT_BYTES + (1 << 20)
#: Bytes that are no message, skipped in one go, before the reader gives up.
MAX_GARBAGE = MAX_MESSAGE
MAX_HEADER_LINE = 4096
_CHUNK = 1 << 16
_WS = b" \t\r\n"
_HEADER = re.compile(rb"([A-Za-z][A-Za-z0-9_-]*)[ \t]*:[ \t]*(.*?)[ \t]*")
_LENGTH_ANYWHERE = re.compile(rb"content-length[ \t]*:", re.I)
# The id of a request, seen before its params (a cancel's params hold an id too).
_ID = re.compile(r'"id"\s*:\s*(-?\d+|"(?:[^"\\]|\\.)*")')
_DECODER = json.JSONDecoder()


@dataclass
class Invalid:
    """A frame whose body is not JSON: answered with a parse error."""
    id: Any
    reason: str


@dataclass
class Frame:
    value: Any = None                   # the JSON value of the message
    invalid: Optional[Invalid] = None
    notes: list = field(default_factory=list)


class FrameReader:
    """``read()`` gives the next Frame, or None at the end of the input
    (``end_reason`` says why when that end is not a clean one)."""

    def __init__(self, stream, limit: int = MAX_MESSAGE):
        self.stream, self.limit = stream, limit
        self.buf = bytearray()
        self.eof = False
        self.end_reason: Optional[str] = None
        self._notes: list = []
        self._lost = False               # the last frame left the stream mid-message

    # -- the stream ---------------------------------------------------------
    def _fill(self) -> bool:
        if self.eof:
            return False
        read = getattr(self.stream, "read1", None) or self.stream.read
        chunk = read(_CHUNK)
        if not chunk:
            self.eof = True
            return False
        self.buf += chunk
        return True

    def _take(self, n: int) -> bytes:
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out

    # -- messages -----------------------------------------------------------
    def read(self) -> Optional[Frame]:
        self._notes = []
        while True:
            if self._lost:
                self._lost = False
                if not self._resync():
                    return None
            if not self._skip_blank():
                if self._notes and self.end_reason is None:
                    self.end_reason = "; ".join(self._notes)
                return None
            if self.buf[:1] in (b"{", b"["):
                self._notes.append("a message without headers")
                return self._frame(self._unframed())
            headers = self._headers()
            if headers is None:
                if not self._resync():
                    return None
                continue
            length = headers.get("content-length")
            if length is not None and length.isdigit():
                if int(length) <= self.limit:
                    return self._frame(self._body(int(length)))
                return self._frame(self._too_large(int(length)))
            self._notes.append("a message without a Content-Length" if length is None
                               else f"a Content-Length that is no number ({length[:40]!r})")
            if not self._skip_blank():
                self.end_reason = "the input ended after a message's headers"
                return None
            if self.buf[:1] in (b"{", b"["):
                return self._frame(self._unframed())
            if not self._resync():
                return None

    def _frame(self, got) -> Frame:
        notes = self._notes
        return Frame(invalid=got, notes=notes) if isinstance(got, Invalid) else Frame(value=got, notes=notes)

    def _skip_blank(self) -> bool:
        """Drop the white space before a message; False at the end of input."""
        while True:
            i = 0
            while i < len(self.buf) and self.buf[i] in _WS:
                i += 1
            del self.buf[:i]
            if self.buf:
                return True
            if not self._fill():
                return False

    def _line(self) -> Optional[bytes]:
        while True:
            i = self.buf.find(b"\n")
            if i >= 0:
                return self._take(i + 1)
            if len(self.buf) > MAX_HEADER_LINE or not self._fill():
                return None

    def _headers(self) -> Optional[dict]:
        """The headers up to the blank line, names in lower case; None when a
        line is no header (it is left in the buffer for _resync to search)."""
        headers: dict = {}
        while True:
            line = self._line()
            if line is None:
                self._notes.append("bytes that are no header")
                return None
            text = line.rstrip(b"\r\n")
            if not text.strip():
                return headers
            m = _HEADER.fullmatch(text)
            if m is None:
                self.buf[:0] = line
                self._notes.append("bytes that are no header")
                return None
            headers[m[1].decode("ascii").lower()] = m[2].decode("latin-1")

    def _resync(self) -> bool:
        """Skip to the next Content-Length header; False (and why, in
        end_reason) when the input ends first or too much is no message."""
        skipped = 0
        start = 1 if _LENGTH_ANYWHERE.match(self.buf) else 0    # not the header that failed
        while True:
            m = _LENGTH_ANYWHERE.search(self.buf, start)
            if m is not None:
                skipped += m.start()
                del self.buf[:m.start()]
                self._notes.append(f"{skipped} bytes skipped to the next header")
                return True
            keep = min(len(self.buf), 32)       # a header cut in two by a read
            skipped += len(self.buf) - keep
            del self.buf[:len(self.buf) - keep]
            start = 0
            if skipped > MAX_GARBAGE:
                self.end_reason = f"{skipped} bytes without a message header: the stream cannot be resynchronised"
                return False
            if not self._fill():
                self.end_reason = "the input ended inside bytes that are no message"
                return False

    def _body(self, n: int):
        """The message whose headers said n bytes: the JSON value there, also
        when n is wrong (a value that ends sooner, or goes on longer)."""
        while len(self.buf) < n:
            if self._complete_value():
                break               # a longer length than the value: do not wait for bytes never sent
            if not self._fill():
                break
        body = bytes(self.buf[:n])
        try:
            value = json.loads(body)
        except (ValueError, RecursionError):
            pass
        else:
            del self.buf[:n]
            return value
        text = body.decode("utf-8", "surrogateescape")
        try:
            value, end = _DECODER.raw_decode(text)
        except json.JSONDecodeError as e:
            if _truncated(e, text):
                self._notes.append(f"a Content-Length of {n}, shorter than its message")
                return self._unframed()
            del self.buf[:n]
            return Invalid(_guess_id(text), f"the message is not JSON: {e.msg} at byte {e.pos}")
        except RecursionError:
            del self.buf[:n]
            return Invalid(_guess_id(text), "the message nests too deeply")
        used = len(text[:end].encode("utf-8", "surrogateescape"))
        self._notes.append(f"a Content-Length of {n}, longer than its message ({used} bytes)")
        del self.buf[:used]
        return value

    def _complete_value(self) -> bool:
        """Whether the buffer already holds one whole JSON value (tried only
        when it ends with a closing brace, so a big body is not decoded per read)."""
        tail = bytes(self.buf[-64:]).rstrip(_WS)
        if not tail.endswith((b"}", b"]")):
            return False
        try:
            _DECODER.raw_decode(bytes(self.buf).decode("utf-8", "surrogateescape"))
            return True
        except (ValueError, RecursionError):
            return False

    def _unframed(self):
        """The JSON value at the start of the buffer, read until it is whole,
        or until the next header shows it never will be."""
        while True:
            text = bytes(self.buf).decode("utf-8", "surrogateescape")
            try:
                value, end = _DECODER.raw_decode(text)
            except json.JSONDecodeError as e:
                if not _truncated(e, text) or len(self.buf) > self.limit:
                    self._lost = True
                    return Invalid(_guess_id(text), f"the message is not JSON: {e.msg}")
                header = _LENGTH_ANYWHERE.search(self.buf)
                if header is not None:
                    del self.buf[:header.start()]
                    return Invalid(_guess_id(text), "the message ends before its JSON does")
                if not self._fill():
                    self.buf.clear()
                    return Invalid(_guess_id(text), "the input ends inside a message")
                continue
            except RecursionError:
                self._lost = True
                return Invalid(_guess_id(text), "the message nests too deeply")
            del self.buf[:len(text[:end].encode("utf-8", "surrogateescape"))]
            return value

    def _too_large(self, n: int) -> Invalid:
        """Skip a message over the limit without holding it; its id, if its
        first bytes show it, gets the error."""
        while len(self.buf) < min(n, 4096) and self._fill():
            pass
        head = bytes(self.buf[:4096]).decode("utf-8", "replace")
        left = n
        while left > 0:
            step = min(left, len(self.buf))
            del self.buf[:step]
            left -= step
            if left and not self._fill():
                break
        return Invalid(_guess_id(head), f"the message is {n} bytes, more than the {self.limit} matc lsp reads")


def _truncated(e: json.JSONDecodeError, text: str) -> bool:
    """Whether the JSON text stops short (more bytes could complete it: a
    string, an escape or a word cut off), rather than going wrong."""
    rest = text[e.pos:].rstrip()
    return (not rest or e.msg.startswith("Unterminated string") or ("escape" in e.msg and len(rest) < 6)
            or any(word.startswith(rest) for word in ("true", "false", "null")))


def _guess_id(text: str):
    head = text.split('"params"', 1)[0]
    m = _ID.search(head)
    if m is None:
        return None
    try:
        return json.loads(m[1])
    except ValueError:
        return None
