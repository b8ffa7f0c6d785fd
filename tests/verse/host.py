"""A Verse host (protocol release 6) for the test suite: what matc's client is
tested against, written from the protocol's documents (verse-spec) and the
reference server's behaviour (ffforks/verse vs_*.c, shared/spec/verse-session.md),
independently of matc.verse.  Stdlib only; UDP on 127.0.0.1.

Implemented, as the reference server does it:

* the connect handshake (stages 0-2, accept) with its RSA-512 key exchange,
  the login name/password check (``accounts``; None accepts anyone, as the
  reference server does) and the XOR stream after it;
* packet ids (from 2, 0 skipped), an ACK for every datagram, a NAK for each
  id skipped, datagrams below the expected id dropped (no reorder buffer),
  ACK/NAK anywhere in a datagram; re-send of NAKed commands under a new id
  (a NAK of its own goes again if the datagram carrying it is lost);
  a newer command to the same address (command byte and ids) replaces an
  unsent older one and cancels its re-send; a 100,000-byte unacked window;
* the ordered commands of one session: parsed in datagram order, an
  unparseable or unknown command drops the rest of its datagram;
* ``node_index_subscribe`` (mask of node types: every node of a type, then
  each later ``node_create``), ``node_create`` (the lowest free node id; the
  requested id and owner are ignored; owner 255 or type >= 7 destroys),
  ``node_name_set``, ``node_subscribe``/unsubscribe (a material's fragments,
  then its name, then every later change from any client);
* ``m_fragment_create``/``m_fragment_destroy`` with the reference's slot
  rule: fragments live in an array grown 32 slots at a time; an id more than
  32 past it, or 65535, lands in the first free slot (``stats["renumbered"]``);
  an id exactly 32 past it, where the reference server writes past its array
  and crashes, is counted (``stats["reference_overflow"]``) and, with
  ``reference_crash=True``, silences the host as the crash does; fields are re-packed by
  the sender's rules when relayed (15-character strings, ramps cut at a
  non-increasing position, 0-point ramps not sent);
* ``connect_terminate`` (the avatar goes, its nodes stay with owner "none");
  a 30 s silence ends a session; after ``keepalive`` (3 s) without sending,
  the last datagram goes again unchanged (so an idle client still hears the
  host); a new contact from a connected address counts only after 4 s of
  silence; each connected client gets an avatar object node.

Where the reference would hang a test, this host is kinder, and says so:
ACK-less datagrams are re-sent after ``resend_after`` seconds (the reference
only re-sends on NAK and after 3 s of idling); a login repeated after the
accept (the accept was lost) gets the accept again (the reference sends it
once); a packet id far ahead NAKs at most 256 ids.  A wrong password is
refused as the reference server refuses: one ``connect_terminate`` datagram,
XOR-encrypted with a key the client does not have yet (id 3), then silence
(``refuse_in_clear=True`` sends it unencrypted, which a client can read).

Hostile modes (``host.mode``) for fault tests: "silent" (never answers),
"refuse" (every login refused), "version" (announces release 5),
"malformed", "huge_ids", "unrepresentable" (a subscriber of a material node
gets hostile data instead of, or besides, the node's state; see HOSTILE).
Tests inspect ``material_nodes()``, ``nodes()``, ``received`` (commands by
name), ``stats``, ``events``, and wait with ``wait_until``; "another client"
edits with ``edit``/``edit_fields``/``destroy``/``create_material``.
API: tests/verse/README.md.
"""
from __future__ import annotations

import collections
import functools
import gc
import itertools
import operator
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from . import codec
from .codec import U16, U32, Malformed, Reader

WINDOW_BYTES = 100_000
MAX_NAKS = 256


@dataclass(slots=True)
class Fragment:
    type: int
    body: Optional[bytes]           # the field bytes relayed to subscribers; None: not sent (0-point ramp)
    fields: Optional[dict] = None   # decoded (None: decode body when asked)
    raw: bool = False               # injected by a hostile test: body is anything at all

    def decoded(self):
        if self.raw:
            return self.body
        if self.fields is None:
            self.fields = codec.fields_of(self.type, self.body)
        return dict(self.fields)


@dataclass
class Node:
    id: int
    type: int
    name: str
    owner: int                      # the avatar node id of the creating session; codec.NO_OWNER when it left
    subscribers: set = field(default_factory=set)
    frags: list = field(default_factory=list)       # slots: Fragment or None


@dataclass
class Session:
    addr: tuple
    stage: str                      # contacted | refused | connected
    client_e: bytes
    client_n: bytes
    data_key: bytes
    heard: float
    name: str = ""
    avatar: int = -1
    in_expected: int = 2
    out_next: int = 2
    stage_sent: float = 0.0
    queue: collections.deque = field(default_factory=collections.deque)     # (seq, command, alone, address)
    latest: dict = field(default_factory=dict)      # address -> seq of the newest command for it
    unacked: dict = field(default_factory=dict)     # packet id -> (sent at, [queue items], bytes)
    unacked_bytes: int = 0
    acks: list = field(default_factory=list)        # ACK/NAK commands waiting to go out
    acks_since: float = 0.0
    last_datagram: bytes = b""
    last_sent: float = 0.0
    seq: int = 0
    rto: float = 0.0                # current re-send timeout: doubles on each timeout, back to resend_after on an ACK
    index_mask: int = 0             # node types whose node_creates this session gets


class VerseHost:
    """A Verse server on 127.0.0.1 in a background thread.  ``with VerseHost() as
    host:`` starts it on a free port (``host.address``, ``host.server`` =
    "127.0.0.1:PORT"); ``restart()`` stops and starts it on the same port."""

    def __init__(self, port: int = 0, *, accounts: Optional[dict] = None, mode: Optional[str] = None,
                 resend_after: float = 0.25, ack_delay: float = 1.0, session_timeout: float = 30.0,
                 recontact_after: float = 4.0, keepalive: float = 3.0, refuse_in_clear: bool = False,
                 reference_crash: bool = False, key_seed=None):
        self.port = port
        self.accounts = accounts
        self.mode = mode
        self.resend_after = resend_after
        self.ack_delay = ack_delay
        self.session_timeout = session_timeout
        self.recontact_after = recontact_after
        self.keepalive = keepalive
        self.reference_crash = reference_crash
        self.refuse_in_clear = refuse_in_clear
        self.key = _host_key(key_seed)
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._thread: Optional[threading.Thread] = None
        self._sock: Optional[socket.socket] = None
        self._wake = None
        self._stopping = False
        self.reset_state()

    # ------------------------------------------------------------------ life cycle
    def reset_state(self) -> None:
        """Forget every node and session, as a restarted server has."""
        with self._lock:
            self._nodes: dict[int, Node] = {}
            self._sessions: dict[tuple, Session] = {}
            self.received = collections.Counter()     # command name -> count, from every client
            self.stats = collections.Counter()
            self.events: list[tuple] = []
            self._other_avatar: Optional[int] = None

    def start(self) -> "VerseHost":
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, 1 << 20)
            except OSError:
                pass
        sock.bind(("127.0.0.1", self.port))
        sock.setblocking(False)
        self.port = sock.getsockname()[1]
        self._sock = sock
        self._wake = socket.socketpair()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f"verse-host-{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop answering, as a crashed server does: no terminate is sent."""
        if self._thread is None:
            return
        self._stopping = True
        self._wake[1].send(b"x")
        self._thread.join(5)
        self._thread = None
        self._sock.close()
        for s in self._wake:
            s.close()
        with self._lock:
            self._sessions.clear()

    def restart(self, keep_nodes: bool = False) -> None:
        """Stop and start on the same port; the nodes are lost unless ``keep_nodes``."""
        self.stop()
        if not keep_nodes:
            self.reset_state()
        self.start()

    def __enter__(self) -> "VerseHost":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def address(self) -> tuple:
        return ("127.0.0.1", self.port)

    @property
    def server(self) -> str:
        return f"127.0.0.1:{self.port}"

    # ------------------------------------------------------------------ inspection
    def wait_until(self, predicate: Callable[["VerseHost"], bool], timeout: float = 30.0) -> bool:
        """Wait until ``predicate(host)`` holds (checked after every change); its last value."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                ok = predicate(self)
                left = deadline - time.monotonic()
                if ok or left <= 0:
                    return bool(ok)
                self._changed.wait(min(left, 0.5))

    def nodes(self) -> list[tuple]:
        """(id, type name, name, owner) of every node, by id."""
        with self._lock:
            return [(n.id, codec.NODE_TYPES[n.type], n.name, n.owner) for n in sorted(self._nodes.values(),
                                                                                     key=lambda n: n.id)]

    def material_nodes(self) -> dict:
        """name -> {fragment id: (type, fields)} of every material node; fields is
        a dict of decoded values (a ramp's "points" a list of (pos, r, g, b)), or
        the raw field bytes of a fragment a hostile test injected."""
        with self._lock:
            out = {}
            for n in sorted(self._nodes.values(), key=lambda n: n.id):
                if n.type == codec.MATERIAL:
                    out[n.name] = {i: (f.type, f.decoded()) for i, f in enumerate(n.frags) if f is not None}
            return out

    def node_id(self, name: str) -> Optional[int]:
        with self._lock:
            ids = [n.id for n in self._nodes.values() if n.name == name]
            return min(ids) if ids else None

    def fragment_commands(self, node) -> list[bytes]:
        """The m_fragment_create commands a subscriber of ``node`` (name or id) gets, by fragment id."""
        with self._lock:
            n = self._node(node)
            return [codec.fragment_command(n.id, i, f.type, f.body) for i, f in enumerate(n.frags)
                    if f is not None and f.body is not None]

    def connected(self) -> list[str]:
        """The login names of the connected sessions."""
        with self._lock:
            return sorted(s.name for s in self._sessions.values() if s.stage == "connected")

    def subscribers(self, node) -> int:
        with self._lock:
            return len(self._node(node).subscribers)

    # ------------------------------------------------------------------ another client's edits
    def create_material(self, name: str) -> int:
        """A material node made by another client (owned by its avatar); its id."""
        with self._lock:
            nid = self._create_node(codec.MATERIAL, self._other())
            self._name_set(nid, name)
            self._flush_all()
            return nid

    def edit(self, node, frag_id: int, ftype: int, fields: dict) -> int:
        """Another client's m_fragment_create; the id the fragment got."""
        with self._lock:
            self._other()
            fields = dict(fields)
            fid = self._fragment_create(self._node(node).id, frag_id, ftype, codec.write_fragment(ftype, fields),
                                        fields)
            self._flush_all()
            return fid

    def edit_fields(self, node, frag_id: int, **changes) -> int:
        """Another client changes some fields of an existing fragment."""
        with self._lock:
            f = self._node(node).frags[frag_id]
            return self.edit(node, frag_id, f.type, {**f.decoded(), **changes})

    def destroy(self, node, frag_id: int) -> None:
        with self._lock:
            self._other()
            self._fragment_destroy(self._node(node).id, frag_id)
            self._flush_all()

    def inject(self, node, frag_id: int, ftype: int, body: bytes) -> None:
        """Store raw field bytes (anything at all) as a fragment and send them to the subscribers."""
        with self._lock:
            n = self._node(node)
            while frag_id >= len(n.frags):
                n.frags.extend([None] * 32)
            n.frags[frag_id] = Fragment(ftype, bytes(body), raw=True)
            for addr in list(n.subscribers):
                self._queue(self._sessions.get(addr), codec.fragment_command(n.id, frag_id, ftype, body))
            self._flush_all()

    def send_raw(self, commands: bytes, *, encrypt: bool = True) -> None:
        """One datagram of arbitrary command bytes to every connected session
        (with the next packet id; encrypted unless ``encrypt=False``)."""
        with self._lock:
            for s in list(self._sessions.values()):
                if s.stage == "connected":
                    self._send_datagram(s, commands, [], time.monotonic(), encrypt=encrypt)

    def send_datagram(self, data: bytes) -> None:
        """Bytes as they are (not even a packet id added) to every session's address."""
        with self._lock:
            for addr in list(self._sessions):
                self._sendto(data, addr)

    def _crash(self) -> None:
        """What the reference server does at a write one past its fragment array: it dies
        (here: forgets every session and answers nothing more until restarted)."""
        self.events.append(("crashed",))
        self.mode = "silent"
        self._sessions.clear()

    def _other(self) -> int:
        if self._other_avatar is None or self._other_avatar not in self._nodes:
            self._other_avatar = self._create_node(codec.OBJECT, codec.NO_OWNER)
        self.stats["edits_from_another_client"] += 1
        return self._other_avatar

    def _node(self, node) -> Node:
        nid = self.node_id(node) if isinstance(node, str) else node
        if nid is None or nid not in self._nodes:
            raise KeyError(f"no node {node!r} on the host")
        return self._nodes[nid]

    # ------------------------------------------------------------------ the network loop
    def _run(self) -> None:
        sock, wake = self._sock, self._wake[0]
        while not self._stopping:
            with self._lock:
                timeout = self._next_deadline(time.monotonic())
            try:
                ready, _, _ = select.select([sock, wake], [], [], timeout)
            except (OSError, ValueError):
                return
            if wake in ready:
                try:
                    wake.recv(64)
                except OSError:
                    pass
            if self._stopping:
                return
            if sock in ready:
                for _ in range(256):
                    try:
                        data, addr = sock.recvfrom(65536)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:         # Windows reports an earlier ICMP "port unreachable" here
                        continue
                    with self._lock:
                        self.stats["datagrams_in"] += 1
                        if self.mode != "silent":
                            self._on_datagram(data, addr, time.monotonic())
                        self._changed.notify_all()
            with self._lock:
                self._tick(time.monotonic())
                self._changed.notify_all()

    def _next_deadline(self, now: float) -> float:
        t = 0.5
        for s in self._sessions.values():
            if s.stage == "contacted":
                t = min(t, s.stage_sent + self.resend_after - now)
            for sent, _, _ in s.unacked.values():
                t = min(t, sent + (s.rto or self.resend_after) - now)
            if s.acks:
                t = min(t, s.acks_since + self.ack_delay - now)
            if s.stage == "connected" and s.last_datagram:
                t = min(t, s.last_sent + self.keepalive - now)
        return max(t, 0.001)

    def _tick(self, now: float) -> None:
        for addr, s in list(self._sessions.items()):
            if now - s.heard > self.session_timeout:
                self._end_session(s, "connection timed out")
                continue
            if s.stage == "contacted" and now - s.stage_sent >= self.resend_after:
                self._send_contact_reply(s, now)
            if s.stage != "connected":
                continue
            rto = s.rto or self.resend_after
            late = [pid for pid, (sent, _, _) in s.unacked.items() if now - sent >= rto]
            for pid in late:
                self.stats["resent_after_timeout"] += 1
                self._requeue(s, pid, naks_too=False)
            if late:
                s.rto = min(rto * 2, 2.0)           # a peer that does not answer is not flooded
            self._flush(s, now)
            if s.last_datagram and now - s.last_sent >= self.keepalive:
                # idle: the last datagram again, unchanged (the peer drops it, but has heard from us)
                self.stats["keepalives"] += 1
                self._sendto(s.last_datagram, s.addr)
                s.last_sent = now

    def _sendto(self, data: bytes, addr) -> None:
        try:
            self._sock.sendto(data, addr)
            self.stats["datagrams_out"] += 1
        except OSError:
            self.stats["send_errors"] += 1

    # ------------------------------------------------------------------ handshake
    def _on_datagram(self, data: bytes, addr, now: float) -> None:
        if len(data) < 5:
            self.stats["runts"] += 1
            return
        pid, cmd = U32.unpack_from(data)[0], data[4]
        s = self._sessions.get(addr)
        if s is not None:
            if s.stage == "connected" and pid == 1 and cmd == codec.CONNECT and len(data) >= 70 and data[5] == 2:
                self._send_accept(s)                    # our accept was lost: the client still logs in
                s.heard = now
                return
            if s.stage == "connected" and pid != 0:
                s.heard = now
                self._on_data(s, data, now)
                return
            if s.stage == "contacted" and pid == 1 and cmd == codec.CONNECT and len(data) >= 70 and data[5] == 2:
                s.heard = now
                self._on_login(s, data[6:70], now)
                return
            if s.stage != "connected" and now - s.heard <= self.recontact_after:
                s.heard = now                           # a repeat of an earlier stage: keeps the session alive
                return
            if s.stage == "connected" and now - s.heard <= self.recontact_after:
                return                                  # a new contact counts only after 4 s of silence
        if pid == 0 and cmd == codec.PING:
            self.received["ping"] += 1
            return
        if pid == 0 and cmd == codec.CONNECT and len(data) >= 134 and data[5] == 0:
            if s is not None:
                self._end_session(s, "contacted again")
            s = Session(addr, "contacted", data[6:70], data[70:134], codec.new_data_key(), now)
            self._sessions[addr] = s
            self.stats["contacts"] += 1
            self._send_contact_reply(s, now)
            return
        self.stats["unknown_datagrams"] += 1

    def _send_contact_reply(self, s: Session, now: float) -> None:
        whole = time.time()
        secs = int(whole)
        frac = int((whole - secs) * 2 ** 32) & 0xFFFFFFFF
        release = 5 if self.mode == "version" else codec.RELEASE
        e, n = self.key.public_bytes()
        self._sendto(U32.pack(0) + bytes((codec.CONNECT, 1, release)) + U32.pack(secs) + U32.pack(frac) + e + n,
                     s.addr)
        s.stage_sent = now

    def _on_login(self, s: Session, block: bytes, now: float) -> None:
        name, password = codec.split_login(self.key.decrypt(block))
        s.name = name
        if self.mode == "refuse" or (self.accounts is not None and self.accounts.get(name) != password):
            s.stage = "refused"
            self.stats["refused"] += 1
            self.events.append(("refused", name))
            bye = U32.pack(3) + bytes((codec.TERMINATE,)) + codec.pack_string("I'm sorry but you are not welcome here.",
                                                                              512)
            self._sendto(bye if self.refuse_in_clear else codec.xor_stream(bye, s.data_key), s.addr)
            return
        s.avatar = self._create_node(codec.OBJECT, -1)
        self._nodes[s.avatar].owner = s.avatar
        s.stage = "connected"
        self.stats["connects"] += 1
        self.events.append(("connect", name))
        self._send_accept(s)
        # the handshake's own ids are acknowledged, in the first data packet
        s.acks += [bytes((codec.ACK,)) + U32.pack(0), bytes((codec.ACK,)) + U32.pack(1)]
        s.acks_since = now

    def _send_accept(self, s: Session) -> None:
        key = codec.rsa_apply(s.data_key, s.client_e, s.client_n)
        self._sendto(U32.pack(1) + bytes((codec.ACCEPT,)) + U32.pack(s.avatar) + key, s.addr)

    def _end_session(self, s: Session, why: str) -> None:
        self._sessions.pop(s.addr, None)
        if s.stage != "connected":
            return
        self.events.append(("terminate", s.name, why))
        for n in self._nodes.values():
            n.subscribers.discard(s.addr)
            if n.owner == s.avatar:
                n.owner = codec.NO_OWNER
        if s.avatar in self._nodes:
            self._destroy_node(s.avatar)

    # ------------------------------------------------------------------ data packets
    def _on_data(self, s: Session, data: bytes, now: float) -> None:
        pid = U32.unpack_from(data)[0]
        if pid < s.in_expected:
            self.stats["dropped_old"] += 1          # no reorder buffer, and no ACK: it was NAKed already
            return
        gap = pid - s.in_expected
        if gap > MAX_NAKS:
            s.in_expected = pid - MAX_NAKS
        while s.in_expected != pid:
            s.acks.append(bytes((codec.NAK,)) + U32.pack(s.in_expected))
            self.stats["naks_out"] += 1
            s.in_expected = _next_id(s.in_expected)
        s.in_expected = _next_id(pid)
        if not s.acks:
            s.acks_since = now
        s.acks.append(bytes((codec.ACK,)) + U32.pack(pid))
        plain = codec.xor_stream(data, s.data_key)
        urgent = self._parse(s, plain, now)
        if s.addr in self._sessions:
            self._flush(s, now, acks_now=urgent)

    def _parse(self, s: Session, plain: bytes, now: float) -> bool:
        """Runs the commands of one datagram; True when one was more than an ACK/NAK."""
        r = Reader(plain, 4)
        urgent = False
        while r.left() > 0:
            start = r.pos
            if plain[start] == codec.M_FRAGMENT:
                r.pos = self._fragment_run(plain, start)
                if r.pos != start:
                    urgent = True
                    continue
            cmd = r.u8()
            try:
                if cmd in (codec.ACK, codec.NAK):
                    pid = r.u32()
                    self.stats["acks_in" if cmd == codec.ACK else "naks_in"] += 1
                    if cmd == codec.ACK:
                        self._acked(s, pid)
                    else:
                        self._requeue(s, pid)
                    continue
                urgent = True
                if not self._command(s, cmd, r):
                    return urgent
            except Malformed as exc:
                self.stats["malformed"] += 1
                self.events.append(("malformed", s.name, cmd, start, str(exc)))
                return urgent
        return urgent

    def _command(self, s: Session, cmd: int, r: Reader) -> bool:
        """One command from a client; False stops the datagram (terminate, unknown command)."""
        if cmd == codec.M_FRAGMENT:             # nearly all a push sends: asked first
            node_id, frag_id, ftype = r.unpack(codec.FRAGMENT_HEAD)
            if ftype > 15:
                self.received["m_fragment_destroy"] += 1
                self._fragment_destroy(node_id, frag_id)
            else:
                self._fragment_create(node_id, frag_id, ftype, *codec.read_fragment_body(r, ftype))
                self.received["m_fragment_create"] += 1     # counted once read, as every command
            return True
        name = codec.COMMAND_NAMES.get(cmd)
        if cmd == codec.TERMINATE:
            bye = r.string(512)
            self.received[name] += 1
            self._end_session(s, "terminated: " + bye)
            return False
        if cmd == codec.PING or cmd == codec.ERROR_MESSAGE:
            r.string(1400 if cmd == codec.PING else 512)
        elif cmd == codec.NODE_INDEX_SUBSCRIBE:
            self._index_subscribe(s, r.u32())
        elif cmd == codec.NODE_CREATE:
            node_id, ntype, owner = r.u32(), r.u8(), r.u8()
            if owner == 0xFF or ntype >= len(codec.NODE_TYPES):
                name = "node_destroy"
                if node_id in self._nodes:
                    self._destroy_node(node_id)
            else:
                self._create_node(ntype, s.avatar)
        elif cmd == codec.NODE_SUBSCRIBE:
            node_id, on = r.u32(), r.u8()
            if on:
                self._subscribe(s, node_id)
            else:
                name = "node_unsubscribe"
                if node_id in self._nodes:
                    self._nodes[node_id].subscribers.discard(s.addr)
        elif cmd == codec.TAG_GROUP_CREATE:
            r.u32(), r.u16(), r.string(16)          # tags are not kept: materials need none
        elif cmd == codec.TAG_GROUP_SUBSCRIBE:
            r.u32(), r.u16(), r.u8()
        elif cmd == codec.NODE_NAME_SET:
            node_id, text = r.u32(), r.string(512)
            self._name_set(node_id, text)
        else:
            self.stats["unknown_commands"] += 1
            self.events.append(("unknown command", s.name, cmd))
            return False
        self.received[name] += 1
        return True

    # ------------------------------------------------------------------ node storage (vs_node_*.c)
    def _create_node(self, ntype: int, owner: int) -> int:
        nid = 0
        while nid in self._nodes:
            nid += 1
        name = f"{codec.NODE_TYPES[ntype].capitalize()}_Node_{nid}"
        self._nodes[nid] = Node(nid, ntype, name, owner)
        for sub in self._index_sessions(ntype):
            self._queue(sub, codec.node_create_command(nid, ntype, _owner_for(sub, owner)))
        return nid

    def _destroy_node(self, nid: int) -> None:
        node = self._nodes.pop(nid)
        for sub in self._index_sessions(node.type):
            self._queue(sub, codec.node_create_command(nid, 0xFF, 0xFF))

    def _index_sessions(self, ntype: int) -> list:
        return [s for s in self._sessions.values() if s.stage == "connected" and s.index_mask >> ntype & 1]

    def _index_subscribe(self, s: Session, mask: int) -> None:
        for ntype in range(len(codec.NODE_TYPES)):
            if mask >> ntype & 1:
                for n in sorted(self._nodes.values(), key=lambda n: n.id):
                    if n.type == ntype:
                        self._queue(s, codec.node_create_command(n.id, ntype, _owner_for(s, n.owner)))
        s.index_mask = mask

    def _subscribe(self, s: Session, nid: int) -> None:
        node = self._nodes.get(nid)
        if node is None:
            return
        if node.type == codec.MATERIAL:
            hostile = HOSTILE.get(self.mode)
            if hostile is not None:
                for command in hostile(node):
                    self._queue(s, command, alone=True)
            else:
                for i, f in enumerate(node.frags):
                    if f is not None and f.body is not None:
                        self._queue(s, codec.fragment_command(nid, i, f.type, f.body))
        self._queue(s, codec.node_name_command(nid, node.name))
        node.subscribers.add(s.addr)

    def _name_set(self, nid: int, name: str) -> None:
        node = self._nodes.get(nid)
        if node is None or not name:
            return
        node.name = name
        for addr in list(node.subscribers):
            self._queue(self._sessions.get(addr), codec.node_name_command(nid, name))

    def _fragment_create(self, nid: int, frag_id: int, ftype: int, body: Optional[bytes],
                         fields: Optional[dict]) -> Optional[int]:
        node = self._nodes.get(nid)
        if node is None or node.type != codec.MATERIAL:
            return None
        size = len(node.frags)
        if frag_id == size + 32 and frag_id != 0xFFFF:
            # The reference grows its array by 32 once and writes one slot past it: heap
            # corruption, then a crash (observed: SIGSEGV in vs_node_material.c:109 under loss).
            self.stats["reference_overflow"] += 1
            self.events.append(("reference overflow", nid, frag_id))
            if self.reference_crash:
                self._crash()
                return None
        if frag_id > size + 32:
            if frag_id != 0xFFFF:
                self.stats["renumbered"] += 1       # an explicit id, moved
            frag_id = 0xFFFF                        # too far past the array: the first free slot
        if frag_id == 0xFFFF:
            frag_id = next((i for i, f in enumerate(node.frags) if f is None), size)
        while frag_id >= len(node.frags):
            node.frags.extend([None] * 32)
        node.frags[frag_id] = Fragment(ftype, body, fields)
        if body is not None:
            for addr in list(node.subscribers):
                self._queue(self._sessions.get(addr), codec.fragment_command(nid, frag_id, ftype, body))
        return frag_id

    def _fragment_run(self, plain: bytes, pos: int) -> int:
        """The m_fragment_creates from ``plain[pos]`` on that need none of the
        slot rule's exceptions, stored and relayed in one loop (a push's are
        nearly all such): one node, a type of fixed size (relayed as it came:
        re-packing changes nothing), an id inside the table or the 32 slots it
        grows by.  Where the run ends: the next command goes the general way
        (_command), as does the first that is none of these."""
        run = self._uniform_run(plain, pos)
        if run:
            return run
        end, node, relays = len(plain), None, []
        head, sizes, frag_type = codec.FRAGMENT_HEAD, codec.FIXED_SIZES, Fragment
        while pos + 8 <= end and plain[pos] == codec.M_FRAGMENT:
            nid, fid, ftype = head.unpack_from(plain, pos + 1)
            size = sizes.get(ftype)
            if size is None or pos + 8 + size > end:
                break
            if node is None:
                node = self._nodes.get(nid)
                if node is None or node.type != codec.MATERIAL:
                    return pos
                frags = node.frags
            elif nid != node.id:
                break
            if fid >= len(frags) + 32 or fid == 0xFFFF:
                break                       # renumbered, or the reference's overflow: _fragment_create says which
            if fid >= len(frags):
                frags.extend([None] * 32)
            command = plain[pos:pos + 8 + size]
            frags[fid] = frag_type(ftype, command[8:])
            relays.append(command)
            pos += 8 + size
        if relays:
            self.received["m_fragment_create"] += len(relays)
            for addr in list(node.subscribers):
                self._queue_many(self._sessions.get(addr), relays)
        return pos

    def _uniform_run(self, plain: bytes, pos: int) -> int:
        """_fragment_run of a datagram whose rest is m_fragment_creates of one
        node and one fixed-size type for consecutive ids (what a push sends),
        unpacked by one struct call and stored by slices: where it ends, or 0
        where the rest is not such a run (the loop reads it).  The test host's
        CPU shares the machine with the client it measures (bench_verse)."""
        end = len(plain)
        if pos + 8 > end:
            return 0
        nid, fid, ftype = codec.FRAGMENT_HEAD.unpack_from(plain, pos + 1)
        size = codec.FIXED_SIZES.get(ftype)
        node = self._nodes.get(nid)
        if size is None or node is None or node.type != codec.MATERIAL:
            return 0
        count, odd = divmod(end - pos, 8 + size)
        frags = node.frags
        if odd or count < 2 or fid >= len(frags) + 32 or fid + count > 0xFFFF:
            return 0
        fields = _run_struct(size, count).unpack_from(plain, pos)
        # consecutive ids from one below the table's growth: none is renumbered or overflows
        if (fields[0::5].count(codec.M_FRAGMENT) != count or fields[1::5].count(nid) != count
                or fields[3::5].count(ftype) != count or fields[2::5] != tuple(range(fid, fid + count))):
            return 0
        while fid + count > len(frags):
            frags.extend([None] * 32)
        frags[fid:fid + count] = map(Fragment, itertools.repeat(ftype, count), fields[4::5])
        stride = 8 + size
        relays = list(map(plain.__getitem__, map(slice, range(pos, end, stride), range(pos + stride, end + 1, stride))))
        self.received["m_fragment_create"] += count
        for addr in list(node.subscribers):
            self._queue_many(self._sessions.get(addr), relays)
        return end

    def _fragment_destroy(self, nid: int, frag_id: int) -> None:
        node = self._nodes.get(nid)
        if node is None or node.type != codec.MATERIAL or frag_id >= len(node.frags) or node.frags[frag_id] is None:
            return                                  # silently ignored, no echo
        node.frags[frag_id] = None
        for addr in list(node.subscribers):
            self._queue(self._sessions.get(addr), codec.fragment_destroy_command(nid, frag_id))

    # ------------------------------------------------------------------ the out queue (v_network_out_que.c)
    def _queue(self, s: Optional[Session], command: bytes, alone: bool = False) -> None:
        if s is None or s.stage != "connected":
            return
        s.seq += 1
        address = ("alone", s.seq) if alone else codec.address_of(command)
        s.latest[address] = s.seq
        s.queue.append((s.seq, command, alone, address))      # the address taken once, not at every look

    def _queue_many(self, s: Optional[Session], commands: list) -> None:
        """_queue of each of ``commands`` (none alone), in whole-list steps."""
        if s is None or s.stage != "connected":
            return
        seqs = range(s.seq + 1, s.seq + 1 + len(commands))
        s.seq += len(commands)
        addresses = [c[:7] for c in commands]          # codec.address_of of an m_fragment_create
        s.latest.update(zip(addresses, seqs))
        s.queue.extend(zip(seqs, commands, itertools.repeat(False), addresses))

    def _stale(self, s: Session, item) -> bool:
        return s.latest.get(item[3]) != item[0]

    def _acked(self, s: Session, pid: int) -> None:
        entry = s.unacked.pop(pid, None)
        if entry is not None:
            s.rto = self.resend_after
            s.unacked_bytes -= entry[2]
            latest, items = s.latest, entry[1]
            addresses = list(map(_ADDRESS, items))
            if list(map(latest.get, addresses)) == list(map(_SEQ, items)):
                list(map(latest.__delitem__, addresses))     # none stale (a push's): in whole-list steps
                return
            for item in items:
                if latest.get(item[3]) == item[0]:      # not stale (_stale, inline: once per command)
                    del latest[item[3]]

    def _requeue(self, s: Session, pid: int, naks_too: bool = True) -> None:
        """Queue a datagram's commands again (NAKed, or not acknowledged in time); its own
        NAKs go again only when the peer NAKs it (a peer may not ACK a datagram of NAKs)."""
        entry = s.unacked.pop(pid, None)
        if entry is None:
            return
        s.unacked_bytes -= entry[2]
        items = [item for item in entry[1] if not self._stale(s, item) and (naks_too or item[1][0] != codec.NAK)]
        self.stats["commands_resent"] += len(items)
        s.queue.extendleft(reversed(items))

    def _flush_all(self) -> None:
        now = time.monotonic()
        for s in list(self._sessions.values()):
            if s.stage == "connected":
                self._flush(s, now)
        self._changed.notify_all()

    def _flush(self, s: Session, now: float, acks_now: bool = False) -> None:
        limit = codec.MAX_DATAGRAM - 4
        while True:
            body, items = bytearray(), []
            queue, latest = s.queue, s.latest
            while queue and s.unacked_bytes < WINDOW_BYTES:
                if _take_batch(queue, latest, body, items, limit):
                    continue
                item = queue[0]
                seq, command, alone, address = item
                if latest.get(address) != seq:          # stale (_stale, inline: once per command)
                    queue.popleft()
                    continue
                if len(command) > limit:
                    queue.popleft()
                    self.stats["too_big"] += 1
                    continue
                if (alone and body) or len(body) + len(command) > limit:
                    break
                queue.popleft()
                body += command
                items.append(item)
                if alone:
                    break
            take = 0 if items and items[-1][2] else len(s.acks)
            while take and len(body) + 5 * take > limit:
                take -= 1
            # two or more waiting go at once, as in the reference; a lone one waits ack_delay
            due = acks_now or len(s.acks) >= 2 or (s.acks and now - s.acks_since >= self.ack_delay)
            if not items and not (take and due):
                return
            acks = s.acks[:take]
            del s.acks[:take]
            # A NAK goes again if its datagram is lost, as the reference's do: the reference
            # client re-sends only what is NAKed.  An ACK does not.
            for nak in (a for a in acks if a[0] == codec.NAK):
                s.seq += 1
                s.latest[nak] = s.seq
                items.append((s.seq, nak, False, nak))
            self._send_datagram(s, b"".join(acks) + bytes(body), items, now)

    def _send_datagram(self, s: Session, body: bytes, items: list, now: float, encrypt: bool = True) -> None:
        pid = s.out_next
        s.out_next = _next_id(pid)
        datagram = U32.pack(pid) + body
        if encrypt:
            datagram = codec.xor_stream(datagram, s.data_key)
        self._sendto(datagram, s.addr)
        s.last_datagram, s.last_sent = datagram, now
        if items:
            size = sum(map(len, map(operator.itemgetter(1), items)))
            s.unacked[pid] = (now, items, size)
            s.unacked_bytes += size


_SEQ, _COMMAND, _ALONE, _ADDRESS = (operator.itemgetter(i) for i in range(4))


def _take_batch(queue, latest, body: bytearray, items: list, limit: int) -> bool:
    """Move the queue items that the per-item loop of _flush would take next
    into ``body`` and ``items`` at once, where they are a datagram's worth of
    current, not-alone commands as long as the first (a push's relays): the
    same datagram, in whole-list steps.  False: nothing taken (the loop looks)."""
    room = limit - len(body)
    n = room // max(len(queue[0][1]), 1)
    if n < 2:
        return False
    batch = list(itertools.islice(queue, n))
    commands = list(map(_COMMAND, batch))
    if (sum(map(len, commands)) > room or any(map(_ALONE, batch))
            or list(map(latest.get, map(_ADDRESS, batch))) != list(map(_SEQ, batch))):
        return False
    for _ in batch:
        queue.popleft()
    body += b"".join(commands)
    items += batch
    return True


@functools.lru_cache(maxsize=64)
def _run_struct(size: int, count: int) -> struct.Struct:
    """``count`` m_fragment_creates of a ``size``-byte body: command byte, node, id, type, body each."""
    return struct.Struct(">" + f"BIHB{size}s" * count)


def _next_id(pid: int) -> int:
    pid = (pid + 1) & 0xFFFFFFFF
    return pid or 1


def _owner_for(s: Session, owner: int) -> int:
    return codec.OWNER_MINE if owner == s.avatar else codec.OWNER_OTHER


_KEYS: dict = {}


def _host_key(seed) -> codec.RSAKey:
    """A host key per seed, made once per process (a key takes tens of ms)."""
    if seed not in _KEYS:
        _KEYS[seed] = codec.RSAKey(seed if seed is not None else 4950)
    return _KEYS[seed]


# ---------------------------------------------------------------------- hostile payloads

def _malformed(node: Node) -> list[bytes]:
    nid = U32.pack(node.id)
    return [
        bytes((codec.M_FRAGMENT,)) + nid + U16.pack(1) + b"\x00" + b"\x01\x02\x03\x04\x05",  # color cut short
        bytes((200,)) + b"\xde\xad\xbe\xef",                                            # no such command
        bytes((codec.M_FRAGMENT,)) + nid + U16.pack(2) + b"\x0c" + b"\x00\x01\x00\x00\xff",  # ramp with no room
        bytes((codec.M_FRAGMENT,)) + nid + U16.pack(3) + b"\x0f" + b"A" * 40,            # output label never ends
    ]


def _huge_ids(node: Node) -> list[bytes]:
    out = codec.write_fragment(15, {"label": "color", "front": 60000, "back": 0xFFFF})
    color = codec.write_fragment(0, {"red": 1.0, "green": 0.5, "blue": 0.25})
    ramp = bytes((1, 0)) + U16.pack(0xFFFF) + bytes((255,)) + b"".join(codec.real64_bytes(x) for x in (0, 1, 1, 1))
    return [codec.fragment_command(node.id, 65534, 15, out),
            codec.fragment_command(node.id, 65535, 0, color),
            codec.fragment_command(node.id, 40000, 12, ramp),
            codec.node_create_command(0xFFFFFFFE, codec.MATERIAL, codec.OWNER_OTHER),
            codec.fragment_command(0xFFFFFFFE, 0, 0, color)]


def _unrepresentable(node: Node) -> list[bytes]:
    def frag(fid, ftype, body):
        return codec.fragment_command(node.id, fid, ftype, body)
    real = codec.real64_bytes
    return [
        frag(0, 15, codec.pack_string("color", 16) + U16.pack(1) + U16.pack(0xFFFF)),
        frag(1, 9, bytes((99,)) + U16.pack(1) + U16.pack(1) + U16.pack(0xFFFF)),        # blend type 99, a cycle
        frag(2, 1, bytes((9,)) + real(0.5) + U32.pack(0xFFFFFFFF) + b"\xff\xfe\0\0\0"),  # light type 9, bad UTF-8
        frag(3, 12, bytes((7, 9)) + U16.pack(0xFFFF) + bytes((2,)) + real(1) + real(0) * 3 + real(0) * 4),
        frag(4, 8, bytes((42,)) + U16.pack(0xFFFF)),                                      # noise type 42
    ]


HOSTILE = {"malformed": _malformed, "huge_ids": _huge_ids, "unrepresentable": _unrepresentable}


def main(argv=None) -> int:
    """``cd tests && python -m verse.host --port 4960``: a host to try clients against by hand."""
    import argparse
    ap = argparse.ArgumentParser(prog="python -m verse.host", description=main.__doc__)
    ap.add_argument("--port", type=int, default=codec.DEFAULT_PORT)
    ap.add_argument("--account", action="append", default=[], metavar="NAME:PASSWORD",
                    help="accept only these logins (default: any)")
    ap.add_argument("--mode", choices=["silent", "refuse", "version", *HOSTILE])
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long (default: at Ctrl-C)")
    args = ap.parse_args(argv)
    accounts = dict(a.split(":", 1) for a in args.account) or None
    # A process of its own (bench_verse's server) holds every fragment pushed to it, and at the
    # collector's default thresholds its passes walked them all again and again, on the cores the
    # measured client shares; it makes no reference cycles worth collecting often (as matc's own
    # processes, matc.system.collector).
    gc.freeze()
    gc.set_threshold(50_000, 20, 10)
    host = VerseHost(args.port, accounts=accounts, mode=args.mode).start()
    print(f"verse test host on {host.server}", flush=True)
    try:
        # plain sleeps: wait_until would wake at every datagram the host handles
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(1.0 if end is None else max(0.0, min(1.0, end - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        host.stop()
        print("received:", dict(host.received), flush=True)
        print("stats:", dict(host.stats), flush=True)
        for name, frags in host.material_nodes().items():
            print(f"material {name!r}: {len(frags)} fragments, ids {sorted(frags)[:5]}...{sorted(frags)[-3:]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
