"""The connect handshake, steps 1-5 of shared/spec/verse-session.md: the
contact (our RSA key), the login sealed with the server's key, and the accept
that carries the avatar and the XOR key of the data phase.

Stages as the reference client numbers them: 0 the contact is out, 2 the
login is out.  The transport gives the socket; this module only says what to
send when and what a reply means.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Optional

from matc.verse import codec, crypto
from matc.verse.packets import U32
from matc.verse.transport import VERSION, Transport, VerseError, fail

HANDSHAKE_RESEND = 0.25     # s between re-sends of a handshake stage
LOGIN_WAIT = 2.5            # s for the accept after the login (the reference server takes up to 1 s)


@dataclass
class _Handshake:
    stage: int = 0
    last_send: float = 0.0
    heard: bool = False
    accept: Optional[bytes] = None
    refused: bool = False
    version: Optional[int] = None
    login_at: float = 0.0


def handshake(t: Transport, user: str, password: str) -> None:
    """Steps 1-5 of the connect over ``t``; raises VerseError (E940 nobody
    answered, E941 refused or another release) after ``t.timeout`` seconds."""
    _check_credentials(user, password)
    mine = crypto.KeyPair()
    hs = _Handshake()
    contact = U32.pack(0) + bytes([codec.CMD_CONNECT, 0]) + crypto.to_bytes(mine.e) + crypto.to_bytes(mine.n)
    login = None
    attempts = 1
    deadline = time.monotonic() + t.timeout
    while True:
        now = time.monotonic()
        if hs.accept is not None:
            break
        if now >= deadline or (hs.refused and attempts > 1):
            raise _failure(t, hs, user)
        if _accept_lost(hs, now, deadline):
            # The reference server sends its accept once: if it was lost, the
            # session it keeps for this address drops every later login (and
            # what it sends then looks like a refusal, which cannot be read
            # without the key).  A new port is a new address, so a new
            # session: start again; a second refusal is one.
            t.reopen()
            hs = _Handshake(heard=True)
            attempts += 1
            continue
        if now - hs.last_send >= HANDSHAKE_RESEND:
            t.send_raw(contact if hs.stage == 0 else login)
            hs.last_send = now
        for dgram in t.recv_ready(min(deadline, hs.last_send + HANDSHAKE_RESEND) - now):
            login = _read_reply(t, hs, dgram, user, password) or login
            if hs.accept is not None:
                break
    _accepted(t, hs, mine)


def _check_credentials(user: str, password: str) -> None:
    for what, value in (("name", user), ("password", password)):
        if len(value.encode("utf-8")) > 31 or "\0" in value:
            raise fail("E945", f"the Verse {what} must be at most 31 bytes of UTF-8 without NUL")


def _accept_lost(hs: _Handshake, now: float, deadline: float) -> bool:
    """The login has waited long enough that its accept is taken as lost
    (half a second after a refusal), with time left for another try."""
    wait = 0.5 if hs.refused else LOGIN_WAIT
    return hs.stage == 2 and now - hs.login_at > wait and deadline - now > 1.0


def _read_reply(t: Transport, hs: _Handshake, dgram: bytes, user: str, password: str) -> Optional[bytes]:
    """Take one datagram of the handshake into ``hs``; the login datagram,
    already sent, when it was the server's key (stage 1)."""
    hs.heard = True
    if len(dgram) < 6:
        return None
    pid, cmd = U32.unpack(dgram[:4])[0], dgram[4]
    if pid == 0 and cmd == codec.CMD_CONNECT and dgram[5] == 1 and hs.stage == 0:
        if len(dgram) < 143:
            t.diagnostics.append(codec.bad_data(t.peer_text, "a short handshake reply was dropped"))
            return None
        hs.version = dgram[6]
        if hs.version != VERSION:
            return None           # as the reference: ignored, and the contact goes on
        login = _login(t, dgram, user, password)
        hs.stage = 2
        t.send_raw(login)
        hs.last_send = hs.login_at = time.monotonic()
        return login
    if pid == 1 and cmd == codec.CMD_ACCEPT and hs.stage == 2:
        if len(dgram) >= 73:
            hs.accept = dgram
    elif pid >= 2 and hs.stage == 2:
        hs.refused = True         # an encrypted datagram before the accept: a deny or terminate
    return None


def _login(t: Transport, reply: bytes, user: str, password: str) -> bytes:
    """Step 3: the name and password, sealed with the host key of ``reply``."""
    e_host, n_host = crypto.from_bytes(reply[15:79]), crypto.from_bytes(reply[79:143])
    block = bytearray(os.urandom(64))
    block[0:32] = user.encode("utf-8").ljust(32, b"\0")
    block[32:64] = password.encode("utf-8").ljust(32, b"\0")
    block[31] = block[63] = 0
    try:
        sealed = crypto.modexp(bytes(block), e_host, n_host)
    except ValueError:
        raise fail("E941", f"Verse server {t.peer_text} sent a host key too small "
                           "to carry the name and password")
    return U32.pack(1) + bytes([codec.CMD_CONNECT, 2]) + sealed


def _accepted(t: Transport, hs: _Handshake, mine: crypto.KeyPair) -> None:
    """Step 5: the avatar and data key from the accept, and the transport
    made ready for the data phase."""
    t.avatar = U32.unpack(hs.accept[5:9])[0]
    try:
        t.key = mine.decrypt(hs.accept[9:73])
    except ValueError:
        raise fail("E941", f"Verse server {t.peer_text} sent a data key that does not decrypt")
    # Step 5, as the reference client: the stage-1 shape with its own (zero) host id.
    t.send_raw(U32.pack(0) + bytes([codec.CMD_CONNECT, 1, VERSION]) + bytes(136))
    # The handshake's own datagrams are acknowledged in the first data datagram.
    t.acks.extend([[0, 1, False], [1, 1, False]])
    t.last_in = t.last_out = time.monotonic()


def _failure(t: Transport, hs: _Handshake, user: str) -> VerseError:
    s = f"{t.timeout:g} s"
    if hs.version is not None and hs.version != VERSION:
        return fail("E941", f"Verse server {t.peer_text} speaks protocol release {hs.version}; "
                            f"matc speaks release {VERSION}")
    if hs.refused:
        return fail("E941", f"Verse server {t.peer_text} refused the login of {user!r}")
    if hs.stage == 2:
        return fail("E941", f"Verse server {t.peer_text} did not accept the login of {user!r} "
                            f"within {s} (wrong name or password, or its one accept was lost: "
                            "try again)")
    if hs.heard:
        return fail("E940", f"{t.peer_text} answered, but not as a Verse server, within {s}")
    return fail("E940", f"no Verse server answered at {t.peer_text} within {s} (see --timeout)")
