"""A tiny, synchronous Verse client for testing the test-side host (and, by
hand, the reference server): the handshake, reliable commands (ACK/NAK,
re-send), and a mirror of what the server sends back (node_create,
node_name_set, m_fragment_create/destroy).  Not matc's client: this is the
host's own counterpart, built on the same codec, so it proves the host speaks
to *something*; the reference C client and server are the independent check.
"""
from __future__ import annotations

import collections
import random
import socket
import time
from typing import Callable, Optional

from . import codec
from .codec import U16, U32, Malformed, Reader

WINDOW_BYTES = 100_000          # unacknowledged command bytes in flight, as the reference library keeps


class Refused(ConnectionError):
    """The server answered the login with connect_terminate, or never accepted it."""


class MiniClient:
    def __init__(self, server: tuple, *, resend_after: float = 0.2, seed: Optional[int] = None):
        self.server = server
        self.resend_after = resend_after
        self.rng = random.Random(seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.key = codec.RSAKey(seed)
        self.data_key = b""
        self.avatar = None
        self.out_next = 2
        self.in_expected = 2
        self.queue: collections.deque = collections.deque()
        self.unacked: dict = {}
        self._unacked_bytes = 0
        self.acks: list = []
        self.nodes: dict = {}            # id -> [type, owner, name]
        self.frags: dict = collections.defaultdict(dict)   # node id -> {frag id: (type, fields)}
        self.received = collections.Counter()
        self.stats = collections.Counter()

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ handshake
    def connect(self, name: str = "tester", password: str = "", timeout: float = 5.0) -> float:
        """Logs in; the seconds it took.  Raises Refused or TimeoutError."""
        t0 = time.monotonic()
        e, n = self.key.public_bytes()
        contact = U32.pack(0) + bytes((codec.CONNECT, 0)) + e + n
        stage, host_e, host_n, last = "contact", b"", b"", 0.0
        while time.monotonic() - t0 < timeout:
            now = time.monotonic()
            if now - last >= self.resend_after:
                if stage == "contact":
                    self.sock.sendto(contact, self.server)
                else:
                    block = codec.rsa_apply(codec.login_block(name, password, self.rng), host_e, host_n)
                    self.sock.sendto(U32.pack(1) + bytes((codec.CONNECT, 2)) + block, self.server)
                last = now
            data = self._recv()
            if data is None or len(data) < 5:
                continue
            pid, cmd = U32.unpack_from(data)[0], data[4]
            if stage == "contact" and pid == 0 and cmd == codec.CONNECT and len(data) >= 143 and data[5] == 1:
                if data[6] != codec.RELEASE:
                    self.stats["wrong_release"] += 1
                    continue
                host_e, host_n = data[15:79], data[79:143]
                stage, last = "login", 0.0
            elif stage == "login" and pid == 1 and cmd == codec.ACCEPT and len(data) >= 73:
                self.avatar = U32.unpack_from(data, 5)[0]
                self.data_key = self.key.decrypt(data[9:73])
                # the reference client answers with a stage-1-shaped packet of its own (ignored by servers)
                self.sock.sendto(U32.pack(0) + bytes((codec.CONNECT, 1, codec.RELEASE)) + bytes(8 + 128),
                                 self.server)
                return time.monotonic() - t0
            elif stage == "login" and pid not in (0, 1):
                # connect_terminate under a key we do not have; against the reference server a
                # lost accept looks the same (it sends the accept once, then data we cannot read)
                raise Refused(f"the server refused the login of {name!r} (or its accept was lost)")
        raise TimeoutError(f"no accept from {self.server} within {timeout} s")

    def _recv(self) -> Optional[bytes]:
        try:
            data, _ = self.sock.recvfrom(65536)
        except (socket.timeout, BlockingIOError):
            return None
        except OSError:
            return None
        return data

    # ------------------------------------------------------------------ commands
    def send(self, *commands: bytes) -> None:
        self.queue.extend(commands)
        self._flush()

    def terminate(self, bye: str = "bye") -> None:
        datagram = U32.pack(_next(self.out_next)) + bytes((codec.TERMINATE,)) + codec.pack_string(bye, 512)
        self.sock.sendto(codec.xor_stream(datagram, self.data_key), self.server)

    def _flush(self) -> None:
        while self.acks or (self.queue and self._in_flight() < WINDOW_BYTES):
            body = b"".join(self.acks)
            # a NAK is kept with the datagram's commands and goes again if that datagram is lost
            # (the reference server re-sends only what is NAKed); ACKs are not
            cmds = [a for a in self.acks if a[0] == codec.NAK]
            self.acks = []
            while self.queue and len(body) + len(self.queue[0]) <= codec.MAX_DATAGRAM - 4 \
                    and self._in_flight() < WINDOW_BYTES:
                c = self.queue.popleft()
                body += c
                cmds.append(c)
            pid = self.out_next
            self.out_next = _next(pid)
            self.sock.sendto(codec.xor_stream(U32.pack(pid) + body, self.data_key), self.server)
            self.stats["datagrams_out"] += 1
            if cmds:
                self.unacked[pid] = (time.monotonic(), cmds)
                self._unacked_bytes += sum(map(len, cmds))

    def _in_flight(self) -> int:
        return self._unacked_bytes

    def pump(self, seconds: float = 0.05) -> None:
        """Receive and answer for about ``seconds``."""
        end = time.monotonic() + seconds
        while True:
            data = self._recv()
            if data is not None:
                self._on_datagram(data)
            now = time.monotonic()
            for pid, (sent, cmds) in list(self.unacked.items()):
                if now - sent >= self.resend_after:
                    self._forget(pid)
                    self.queue.extendleft(reversed(cmds))
                    self.stats["resent"] += len(cmds)
            self._flush()
            if now >= end:
                return

    def wait(self, predicate: Callable[["MiniClient"], bool], timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        while not predicate(self):
            if time.monotonic() >= end:
                return False
            self.pump(0.02)
        return True

    def _forget(self, pid: int):
        entry = self.unacked.pop(pid, None)
        if entry is not None:
            self._unacked_bytes -= sum(map(len, entry[1]))
        return entry

    def settled(self) -> bool:
        """Every command sent and acknowledged (NAKs aside)."""
        def only_naks(cmds):
            return all(c[0] == codec.NAK for c in cmds)
        return only_naks(self.queue) and all(only_naks(cmds) for _, cmds in self.unacked.values())

    def _on_datagram(self, data: bytes) -> None:
        if len(data) < 5:
            return
        pid = U32.unpack_from(data)[0]
        if pid in (0, 1) or pid < self.in_expected:
            self.stats["dropped"] += 1
            return
        while self.in_expected != pid:
            self.acks.append(bytes((codec.NAK,)) + U32.pack(self.in_expected))
            self.in_expected = _next(self.in_expected)
        self.in_expected = _next(pid)
        plain = codec.xor_stream(data, self.data_key)
        r = Reader(plain, 4)
        only_acks = True
        try:
            while r.left():
                cmd = r.u8()
                if cmd == codec.ACK:
                    self._forget(r.u32())
                elif cmd == codec.NAK:
                    only_acks = False           # a NAK is acknowledged: it is re-sent when lost
                    entry = self._forget(r.u32())
                    if entry:
                        self.queue.extendleft(reversed(entry[1]))
                else:
                    only_acks = False
                    self._command(cmd, r)
        except Malformed:
            self.stats["malformed"] += 1
        if not only_acks:
            self.acks.append(bytes((codec.ACK,)) + U32.pack(pid))

    def _command(self, cmd: int, r: Reader) -> None:
        if cmd == codec.NODE_CREATE:
            nid, ntype, owner = r.u32(), r.u8(), r.u8()
            if ntype == 0xFF:
                self.nodes.pop(nid, None)
                self.received["node_destroy"] += 1
            else:
                self.nodes.setdefault(nid, [ntype, owner, None])[:2] = [ntype, owner]
                self.received["node_create"] += 1
        elif cmd == codec.NODE_NAME_SET:
            nid, name = r.u32(), r.string(512)
            self.nodes.setdefault(nid, [None, None, None])[2] = name
            self.received["node_name_set"] += 1
        elif cmd == codec.M_FRAGMENT:
            nid, fid, ftype = r.u32(), r.u16(), r.u8()
            if ftype > 15:
                self.frags[nid].pop(fid, None)
                self.received["m_fragment_destroy"] += 1
            else:
                self.frags[nid][fid] = (ftype, codec.read_fragment(r, ftype))
                self.received["m_fragment_create"] += 1
        elif cmd == codec.TERMINATE:
            self.received["connect_terminate"] += 1
            r.string(512)
        else:
            raise Malformed(f"command {cmd} is not one this client reads")

    # ------------------------------------------------------------------ conveniences
    def create_material(self, name: str, timeout: float = 5.0) -> int:
        """node_index_subscribe(material), node_create, wait for the echo, name it (acknowledged); the node id."""
        before = {i for i, v in self.nodes.items() if v[0] == codec.MATERIAL and v[1] == codec.OWNER_MINE}
        self.send(bytes((codec.NODE_INDEX_SUBSCRIBE,)) + U32.pack(1 << codec.MATERIAL),
                  codec.node_create_command(0xFFFFFFFF, codec.MATERIAL, codec.OWNER_MINE))
        if not self.wait(lambda c: self._mine(before), timeout):
            raise TimeoutError("no node_create echo")
        nid = min(self._mine(before))
        self.send(codec.node_name_command(nid, name))
        if not self.wait(MiniClient.settled, timeout):
            raise TimeoutError("node_name_set not acknowledged")
        return nid

    def _mine(self, before: set) -> set:
        return {i for i, v in self.nodes.items()
                if v[0] == codec.MATERIAL and v[1] == codec.OWNER_MINE and i not in before}

    def subscribe(self, nid: int) -> None:
        self.send(bytes((codec.NODE_SUBSCRIBE,)) + U32.pack(nid) + b"\x01")

    def fragment(self, nid: int, fid: int, ftype: int, fields: dict) -> None:
        self.send(codec.fragment_command(nid, fid, ftype, codec.write_fragment(ftype, fields)))

    def destroy(self, nid: int, fid: int) -> None:
        self.send(codec.fragment_destroy_command(nid, fid))


def _next(pid: int) -> int:
    pid = (pid + 1) & 0xFFFFFFFF
    return pid or 1


__all__ = ["MiniClient", "Refused", "U16"]
