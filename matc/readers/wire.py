"""Reading material commands back from bytes, as the reference receiver does.

This is the round-trip oracle for :mod:`matc.backends.wire` and the way matc
reads bytes captured from other Verse software.  :func:`decode_stream` never
raises: every problem is a diagnostic whose span is the byte range involved
(``Span(source, 1, offset + 1, 1, end + 1)``; messages say "byte N", counted
from 0).

It follows the reference implementation (shared/spec/wire-format.md):

* Commands carry no length, so after a command that cannot be parsed (the
  input ends inside it: E500; an id other than node_create 10 and
  m_fragment_create 68: E501) the rest cannot be parsed either.  Decoding
  stops there, keeping what came before, as a receiver drops the rest of the
  packet.
* node_create of type 2 declares a material node; other node types are
  skipped.  Fragment commands for a node nobody declared are accepted (matc's
  own output declares nodes only on request).
* An m_fragment_create with type above 15 destroys the fragment; a create for
  an existing (node, frag id) replaces it; frag id 0xFFFF takes the lowest free
  slot from 0; an explicit id more than 32 past the node's table is treated as
  0xFFFF.  The table grows in steps of 32 slots, as the reference server's does.
* Strings: at most 15 characters, then exactly one more byte is taken as the
  terminator.  A 16-character name therefore leaves the reader one byte out of
  step, exactly like the reference; matc says so (E202) and reads on.
* Ramps: at most 48 points and at most as many as the remaining bytes hold;
  point_count is lowered to what was read (reported: E500 / E502) and reading
  goes on after the last point read.
* Links: graph ids are the wire fragment ids.  0xFFFF is None; any other id is
  kept even when no fragment has it, so that the validator reports it (E206).
* Enumeration bytes the protocol does not define are kept as plain ints for the
  validator (E201); a boolean byte other than 0 and 1 reads as true, with a
  warning.
"""
from __future__ import annotations

import heapq
import struct
from dataclasses import dataclass, field
from typing import Optional

from matc.diagnostics import Diagnostic, Severity, diag
from matc.ir.fragments import (BOOL, ENUM, FRAGMENT_CLASSES, MATRIX16, NAME, NAME_MAX_BYTES, NODE,
                  RAMP_POINTS, REAL, REF, Fragment, FragmentType, Material, RampPoint, Span,
                  wire_fields)
from matc.ir.formats import (CMD_FRAGMENT_CREATE, CMD_NODE_CREATE, NO_LINK, NODE_TYPE_MATERIAL,
                   REAL64_ORDERS, U32_ANY)

RAMP_READ_MAX = 48          # what the reference receiver reads at most
TABLE_STEP = 32             # the reference server grows a node's table by 32 slots
MAX_SLOT = 0xFFFE           # 0xFFFF cannot name a slot: it means "choose one"

_U16 = struct.Struct(">H")
_U32 = struct.Struct(">I")
_WORDS = struct.Struct(">II")
_BE_DOUBLE = struct.Struct(">d")
_LE_BITS = struct.Struct("<Q")
_LE_DOUBLE = struct.Struct("<d")

NODE_TYPES = ("object", "geometry", "material", "bitmap", "text", "curve", "audio")


@dataclass(frozen=True)
class DecodeResult:
    """What a byte stream holds: one Material per material node id seen (in
    first-seen order, named ``node<ID>``), and what went wrong."""
    materials: tuple[Material, ...]
    diagnostics: list[Diagnostic] = field(default_factory=list)
    node_ids: tuple[int, ...] = ()
    consumed: int = 0        # bytes parsed before decoding stopped (len(data) if it did not)


class _Truncated(Exception):
    """The input ends inside a field; internal, turned into E500."""

    def __init__(self, offset: int, need: int, what: str):
        self.offset, self.need, self.what = offset, need, what


@dataclass
class _Node:
    """A material node's fragment table as the reference server keeps it."""
    node_id: int
    span: Span
    slots: dict[int, Fragment] = field(default_factory=dict)
    size: int = 0                        # allocated slots, a multiple of 32
    free: list[int] = field(default_factory=list)   # min-heap of candidate free slots

    def grow_to(self, slot: int) -> None:
        while slot >= self.size:
            for s in range(self.size, min(self.size + TABLE_STEP, MAX_SLOT + 1)):
                heapq.heappush(self.free, s)
            self.size += TABLE_STEP

    def lowest_free(self) -> Optional[int]:
        # Lazy deletion: the heap may hold slots taken since they were pushed.
        while self.free:
            s = self.free[0]
            if s not in self.slots:
                return s
            heapq.heappop(self.free)
        if self.size > MAX_SLOT:
            return None
        return self.size

    def destroy(self, slot: int) -> bool:
        if self.slots.pop(slot, None) is None:
            return False
        heapq.heappush(self.free, slot)
        return True


class _Reader:
    def __init__(self, data: bytes, source: str, order: str):
        self.data, self.source, self.order = data, source, order
        self.pos = 0
        self.diags: list[Diagnostic] = []

    def span(self, start: int, end: int) -> Span:
        # end is exclusive; an empty range still marks one column
        return Span(self.source, 1, start + 1, 1, max(end, start + 1) + 1)

    def report(self, code: str, start: int, end: int, message: str,
               severity: Optional[Severity] = None) -> None:
        d = diag(code, f"byte {start}: {message}", self.span(start, end))
        if severity is not None:
            d = Diagnostic(d.code, d.message, d.span, d.notes, severity)
        self.diags.append(d)

    def take(self, n: int, what: str) -> bytes:
        if self.pos + n > len(self.data):
            raise _Truncated(self.pos, n, what)
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def u8(self, what: str) -> int:
        return self.take(1, what)[0]

    def u16(self, what: str) -> int:
        return _U16.unpack(self.take(2, what))[0]

    def u32(self, what: str) -> int:
        return _U32.unpack(self.take(4, what))[0]

    def real64(self, what: str) -> float:
        raw = self.take(8, what)
        if self.order == "reference":
            low, high = _WORDS.unpack(raw)
            return _LE_DOUBLE.unpack(_LE_BITS.pack(high << 32 | low))[0]
        return _BE_DOUBLE.unpack(raw)[0]

    def string16(self, what: str) -> str:
        start = self.pos
        chars = bytearray()
        while True:
            if self.pos >= len(self.data):
                raise _Truncated(start, len(chars) + 1, what)
            b = self.data[self.pos]
            self.pos += 1
            if b == 0:
                break
            if len(chars) == NAME_MAX_BYTES:
                # The reference takes this byte as the terminator, whatever it is.
                self.report("E202", start, self.pos,
                            f"{what} has no terminator after {NAME_MAX_BYTES} characters; "
                            f"the reference receiver takes byte {self.pos - 1} (0x{b:02x}) as "
                            "the terminator and reads the rest of the command out of step")
                break
            chars.append(b)
        try:
            return chars.decode("utf-8")
        except UnicodeDecodeError as e:
            self.report("E502", start, self.pos,
                        f"{what} is not valid UTF-8 (byte {start + e.start}); "
                        "undecodable bytes read as U+FFFD")
            return chars.decode("utf-8", errors="replace")


def _enum_value(enum, raw: int):
    try:
        return enum(raw)
    except ValueError:
        return raw          # kept for the validator (E201)


def _read_fields(r: _Reader, cls: type[Fragment], start: int) -> dict:
    values: dict = {}
    tname = cls.TYPE.name.lower()
    for wf in wire_fields(cls):
        what = f"{tname}.{wf.name}"
        k = wf.kind
        if k == REAL:
            values[wf.name] = r.real64(what)
        elif k == ENUM:
            values[wf.name] = _enum_value(wf.enum, r.u8(what))
        elif k == BOOL:
            at = r.pos
            b = r.u8(what)
            if b > 1:
                r.report("E502", at, at + 1, f"{what} is 0x{b:02x}, not 0 or 1; read as true",
                         Severity.WARNING)
            values[wf.name] = b != 0
        elif k == NODE:
            values[wf.name] = r.u32(what)
        elif k == NAME:
            values[wf.name] = r.string16(what)
        elif k == REF:
            v = r.u16(what)
            values[wf.name] = None if v == NO_LINK else v
        elif k == MATRIX16:
            values[wf.name] = tuple(r.real64(f"{what}[{i}]") for i in range(16))
        elif k == RAMP_POINTS:
            at = r.pos
            count = r.u8(f"{tname}.point_count")
            fit = (len(r.data) - r.pos) // 32
            n = min(count, RAMP_READ_MAX, fit)
            if count > RAMP_READ_MAX:
                r.report("E502", at, at + 1,
                         f"ramp point_count is {count}; the reference receiver reads "
                         f"{RAMP_READ_MAX} points and parses the rest as further commands")
            if n < min(count, RAMP_READ_MAX):
                r.report("E500", at, len(r.data),
                         f"ramp point_count is {count} but the input holds only {fit} points; "
                         f"the reference receiver reads {n}")
            pts = []
            for i in range(n):
                pos, red, green, blue = (r.real64(f"{what}[{i}]") for _ in range(4))
                pts.append(RampPoint(pos, red, green, blue))
            values[wf.name] = tuple(pts)
        else:  # pragma: no cover - ir.py defines the kinds
            raise AssertionError(k)
    return values


def decode_stream(data: bytes, *, source: str = "<bytes>",
                  real64_order: str = "reference") -> DecodeResult:
    """Decode a stream of material commands.  Never raises on any input."""
    r = _Reader(bytes(data), source, real64_order)
    if real64_order not in REAL64_ORDERS:
        r.report("E901", 0, 0, f"unknown real64 order {real64_order!r}; expected one of "
                               f"{', '.join(REAL64_ORDERS)}")
        return DecodeResult((), r.diags, (), 0)
    nodes: dict[int, _Node] = {}
    skipped_nodes: set[int] = set()

    def node_for(node_id: int, start: int) -> _Node:
        n = nodes.get(node_id)
        if n is None:
            n = nodes[node_id] = _Node(node_id, r.span(start, r.pos))
        return n

    while r.pos < len(r.data):
        start = r.pos
        cmd = r.data[start]
        try:
            if cmd == CMD_NODE_CREATE:
                _node_create(r, start, nodes, skipped_nodes, node_for)
            elif cmd == CMD_FRAGMENT_CREATE:
                _fragment_create(r, start, nodes, skipped_nodes, node_for)
            else:
                r.report("E501", start, start + 1,
                         f"command id {cmd} (0x{cmd:02x}) is not a material command matc reads "
                         f"(node_create {CMD_NODE_CREATE}, m_fragment_create "
                         f"{CMD_FRAGMENT_CREATE}); commands carry no length, so the remaining "
                         f"{len(r.data) - start} bytes cannot be parsed")
                break
        except _Truncated as t:
            have = len(r.data) - t.offset
            r.report("E500", start, len(r.data),
                     f"the input ends inside the command that starts here: {t.what} at byte "
                     f"{t.offset} needs {t.need} byte{'s' if t.need != 1 else ''}, "
                     f"{max(have, 0)} left")
            break
    materials = tuple(
        Material(f"node{n.node_id}", {s: n.slots[s] for s in sorted(n.slots)}, span=n.span)
        for n in nodes.values())
    return DecodeResult(materials, r.diags, tuple(nodes), r.pos)


def _node_create(r: _Reader, start: int, nodes, skipped_nodes, node_for) -> None:
    """Read one node_create: a material node is made known, any other kept as skipped."""
    r.pos += 1
    node_id = r.u32("node_create.node_id")
    ntype = r.u8("node_create.type")
    r.u8("node_create.owner")
    if ntype != NODE_TYPE_MATERIAL:
        # Not a material node: matc has nothing to read in it.
        if node_id not in nodes:
            skipped_nodes.add(node_id)
    elif node_id == U32_ANY:
        r.report("E502", start, r.pos, "node_create with node id 0xFFFFFFFF asks the "
                                        "server to choose an id; the commands that "
                                        "follow cannot name that node", Severity.WARNING)
    else:
        skipped_nodes.discard(node_id)
        node_for(node_id, start)


def _fragment_create(r: _Reader, start: int, nodes, skipped_nodes, node_for) -> None:
    """Read one m_fragment_create (a type past OUTPUT is a destroy) and apply it."""
    r.pos += 1
    node_id, frag_id, frag = _fragment_fields(r, start)
    _apply(r, nodes, skipped_nodes, node_for, start, node_id, frag_id, frag)


def _fragment_fields(r: _Reader, start: int) -> tuple:
    """(node id, fragment id, the fragment or None for a destroy) of the
    m_fragment command whose fields start at ``r.pos`` (its byte at ``start``)."""
    node_id = r.u32("m_fragment.node_id")
    frag_id = r.u16("m_fragment.frag_id")
    ftype = r.u8("m_fragment.type")
    frag = None
    if ftype <= FragmentType.OUTPUT:
        cls = FRAGMENT_CLASSES[FragmentType(ftype)]
        frag = cls(**_read_fields(r, cls, start), span=r.span(start, r.pos))
    return node_id, frag_id, frag


def _apply(r: _Reader, nodes, skipped_nodes, node_for, start: int, node_id: int,
           frag_id: int, frag: Optional[Fragment]) -> None:
    """Apply one parsed m_fragment_create / destroy to the node tables."""
    if node_id == U32_ANY:
        r.report("E502", start, r.pos, "fragment command for node 0xFFFFFFFF, which names no "
                                       "node; ignored", Severity.WARNING)
        return
    if node_id in skipped_nodes:
        r.report("E502", start, r.pos, f"fragment command for node {node_id}, which was "
                                       "created as a node of another type; ignored",
                 Severity.WARNING)
        return
    node = node_for(node_id, start)
    if frag is None:
        if frag_id == NO_LINK or not node.destroy(frag_id):
            r.report("E502", start, r.pos, f"destroy of fragment {frag_id} of node {node_id}, "
                                           "which does not exist; nothing to do", Severity.NOTE)
        return
    if frag_id != NO_LINK and frag_id > node.size + TABLE_STEP:
        frag_id = NO_LINK      # the reference server's rule
    if frag_id == NO_LINK:
        slot = node.lowest_free()
        if slot is None:
            r.report("E209", start, r.pos, f"node {node_id} has no free fragment slot left; "
                                           "fragment dropped")
            return
        frag_id = slot
    node.grow_to(frag_id)
    node.slots[frag_id] = frag


@dataclass(frozen=True)
class FragmentCommand:
    """One m_fragment_create / destroy read in place (a live stream: the ids
    are the sender's, applied by the caller, not renumbered here)."""
    node_id: int
    frag_id: int
    fragment: Optional[Fragment]      # None: destroy (type above 15)
    end: int                          # offset just past the command
    diagnostics: tuple = ()


def read_fragment_command(data: bytes, pos: int, *, source: str = "<bytes>",
                          real64_order: str = "reference") -> FragmentCommand | list[Diagnostic]:
    """The m_fragment command at ``data[pos]`` (its command byte, 68), read with
    the same field checks as :func:`decode_stream`.  Never raises: a command
    the bytes cannot hold gives the diagnostics (E500) instead."""
    r = _Reader(data, source, real64_order)
    r.pos = pos + 1
    try:
        node_id, frag_id, frag = _fragment_fields(r, pos)
    except _Truncated as t:
        r.report("E500", pos, len(data), f"the input ends inside the command that starts here: {t.what} "
                                         f"at byte {t.offset} needs {t.need} byte{'s' if t.need != 1 else ''}")
        return r.diags
    return FragmentCommand(node_id, frag_id, frag, r.pos, tuple(r.diags))


_FIXED_SIZES = {REAL: 8, ENUM: 1, BOOL: 1, NODE: 4, REF: 2, MATRIX16: 128}


def fragment_command_length(data: bytes, pos: int) -> Optional[int]:
    """How many bytes the m_fragment command at ``data[pos]`` takes, read as
    :func:`read_fragment_command` reads it but without building the fragment
    (for commands a client only needs to step over); None when it is cut short."""
    at = pos + 8
    if at > len(data):
        return None
    ftype = data[pos + 7]
    if ftype > FragmentType.OUTPUT:
        return at - pos
    for wf in wire_fields(FRAGMENT_CLASSES[FragmentType(ftype)]):
        size = _FIXED_SIZES.get(wf.kind)
        if size is not None:
            at += size
        elif wf.kind == NAME:
            end = data.find(b"\0", at, at + NAME_MAX_BYTES + 1)
            at = (end if end >= 0 else at + NAME_MAX_BYTES) + 1
        else:           # RAMP_POINTS, as _read_fields reads them
            if at >= len(data):
                return None
            count = data[at]
            at += 1
            at += 32 * min(count, RAMP_READ_MAX, (len(data) - at) // 32)
        if at > len(data):
            return None
    return at - pos
