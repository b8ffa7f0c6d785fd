"""The system commands a material client sends and reads, and the split of a
datagram's body into commands (shared/spec/verse-session.md; the layouts are
those of the specification's protocol/commands-s.xml).

Material commands are not defined here: they are matc.backends.wire's (to
send) and matc.readers.wire's (to read, with its checks) - one definition of
their bytes.  A command carries no length, so a body is read command by
command; one that cannot be read ends the body, as in the reference receiver,
and is reported (W942), never raised.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from urllib.parse import quote
from typing import Optional, Union

from matc.backends.wire import CMD_FRAGMENT_CREATE, CMD_NODE_CREATE, NODE_TYPE_MATERIAL
from matc.diagnostics import Diagnostic, Severity, Span
from matc.ir.fragments import Fragment
from matc.readers.wire import fragment_command_length, read_fragment_command

CMD_CONNECT, CMD_ACCEPT, CMD_TERMINATE = 0, 1, 2
CMD_ERROR_MESSAGE = 6
CMD_ACK, CMD_NAK = 7, 8
CMD_INDEX_SUBSCRIBE = 9
CMD_NODE_SUBSCRIBE = 11
CMD_TAG_GROUP_CREATE, CMD_TAG_GROUP_SUBSCRIBE = 16, 17
CMD_NODE_NAME_SET = 19
OWNER_MINE = 1
OWNER_DESTROY = 0xFF          # node_create with owner ~0 is node_destroy
NODE_ANY = 0xFFFFFFFF
NAME_SIZE, LONG_NAME_SIZE = 16, 512
NODE_NAME_MAX = LONG_NAME_SIZE - 1

_U8, _U16, _U32 = struct.Struct(">B"), struct.Struct(">H"), struct.Struct(">I")


def _string(s: str, size: int) -> bytes:
    raw = s.encode("utf-8")[:size]
    return raw.split(b"\0", 1)[0] + b"\0"


def ack(packet_id: int) -> bytes:
    return _U8.pack(CMD_ACK) + _U32.pack(packet_id)


def nak(packet_id: int) -> bytes:
    return _U8.pack(CMD_NAK) + _U32.pack(packet_id)


def node_index_subscribe(node_types: tuple[int, ...]) -> bytes:
    mask = 0
    for t in node_types:
        mask |= 1 << t
    return _U8.pack(CMD_INDEX_SUBSCRIBE) + _U32.pack(mask)


def node_create_material() -> bytes:
    """node_create asking for a new material node; the server picks the id."""
    return _U8.pack(CMD_NODE_CREATE) + _U32.pack(NODE_ANY) + _U8.pack(NODE_TYPE_MATERIAL) + _U8.pack(OWNER_MINE)


def node_destroy(node_id: int) -> bytes:
    return _U8.pack(CMD_NODE_CREATE) + _U32.pack(node_id) + _U8.pack(0xFF) + _U8.pack(OWNER_DESTROY)


def node_subscribe(node_id: int, on: bool = True) -> bytes:
    return _U8.pack(CMD_NODE_SUBSCRIBE) + _U32.pack(node_id) + _U8.pack(1 if on else 0)


def node_name_set(node_id: int, name: str) -> bytes:
    return _U8.pack(CMD_NODE_NAME_SET) + _U32.pack(node_id) + _string(name, NODE_NAME_MAX)


def fragment_destroy(node_id: int, frag_id: int) -> bytes:
    return _U8.pack(CMD_FRAGMENT_CREATE) + _U32.pack(node_id) + _U16.pack(frag_id) + _U8.pack(0xFF)


def connect_terminate(bye: str) -> bytes:
    return _U8.pack(CMD_TERMINATE) + _string(bye, NODE_NAME_MAX)


def address(cmd: bytes):
    """What a newer command replaces (the reference queue's "address"): the
    command id and the ids before its values; None: every one counts (node_create
    of a new node, which two calls mean twice)."""
    c = cmd[0]
    if c == CMD_FRAGMENT_CREATE:
        return cmd[:7]
    if c == CMD_NODE_SUBSCRIBE:
        return cmd[:6]          # unsubscribe then subscribe (a read-back) must both go
    if c == CMD_NODE_NAME_SET:
        return cmd[:5]
    if c == CMD_NODE_CREATE and cmd[1:5] != b"\xff\xff\xff\xff":
        return cmd[:5]          # destroy of a known node
    if c == CMD_INDEX_SUBSCRIBE:
        return cmd[:1]
    return None


# --------------------------------------------------------------------------- reading a body


@dataclass(frozen=True)
class Ack:
    packet_id: int


@dataclass(frozen=True)
class Nak:
    packet_id: int


@dataclass(frozen=True)
class NodeCreated:
    node_id: int
    node_type: int
    owner: int


@dataclass(frozen=True)
class NodeDestroyed:
    node_id: int


@dataclass(frozen=True)
class NodeNamed:
    node_id: int
    name: str


@dataclass(slots=True)
class FragmentSet:
    """An m_fragment_create (``fragment`` set) or destroy (``fragment`` None)
    as received; ``raw``: its bytes, what read-back compares bit for bit.
    Plain slots, not frozen: a push makes one per fragment echoed."""
    node_id: int
    frag_id: int
    fragment: Optional[Fragment]
    raw: bytes


@dataclass(slots=True)
class Listed:
    """An m_fragment_create or destroy for a node whose fragments the caller
    steps over for now (``skip``): its bytes, not read; the caller may read
    them later (matc.verse.session: a node subscribed to learn its name)."""
    node_id: int
    frag_id: int
    raw: bytes


@dataclass(frozen=True)
class Taken:
    """``count`` echoes the caller of read_body stored in place (``taken``):
    one event per datagram, so that the datagram is acknowledged as one that
    carried commands."""
    count: int


@dataclass(frozen=True)
class Terminated:
    message: str


@dataclass(frozen=True)
class Ignored:
    """A command a material client has no use for (tag groups, subscriptions,
    error messages), read past."""
    cmd: int


Event = Union[Ack, Nak, NodeCreated, NodeDestroyed, NodeNamed, FragmentSet, Listed, Taken, Terminated, Ignored]


class _Short(Exception):
    pass


class _Body:
    def __init__(self, data: bytes, pos: int):
        self.data, self.pos = data, pos

    def take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise _Short()
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def u8(self) -> int:
        return self.take(1)[0]

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def string(self, size: int) -> str:
        # as the reference unpacker: at most size - 1 characters, then one more byte
        end = self.data.find(b"\0", self.pos, self.pos + size - 1)
        if end < 0:
            end = min(self.pos + size - 1, len(self.data))
        raw = self.data[self.pos:end]
        if end >= len(self.data):
            raise _Short()
        self.pos = end + 1
        return raw.decode("utf-8", "replace")


# --------------------------------------------------------------------------- where server data is

def server_url(source: str) -> str:
    """``verse://HOST:PORT`` of the server ``source`` (its HOST:PORT)."""
    return f"verse://{source}"


def node_place(source: str, node_id: int, name: Optional[str] = None) -> str:
    """Where a diagnostic about a node's data points: ``verse://HOST:PORT/node/NAME``
    (the name percent-encoded), or ``.../node-id/ID`` while no name is known."""
    if name:
        return f"{server_url(source)}/node/{quote(name, safe='')}"
    return f"{server_url(source)}/node-id/{node_id}"


def fragment_place(source: str, node_id: int, frag_id: int, name: Optional[str] = None) -> str:
    """``node_place(...)/fragment/ID``: the "file" of one fragment's command, its
    bytes the one line (column N is byte N - 1 of the m_fragment_create)."""
    return f"{node_place(source, node_id, name)}/fragment/{frag_id}"


def at_place(place: str) -> Span:
    return Span(place, 1, 1, 1, 1)


def bad_data(source: str, message: str, place: Optional[str] = None) -> Diagnostic:
    """W942 about what the server sent: at ``place`` (node_place or
    fragment_place) where the data names a node, else the message names the
    server (a datagram has no place a person can open)."""
    from matc.diagnostics import diag
    if place is not None:
        d = diag("W942", message, at_place(place))
    else:
        d = diag("W942", f"{server_url(source)}: {message}")
    return Diagnostic(d.code, d.message, d.span, d.notes, Severity.WARNING)


def read_body(data: bytes, *, source: str = "server", start: int = 4,
              known=None, skip=None, taken=None, names=None) -> tuple[list[Event], list[Diagnostic]]:
    """The commands of one decrypted datagram (``data``: the whole datagram,
    its id first).  Never raises; what cannot be read is reported (W942) and
    ends the body.  ``known(address)``: the (bytes, Fragment) pairs matc sent
    to that node and fragment id (the first 7 bytes of the command); an echo
    of exactly those bytes is taken as that fragment without decoding again
    (they were encoded from a checked graph), anything else is read with the
    reader's checks.  ``skip(node_id)``: true for a node whose fragments the
    caller does not read now; they are stepped over, not decoded (a Listed
    event each, with the bytes).  ``taken(data,
    at)``: the caller takes the run of m_fragment_creates from ``at`` itself
    (echoes it recognises) and says (where the run ends, how many), or None
    when it takes none; asked only until the first event other than an ACK
    or NAK, so that what the caller takes never overtakes an event it has
    still to apply.  ``names(node_id)``: the
    node's name where known, for the place of a diagnostic (fragment_place)."""
    events: list[Event] = []
    diags: list[Diagnostic] = []
    b = _Body(data, start)
    end = len(data)
    took = 0
    while b.pos < end:
        at = b.pos
        cmd = data[at]
        b.pos = at + 1
        try:
            ev = None
            if cmd == CMD_FRAGMENT_CREATE:
                # the echo of what matc sent first: most of a push's traffic
                if taken is not None:
                    run = taken(data, at)
                    if run is not None:
                        b.pos, n = run
                        took += n
                        continue
                if known is not None:
                    ev = _echo(b, data, at, known)
                if ev is None and skip is not None and end >= at + 5 and skip(_U32.unpack_from(data, at + 1)[0]):
                    ev = _listed(b, data, at)
            if ev is None:
                ev = _read_command(b, cmd, data, at, source, diags, names)
        except _Short:
            place = _command_place(data, at, source, names)
            diags.append(bad_data(source, f"command {cmd} at byte {at} of a {len(data)}-byte datagram "
                                      "is cut short; the rest of the datagram is dropped", place))
            break
        if ev is None:
            diags.append(bad_data(source, f"command id {cmd} at byte {at} is not one matc reads; commands "
                                      f"carry no length, so the remaining {len(data) - at} bytes are dropped"))
            break
        events.append(ev)
        if taken is not None and not isinstance(ev, (Ack, Nak)):
            taken = None
    if took:
        events.append(Taken(took))
    return events, diags


def _listed(b: _Body, data: bytes, at: int) -> Listed:
    """The m_fragment command at ``data[at]`` stepped over, its bytes kept unread."""
    n = fragment_command_length(data, at)
    if n is None:
        raise _Short()
    b.pos = at + n
    return Listed(_U32.unpack_from(data, at + 1)[0], _U16.unpack_from(data, at + 5)[0], bytes(data[at:at + n]))


def _echo(b: _Body, data: bytes, at: int, known) -> Optional[Event]:
    for raw, frag in known(data[at:at + 7]):
        if data.startswith(raw, at):
            b.pos = at + len(raw)
            return FragmentSet(int.from_bytes(raw[1:5], "big"), int.from_bytes(raw[5:7], "big"), frag, raw)
    return None


def _command_place(data: bytes, at: int, source: str, names) -> Optional[str]:
    """fragment_place of the m_fragment_create at ``data[at]`` if its ids can be read."""
    if data[at] != CMD_FRAGMENT_CREATE or len(data) < at + 7:
        return None
    node_id = int.from_bytes(data[at + 1:at + 5], "big")
    return fragment_place(source, node_id, int.from_bytes(data[at + 5:at + 7], "big"),
                          names(node_id) if names is not None else None)


def _read_command(b: _Body, cmd: int, data: bytes, at: int, source: str, diags, names=None) -> Optional[Event]:
    if cmd == CMD_ACK:
        return Ack(b.u32())
    if cmd == CMD_NAK:
        return Nak(b.u32())
    if cmd == CMD_NODE_CREATE:
        node_id, ntype, owner = b.u32(), b.u8(), b.u8()
        if owner == OWNER_DESTROY or ntype >= 7:
            return NodeDestroyed(node_id)
        return NodeCreated(node_id, ntype, owner)
    if cmd == CMD_NODE_NAME_SET:
        node_id = b.u32()
        return NodeNamed(node_id, b.string(LONG_NAME_SIZE))
    if cmd == CMD_FRAGMENT_CREATE:
        # read on its own, so that what the reader reports (and the fragment's
        # span) is at fragment_place, its column a byte of this command
        place = _command_place(data, at, source, names)
        if place is None:
            raise _Short()
        got = read_fragment_command(data[at:], 0, source=place)
        if isinstance(got, list):
            raise _Short()
        diags.extend(got.diagnostics)
        b.pos = at + got.end
        return FragmentSet(got.node_id, got.frag_id, got.fragment, bytes(data[at:b.pos]))
    if cmd == CMD_TERMINATE:
        return Terminated(b.string(LONG_NAME_SIZE))
    if cmd == CMD_ERROR_MESSAGE:
        b.string(LONG_NAME_SIZE)
        return Ignored(cmd)
    if cmd == CMD_INDEX_SUBSCRIBE:
        b.u32()
        return Ignored(cmd)
    if cmd == CMD_NODE_SUBSCRIBE:
        b.u32()
        b.u8()
        return Ignored(cmd)
    if cmd == CMD_TAG_GROUP_CREATE:
        b.u32()
        b.u16()
        b.string(NAME_SIZE)
        return Ignored(cmd)
    if cmd == CMD_TAG_GROUP_SUBSCRIBE:
        b.u32()
        b.u16()
        b.u8()
        return Ignored(cmd)
    return None
