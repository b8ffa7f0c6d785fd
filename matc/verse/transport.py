"""One Verse session's datagrams: the connect handshake, then packet ids,
ACK/NAK, resend and the XOR stream (shared/spec/verse-session.md).

Single-threaded: the owner calls :meth:`Transport.pump` to send what is
queued and read what arrived.  Beyond what the reference does, so that a
lossy path converges: an unacknowledged datagram is sent again (under a new
id) after a timeout, each ACK travels in three datagrams and each NAK is
repeated, since the reference sender keeps a command until its datagram is
ACKed and re-sends it only on a NAK.  A command that a newer one with the
same address (node, fragment) has replaced is never sent again.
"""
from __future__ import annotations

import os
import select
import socket
import struct
import time
from collections import deque
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import Diagnostic, MatcError, diag
from matc.verse import codec, crypto

VERSION = 6                 # protocol release (V_RELEASE_NUMBER)
DEFAULT_PORT = 4950
MAX_DATAGRAM = 1500
WINDOW_BYTES = 100_000      # unacknowledged command bytes in flight, as the reference
RESEND_AFTER = 0.6          # s without an ACK (at least; 6 round trips) before a datagram's commands go again
ACK_REPEATS = 3
KEEPALIVE = 1.0             # s of silence before an empty datagram goes out
HANDSHAKE_RESEND = 0.25     # s between re-sends of a handshake stage
LOGIN_WAIT = 2.5            # s for the accept after the login (the reference server takes up to 1 s)
_U32 = struct.Struct(">I")
# ICMP "port unreachable" on a connected UDP socket: refused on POSIX, reset on Windows
_UNREACHABLE = (ConnectionRefusedError, ConnectionResetError)


class VerseError(MatcError):
    """The session cannot go on (no server, refused, lost); ``diagnostics`` says why."""


def fail(code: str, message: str) -> VerseError:
    return VerseError([diag(code, message)])


@dataclass
class _Sent:
    at: float
    commands: list            # [(address, generation, bytes)]
    size: int


@dataclass
class Stats:
    datagrams_out: int = 0
    datagrams_in: int = 0
    command_bytes_out: int = 0
    resent: int = 0
    naks_in: int = 0
    gaps_in: int = 0


@dataclass
class _Handshake:
    stage: int = 0
    last_send: float = 0.0
    heard: bool = False
    accept: Optional[bytes] = None
    refused: bool = False
    version: Optional[int] = None
    login_at: float = 0.0


class Transport:
    """A connected session to ``(host, port)``."""

    def __init__(self, host: str, port: int, *, timeout: float):
        self.peer_text = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        self.timeout = timeout
        self.stats = Stats()
        self.diagnostics: list[Diagnostic] = []
        self.lossy = False                 # a gap or NAK seen: keep to the strict window
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_UNSPEC, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as e:
            raise fail("E940", f"cannot resolve Verse server {host!r}: {getattr(e, 'strerror', None) or e}")
        self.family, _, _, _, self.peer = infos[0]
        self.sock = self._open_socket()
        self.key = b""
        self.avatar = 0
        self.out_id = 2
        self.in_expected = 2
        self.seen_data = False
        self.rtt = 0.05                     # smoothed seconds from a datagram to its ACK
        self.queue: deque = deque()
        self.generation: dict = {}
        self._gen = 0
        self.unacked: dict[int, _Sent] = {}
        self.unacked_bytes = 0
        self.acks: deque = deque()          # [packet id, times left to send, may wait]
        self.naks: dict[int, tuple[float, int]] = {}
        self.last_out = self.last_in = time.monotonic()
        self.closed = False
        self.known = None                   # set by the session: what it sent, to recognise echoes
        self.skip = None                    # set by the session: nodes whose fragments it does not keep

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

    # ------------------------------------------------------------------ handshake

    def handshake(self, user: str, password: str) -> None:
        """Steps 1-5 of the connect; raises VerseError (E940 nobody answered,
        E941 refused or another release) after ``timeout`` seconds."""
        for what, value in (("name", user), ("password", password)):
            if len(value.encode("utf-8")) > 31 or "\0" in value:
                raise fail("E945", f"the Verse {what} must be at most 31 bytes of UTF-8 without NUL")
        mine = crypto.KeyPair()
        hs = _Handshake()
        contact = _U32.pack(0) + bytes([codec.CMD_CONNECT, 0]) + crypto.to_bytes(mine.e) + crypto.to_bytes(mine.n)
        login = None
        attempts = 1
        deadline = time.monotonic() + self.timeout
        while True:
            now = time.monotonic()
            if hs.accept is not None:
                break
            if now >= deadline or (hs.refused and attempts > 1):
                raise self._handshake_failure(hs, user)
            wait = 0.5 if hs.refused else LOGIN_WAIT
            if hs.stage == 2 and now - hs.login_at > wait and deadline - now > 1.0:
                # The reference server sends its accept once: if it was lost, the
                # session it keeps for this address drops every later login (and
                # what it sends then looks like a refusal, which cannot be read
                # without the key).  A new port is a new address, so a new
                # session: start again; a second refusal is one.
                self.sock.close()
                self.sock = self._open_socket()
                hs = _Handshake(heard=True)
                attempts += 1
                continue
            if now - hs.last_send >= HANDSHAKE_RESEND:
                self._raw_send(contact if hs.stage == 0 else login)
                hs.last_send = now
            for dgram in self._recv_ready(min(deadline, hs.last_send + HANDSHAKE_RESEND) - now):
                hs.heard = True
                if len(dgram) < 6:
                    continue
                pid, cmd = _U32.unpack(dgram[:4])[0], dgram[4]
                if pid == 0 and cmd == codec.CMD_CONNECT and dgram[5] == 1 and hs.stage == 0:
                    if len(dgram) < 143:
                        self.diagnostics.append(codec.bad_data(self.peer_text, "a short handshake reply was dropped"))
                        continue
                    hs.version = dgram[6]
                    if hs.version != VERSION:
                        continue          # as the reference: ignored, and the contact goes on
                    e_host, n_host = crypto.from_bytes(dgram[15:79]), crypto.from_bytes(dgram[79:143])
                    block = bytearray(os.urandom(64))
                    block[0:32] = user.encode("utf-8").ljust(32, b"\0")
                    block[32:64] = password.encode("utf-8").ljust(32, b"\0")
                    block[31] = block[63] = 0
                    try:
                        sealed = crypto.modexp(bytes(block), e_host, n_host)
                    except ValueError:
                        raise fail("E941", f"Verse server {self.peer_text} sent a host key too small "
                                           "to carry the name and password")
                    login = _U32.pack(1) + bytes([codec.CMD_CONNECT, 2]) + sealed
                    hs.stage = 2
                    self._raw_send(login)
                    hs.last_send = hs.login_at = time.monotonic()
                elif pid == 1 and cmd == codec.CMD_ACCEPT and hs.stage == 2:
                    if len(dgram) < 73:
                        continue
                    hs.accept = dgram
                    break
                elif pid >= 2 and hs.stage == 2:
                    hs.refused = True     # an encrypted datagram before the accept: a deny or terminate
        self.avatar = _U32.unpack(hs.accept[5:9])[0]
        try:
            self.key = mine.decrypt(hs.accept[9:73])
        except ValueError:
            raise fail("E941", f"Verse server {self.peer_text} sent a data key that does not decrypt")
        # Step 5, as the reference client: the stage-1 shape with its own (zero) host id.
        self._raw_send(_U32.pack(0) + bytes([codec.CMD_CONNECT, 1, VERSION]) + bytes(136))
        # The handshake's own datagrams are acknowledged in the first data datagram.
        self.acks.extend([[0, 1, False], [1, 1, False]])
        self.last_in = self.last_out = time.monotonic()

    def _handshake_failure(self, hs: _Handshake, user: str) -> VerseError:
        t = f"{self.timeout:g} s"
        if hs.version is not None and hs.version != VERSION:
            return fail("E941", f"Verse server {self.peer_text} speaks protocol release {hs.version}; "
                                f"matc speaks release {VERSION}")
        if hs.refused:
            return fail("E941", f"Verse server {self.peer_text} refused the login of {user!r}")
        if hs.stage == 2:
            return fail("E941", f"Verse server {self.peer_text} did not accept the login of {user!r} "
                                f"within {t} (wrong name or password, or its one accept was lost: "
                                "try again)")
        if hs.heard:
            return fail("E940", f"{self.peer_text} answered, but not as a Verse server, within {t}")
        return fail("E940", f"no Verse server answered at {self.peer_text} within {t} (see --timeout)")

    # ------------------------------------------------------------------ datagrams

    def _raw_send(self, data: bytes) -> None:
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

    def _recv_ready(self, wait: float) -> list[bytes]:
        got = []
        try:
            r, _, _ = select.select([self.sock], [], [], max(wait, 0.0))
        except InterruptedError:
            return got
        if not r:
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

    def send(self, command: bytes) -> None:
        """Queue one command; a newer one with the same address replaces it."""
        if len(command) > MAX_DATAGRAM - 4 - 15:
            raise ValueError("command too long for a datagram")
        addr = codec.address(command)
        self._gen += 1
        if addr is not None:
            self.generation[addr] = self._gen
        self.queue.append((addr, self._gen, command))

    @property
    def idle(self) -> bool:
        """Nothing queued and nothing waiting for an ACK."""
        return not self.queue and not self.unacked

    def _current(self, addr, gen) -> bool:
        return addr is None or self.generation.get(addr) == gen

    def flush(self) -> None:
        """Send what the window allows, ACKs and NAKs first in each datagram.
        ACKs of datagrams that held only ACKs wait for other traffic (or the
        keep-alive), so two peers never acknowledge acknowledgements forever."""
        now = time.monotonic()
        self._resend_stale(now)
        while True:
            sendable = bool(self.queue) and self.unacked_bytes < WINDOW_BYTES
            urgent = sendable or any(not lazy for _, _, lazy in self.acks) or bool(self._due_naks(now))
            if not urgent and not (now - self.last_out >= KEEPALIVE):
                return
            body = bytearray()
            self._control_into(body, now)
            carried = []
            while self.queue and self.unacked_bytes + len(body) < WINDOW_BYTES:
                addr, gen, cmd = self.queue[0]
                if not self._current(addr, gen):
                    self.queue.popleft()
                    continue
                if 4 + len(body) + len(cmd) > MAX_DATAGRAM:
                    break
                self.queue.popleft()
                body += cmd
                carried.append((addr, gen, cmd))
            self._datagram(bytes(body), carried, now)
            if not carried:
                return
            if not self.queue:
                # The reference sends a lone pending ACK only after up to 1 s,
                # two at once: an empty datagram after the last one makes two.
                self._datagram(b"", [], now)
                return

    def _datagram(self, body: bytes, carried: list, now: float) -> None:
        if not body:
            # Never an empty datagram (receivers drop those as runts and the id
            # looks lost): repeat the ACK of the last datagram received.
            body = codec.ack((self.in_expected - 1) & 0xFFFFFFFF)
        pid = self.out_id
        self.out_id = (self.out_id + 1) & 0xFFFFFFFF or 1
        if carried:
            size = sum(len(c) for _, _, c in carried)
            self.unacked[pid] = _Sent(now, carried, size)
            self.unacked_bytes += size
            self.stats.command_bytes_out += size
        self._raw_send(crypto.xor_body(_U32.pack(pid) + body, self.key))

    def _due_naks(self, now: float) -> list[int]:
        return [p for p, (t, _) in self.naks.items() if t <= now]

    def _control_into(self, body: bytearray, now: float) -> None:
        for item in list(self.acks)[:200]:       # 1,000 bytes of ACKs at most per datagram
            body += codec.ack(item[0])
            item[1] -= 1
            item[2] = True          # its repeats ride along with later traffic
        self.acks = deque(a for a in self.acks if a[1] > 0)
        for pid in self._due_naks(now)[:40]:
            _, left = self.naks[pid]
            body += codec.nak(pid)
            if left <= 1:
                del self.naks[pid]
            else:
                self.naks[pid] = (now + 0.15, left - 1)

    def _requeue(self, sent: _Sent) -> None:
        self.unacked_bytes -= sent.size
        for addr, gen, cmd in reversed(sent.commands):
            if self._current(addr, gen):
                self.queue.appendleft((addr, gen, cmd))

    def _resend_stale(self, now: float) -> None:
        after = min(max(RESEND_AFTER, 6 * self.rtt), 3.0)
        for pid in [p for p, s in self.unacked.items() if now - s.at > after]:
            self.stats.resent += 1
            self._requeue(self.unacked.pop(pid))

    def pump(self, wait: float = 0.0) -> list:
        """Send what is due, wait up to ``wait`` s for datagrams, and return
        the commands that arrived (codec events, ACK/NAK handled here)."""
        self.flush()
        events = []
        for dgram in self._recv_ready(wait):
            events.extend(self._receive(dgram))
        if events:
            self.flush()
        return events

    def _receive(self, dgram: bytes) -> list:
        if len(dgram) < 4:
            self.diagnostics.append(codec.bad_data(self.peer_text, f"a {len(dgram)}-byte datagram was dropped"))
            return []
        pid = _U32.unpack(dgram[:4])[0]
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
        first = not self.seen_data
        self.seen_data = True
        for missing in range(self.in_expected, pid):
            # The reference server's first data datagram is id 3, not 2: a
            # NAK for an id never sent is ignored, so ask, but it is no loss.
            if not (first and missing == 2):
                self.stats.gaps_in += 1
                self.lossy = True
            self.naks[missing] = (now, 3)
        self.in_expected = pid + 1
        self.naks.pop(pid, None)
        events, diags = codec.read_body(data, source=self.peer_text, known=self.known, skip=self.skip)
        self.diagnostics.extend(diags)
        out = []
        only_control = True
        for ev in events:
            if isinstance(ev, codec.Ack):
                sent = self.unacked.pop(ev.packet_id, None)
                if sent is not None:
                    self.unacked_bytes -= sent.size
                    self.rtt = 0.875 * self.rtt + 0.125 * (now - sent.at)
            elif isinstance(ev, codec.Nak):
                self.stats.naks_in += 1
                self.lossy = True
                sent = self.unacked.pop(ev.packet_id, None)
                if sent is not None:
                    self._requeue(sent)
            else:
                only_control = False
                out.append(ev)
        # A datagram of ACKs alone is acknowledged once, with whatever goes next.
        self.acks.append([pid, 1 if only_control else ACK_REPEATS, only_control])
        while len(self.acks) > 4096:        # a flood is not followed without bound
            self.acks.popleft()
        return out

    def terminate(self, bye: str = "matc: done") -> None:
        """connect_terminate, sent at once out of sequence (no retry), as the reference."""
        if self.closed:
            return
        self.closed = True
        if self.key:
            with _suppress():
                pid = (self.out_id + 1) & 0xFFFFFFFF or 1
                self.sock.send(crypto.xor_body(_U32.pack(pid) + codec.connect_terminate(bye), self.key))
        self.sock.close()


class _suppress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return exc[0] is not None and issubclass(exc[0], OSError)
