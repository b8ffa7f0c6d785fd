"""One Verse session's datagrams: the socket, the XOR stream, and the send
and receive loops of the data phase (shared/spec/verse-session.md).  Packet
ids, ACK/NAK and the resend queue are matc/verse/packets.py; the connect
handshake that comes first is matc/verse/handshake.py.

Single-threaded: the owner calls :meth:`Transport.pump` to send what is
queued and read what arrived.  Beyond what the reference does, so that a
lossy path converges: an unacknowledged datagram is sent again (under a new
id) after a timeout, each ACK travels in three datagrams and each NAK is
repeated, since the reference sender keeps a command until its datagram is
ACKed and re-sends it only on a NAK.  A command that a newer one with the
same address (node, fragment) has replaced is never sent again.
"""
from __future__ import annotations

import select
import socket
import time
from typing import Optional

from matc.diagnostics import Diagnostic, MatcError, diag
from matc.verse import codec, crypto
from matc.verse.packets import MAX_DATAGRAM, U32, WINDOW_BYTES, Packets

VERSION = 6                 # protocol release (V_RELEASE_NUMBER)
DEFAULT_PORT = 4950
KEEPALIVE = 1.0             # s of silence before an empty datagram goes out
# ICMP "port unreachable" on a connected UDP socket: refused on POSIX, reset on Windows
_UNREACHABLE = (ConnectionRefusedError, ConnectionResetError)


class VerseError(MatcError):
    """The session cannot go on (no server, refused, lost); ``diagnostics`` says why."""


def fail(code: str, message: str) -> VerseError:
    return VerseError([diag(code, message)])


class Transport(Packets):
    """A connected session to ``(host, port)``: the socket, and the send and
    receive loops over the packet bookkeeping of :class:`Packets`."""

    def __init__(self, host: str, port: int, *, timeout: float):
        self.peer_text = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        self.timeout = timeout
        super().__init__()
        self.diagnostics: list[Diagnostic] = []
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_UNSPEC, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as e:
            raise fail("E940", f"cannot resolve Verse server {host!r}: {getattr(e, 'strerror', None) or e}")
        self.family, _, _, _, self.peer = infos[0]
        self.sock = self._open_socket()
        self.key = b""
        self.avatar = 0
        self.last_out = self.last_in = time.monotonic()
        self.closed = False
        self.known = None                   # set by the session: what it sent, to recognise echoes
        self.skip = None                    # set by the session: nodes whose fragments it does not keep
        self.taken = None                   # set by the session: stores an echo of its own in place
        self.names = None                   # set by the session: a node's name, for where a diagnostic points

    def _open_socket(self) -> socket.socket:
        """A UDP socket on a fresh ephemeral port, connected to the server (so
        that ICMP "port unreachable" shows as an error)."""
        sock = socket.socket(self.family, socket.SOCK_DGRAM)
        for opt in (socket.SO_SNDBUF, socket.SO_RCVBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, 1 << 20)
            except OSError:
                pass
        sock.setblocking(False)
        try:
            sock.connect(self.peer)
        except OSError as e:
            sock.close()
            raise fail("E940", f"cannot reach Verse server {self.peer_text}: {e.strerror or e}")
        return sock

    def reopen(self) -> None:
        """A new socket, so a new address: the server keeps a session per address."""
        self.sock.close()
        self.sock = self._open_socket()

    # ------------------------------------------------------------------ datagrams

    def send_raw(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            pass                      # lost, as on the wire; resend covers it
        except _UNREACHABLE:
            raise fail("E940", f"nothing is listening at {self.peer_text} (port unreachable)")
        except OSError as e:
            raise fail("E940", f"cannot send to Verse server {self.peer_text}: {e.strerror or e}")
        self.last_out = time.monotonic()
        self.stats.datagrams_out += 1

    def recv_ready(self, wait: float, wake=None) -> list[bytes]:
        """The datagrams that arrived within ``wait`` s; ``wake``: another
        descriptor (a file watch) whose readiness ends the wait early."""
        got = []
        try:
            r, _, _ = select.select([self.sock] if wake is None else [self.sock, wake], [], [], max(wait, 0.0))
        except InterruptedError:
            return got
        if self.sock not in r:
            return got
        for _ in range(256):
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except _UNREACHABLE:
                if not self.key:
                    raise fail("E940", f"nothing is listening at {self.peer_text} (port unreachable)")
                continue
            except OSError as e:
                raise fail("E940", f"cannot read from Verse server {self.peer_text}: {e.strerror or e}")
            self.stats.datagrams_in += 1
            if len(data) > MAX_DATAGRAM:
                self.diagnostics.append(codec.bad_data(self.peer_text, f"a {len(data)}-byte datagram (more than "
                                                                   f"{MAX_DATAGRAM}) was dropped"))
                continue
            got.append(data)
        return got

    # ------------------------------------------------------------------ data phase

    def flush(self) -> None:
        """Send what the window allows, ACKs and NAKs first in each datagram.
        ACKs of datagrams that held only ACKs wait for other traffic (or the
        keep-alive), so two peers never acknowledge acknowledgements forever."""
        now = time.monotonic()
        self._resend_stale(now)
        while True:
            held = self.tail_held()     # more comes at once: the ACKs due go with it, not alone
            sendable = bool(self.queue) and self.unacked_bytes < WINDOW_BYTES and not held
            urgent = sendable or not held and any(not lazy for _, _, lazy in self.acks) or bool(self._due_naks(now))
            if not urgent and not (now - self.last_out >= KEEPALIVE):
                return
            body = bytearray()
            self._control_into(body, now)
            control = len(body)
            carried = self._fill(body)
            self._datagram(bytes(body), carried, now, len(body) - control)     # what _fill added: its commands
            if not carried:
                return
            if not self.queue:
                # The reference sends a lone pending ACK only after up to 1 s,
                # two at once: an empty datagram after the last one makes two.
                self._datagram(b"", [], now)
                return

    def _datagram(self, body: bytes, carried: list, now: float, size: Optional[int] = None) -> None:
        self.send_raw(crypto.xor_body(self._numbered(body, carried, now, size), self.key))

    def pump(self, wait: float = 0.0, wake=None) -> list:
        """Send what is due, wait up to ``wait`` s for datagrams (or ``wake``
        to be readable), and return the commands that arrived (codec events,
        ACK/NAK handled here)."""
        self.flush()
        events = []
        got = self.recv_ready(wait, wake)
        for dgram in got:
            events.extend(self._receive(dgram))
        if got:
            self.flush()                # ACKs may have opened the window
        return events

    def _receive(self, dgram: bytes) -> list:
        if len(dgram) < 4:
            self.diagnostics.append(codec.bad_data(self.peer_text, f"a {len(dgram)}-byte datagram was dropped"))
            return []
        pid = U32.unpack(dgram[:4])[0]
        if pid in (0, 1):
            return []                 # handshake re-sends, and the server's own step 5
        data = crypto.xor_body(dgram, self.key)
        self.last_in = time.monotonic()
        if pid < self.in_expected and self.in_expected - pid < 1 << 31:
            return []                 # old or repeated: the reference drops it too
        if pid - self.in_expected > 4096:
            self.diagnostics.append(codec.bad_data(self.peer_text, f"datagram id {pid} is far past the "
                                                               f"expected {self.in_expected}; dropped"))
            return []
        now = time.monotonic()
        self._count_in(pid, now)
        events, diags = codec.read_body(data, source=self.peer_text, known=self.known, skip=self.skip,
                                           taken=self.taken, names=self.names)
        self.diagnostics.extend(diags)
        return self._settle(pid, events, now)

    def terminate(self, bye: str = "matc: done") -> None:
        """connect_terminate, sent at once out of sequence (no retry), as the reference."""
        if self.closed:
            return
        self.closed = True
        if self.key:
            with _suppress():
                pid = (self.out_id + 1) & 0xFFFFFFFF or 1
                self.sock.send(crypto.xor_body(U32.pack(pid) + codec.connect_terminate(bye), self.key))
        self.sock.close()


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], OSError)
