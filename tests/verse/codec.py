"""Byte-level pieces of Verse release 6 for the test-side host: the RSA
login exchange, the XOR stream, scalars, and the command layouts the host
understands.  Written from the protocol documents and the reference
implementation's observed behaviour (shared/spec/verse-session.md,
wire-format.md); it shares no code with matc.verse, on purpose: the host is a
second, independent reading of the protocol that matc's client is tested
against.  Stdlib only.
"""
from __future__ import annotations

import functools
import os
import random
import struct

RELEASE = 6                 # V_RELEASE_NUMBER: what stage 1 of the handshake announces
DEFAULT_PORT = 4950
MAX_DATAGRAM = 1500
KEY_BYTES = 64              # RSA-512 numbers, big-endian on the wire
PUBLIC_EXPONENT = 65537

# command ids (system commands and the material node's one command)
CONNECT, ACCEPT, TERMINATE, PING, ERROR_MESSAGE, ACK, NAK = 0, 1, 2, 5, 6, 7, 8
NODE_INDEX_SUBSCRIBE, NODE_CREATE, NODE_SUBSCRIBE = 9, 10, 11
TAG_GROUP_CREATE, TAG_GROUP_SUBSCRIBE, NODE_NAME_SET = 16, 17, 19
M_FRAGMENT = 68

COMMAND_NAMES = {
    TERMINATE: "connect_terminate", ERROR_MESSAGE: "error_message", ACK: "packet_ack", NAK: "packet_nak",
    NODE_INDEX_SUBSCRIBE: "node_index_subscribe", NODE_CREATE: "node_create", NODE_SUBSCRIBE: "node_subscribe",
    TAG_GROUP_CREATE: "tag_group_create", TAG_GROUP_SUBSCRIBE: "tag_group_subscribe",
    NODE_NAME_SET: "node_name_set", M_FRAGMENT: "m_fragment_create",
}

NODE_TYPES = ("object", "geometry", "material", "bitmap", "text", "curve", "audio")
OBJECT, MATERIAL = 0, 2
OWNER_OTHER, OWNER_MINE = 0, 1
NO_OWNER = 0xFFFFFFFF       # what a node's owner becomes when its client leaves
FRAGMENT_TYPES = ("color", "light", "reflection", "transparency", "volume", "view", "geometry", "texture",
                  "noise", "blender", "clamp", "matrix", "ramp", "animation", "alternative", "output")
DESTROY_TYPE = 255          # any fragment type above 15 means destroy; 255 is what senders write
RAMP_MAX_POINTS = 48

U8, U16, U32 = struct.Struct(">B"), struct.Struct(">H"), struct.Struct(">I")
FRAGMENT_HEAD = struct.Struct(">IHB")       # m_fragment_create after its command byte: node, fragment id, type


class Malformed(ValueError):
    """A command that cannot be parsed: the receiver drops the rest of its datagram."""


# ----------------------------------------------------------------------------- RSA

def _probably_prime(n: int, rng: random.Random, rounds: int = 10) -> bool:
    if n < 2:
        return False
    for p in (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37):
        if n % p == 0:
            return n == p
    d, s = n - 1, 0
    while d % 2 == 0:
        d, s = d // 2, s + 1
    for _ in range(rounds):
        x = pow(rng.randrange(2, n - 1), d, n)
        if x in (1, n - 1):
            continue
        for _ in range(s - 1):
            x = x * x % n
            if x == n - 1:
                break
        else:
            return False
    return True


def _prime(bits: int, rng: random.Random) -> int:
    while True:
        # top two bits set, so that p*q has all 2*bits bits; odd
        n = rng.getrandbits(bits) | (3 << (bits - 2)) | 1
        if _probably_prime(n, rng):
            return n


class RSAKey:
    """A textbook RSA-512 key pair as both ends of a Verse login make one:
    e = 65537, p and q 256-bit primes, no padding; the same modexp encrypts
    and decrypts."""

    def __init__(self, seed=None):
        rng = random.Random(seed if seed is not None else os.urandom(16))
        while True:
            p, q = _prime(256, rng), _prime(256, rng)
            phi = (p - 1) * (q - 1)
            if p != q and phi % PUBLIC_EXPONENT:
                break
        self.n = p * q
        self.e = PUBLIC_EXPONENT
        self.d = pow(self.e, -1, phi)

    def public_bytes(self) -> tuple[bytes, bytes]:
        return to_key_bytes(self.e), to_key_bytes(self.n)

    def decrypt(self, block: bytes) -> bytes:
        return to_key_bytes(pow(int.from_bytes(block, "big"), self.d, self.n))


def to_key_bytes(x: int) -> bytes:
    return x.to_bytes(KEY_BYTES, "big")


def rsa_apply(block: bytes, exponent: bytes, modulus: bytes) -> bytes:
    """The one routine both directions use: block ** exponent mod modulus."""
    return to_key_bytes(pow(int.from_bytes(block, "big"), int.from_bytes(exponent, "big"),
                            int.from_bytes(modulus, "big")))


def new_data_key(rng=None) -> bytes:
    key = bytearray(rng.randbytes(KEY_BYTES) if rng is not None else os.urandom(KEY_BYTES))
    key[0] &= 0x3F              # below any client modulus, so RSA can carry it
    return bytes(key)


def xor_stream(datagram: bytes, key: bytes) -> bytes:
    """Encrypts or decrypts (the same operation) everything after the packet id:
    byte j ^= key[(j + key[id % 64]) % 64]."""
    pid = U32.unpack_from(datagram)[0]
    n = len(datagram) - 4
    if n <= 0:
        return bytes(datagram)
    start = (4 + key[pid % KEY_BYTES]) % KEY_BYTES
    if n <= _STREAM_BYTES:
        stream = _stream_prefix(key, start, n)
    else:
        stream = int.from_bytes(((key[start:] + key[:start]) * (n // KEY_BYTES + 1))[:n], "little")
    # one big-integer XOR instead of a Python loop over the bytes (bytewise: little-endian
    # numbers give the same bytes, and CPython converts that order faster)
    body = int.from_bytes(datagram[4:], "little") ^ stream
    return bytes(datagram[:4]) + body.to_bytes(n, "little")


_STREAM_BYTES = 1536


@functools.lru_cache(maxsize=2048)
def _stream_prefix(key: bytes, start: int, n: int) -> int:
    """The key stream from ``start``, its first ``n`` bytes as a little-endian
    number, made once per key, start and length, not per datagram (the host's
    CPU counts in bench_verse)."""
    whole = ((key[start:] + key[:start]) * (_STREAM_BYTES // KEY_BYTES))[:n]
    return int.from_bytes(whole, "little")


def login_block(name: str, password: str, rng=None) -> bytes:
    """The 64 bytes a client encrypts at stage 2: random fill, name at 0-31,
    password at 32-63 (each a C string of at most 31 bytes), byte 63 zero."""
    rng = rng or random.Random()
    block = bytearray(rng.randbytes(KEY_BYTES))
    for at, text in ((0, name), (32, password)):
        raw = text.encode("utf-8")[:31] + b"\0"
        block[at:at + len(raw)] = raw
    block[63] = 0
    return bytes(block)


def split_login(block: bytes) -> tuple[str, str]:
    def cstr(b: bytes) -> str:
        return b.split(b"\0", 1)[0].decode("utf-8", "replace")
    return cstr(block[0:32]), cstr(block[32:64])


# ----------------------------------------------------------------------------- scalars

def pack_string(s, cap: int) -> bytes:
    """Sender's rule: up to ``cap`` characters before the first NUL, then a NUL."""
    raw = s.encode("utf-8") if isinstance(s, str) else bytes(s)
    return raw.split(b"\0", 1)[0][:cap] + b"\0"


def real64_bytes(x: float) -> bytes:
    """A double as x86 reference builds send it: the low 32-bit word first, each word big-endian."""
    bits = struct.unpack("<Q", struct.pack("<d", x))[0]
    return U32.pack(bits & 0xFFFFFFFF) + U32.pack(bits >> 32)


def real64_value(raw: bytes) -> float:
    lo, hi = struct.unpack(">II", raw)
    return struct.unpack("<d", struct.pack("<Q", (hi << 32) | lo))[0]


class Reader:
    """A cursor over one command's bytes with the reference receiver's rules."""

    def __init__(self, data: bytes, pos: int = 0):
        self.data, self.pos = data, pos

    def left(self) -> int:
        return len(self.data) - self.pos

    def need(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise Malformed(f"command needs {n} more bytes, {self.left()} left")

    def take(self, n: int) -> bytes:
        end = self.pos + n
        if end > len(self.data):
            raise Malformed(f"command needs {n} more bytes, {self.left()} left")
        b = self.data[self.pos:end]
        self.pos = end
        return b

    def u8(self) -> int:
        return self.take(1)[0]

    def unpack(self, layout: struct.Struct) -> tuple:
        """Several fixed fields at once (a fragment's ids and type: one call per command, not three)."""
        return layout.unpack(self.take(layout.size))

    def u16(self) -> int:
        return U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return U32.unpack(self.take(4))[0]

    def string(self, cap: int) -> str:
        """Receiver's rule: at most cap-1 characters, then exactly one more byte
        consumed as the terminator (whatever it is)."""
        if self.left() < 1:
            raise Malformed("string runs past the end of the datagram")
        limit = min(cap - 1, self.left() - 1)
        end = self.pos
        while end - self.pos < limit and self.data[end] != 0:
            end += 1
        text = self.data[self.pos:end]
        self.pos = end + 1
        return text.decode("utf-8", "surrogateescape")


# ----------------------------------------------------------------------------- fragments

# Field layouts in wire order (shared/spec/wire-format.md); kinds: r = real64,
# b = u8, h = u16 (a fragment id), i = u32 (a node id), s = string16.
FRAGMENT_LAYOUTS = {
    0: (("red", "r"), ("green", "r"), ("blue", "r")),
    1: (("type", "b"), ("normal_falloff", "r"), ("brdf", "i"), ("brdf_r", "s"), ("brdf_g", "s"), ("brdf_b", "s")),
    2: (("normal_falloff", "r"),),
    3: (("normal_falloff", "r"), ("refraction_index", "r")),
    4: (("diffusion", "r"), ("col_r", "r"), ("col_g", "r"), ("col_b", "r")),
    5: (),
    6: (("layer_r", "s"), ("layer_g", "s"), ("layer_b", "s")),
    7: (("bitmap", "i"), ("layer_r", "s"), ("layer_g", "s"), ("layer_b", "s"), ("filtered", "b"), ("mapping", "h")),
    8: (("type", "b"), ("mapping", "h")),
    9: (("type", "b"), ("data_a", "h"), ("data_b", "h"), ("control", "h")),
    10: (("min", "b"), ("red", "r"), ("green", "r"), ("blue", "r"), ("data", "h")),
    11: tuple((f"m{i}", "r") for i in range(16)) + (("data", "h"),),
    12: None,                                  # ramp: see _read_ramp
    13: (("label", "s"),),
    14: (("alt_a", "h"), ("alt_b", "h")),
    15: (("label", "s"), ("front", "h"), ("back", "h")),
}
# The least each type's unpacker wants after the 7-byte header before it reads
# (the reference's own length checks; a ramp wants room for one point).
_MIN_BYTES = {0: 24, 1: 13, 2: 8, 3: 16, 4: 32, 7: 10, 8: 3, 9: 7, 10: 27, 11: 130, 12: 37, 14: 4}
_SIZES = {"r": 8, "b": 1, "h": 2, "i": 4}


# Types whose fields have a fixed size (no strings, not the ramp): their bytes are
# relayed as they came, and decoded only when a test looks at them.
FIXED_SIZES = {t: sum(_SIZES[k] for _, k in layout) for t, layout in FRAGMENT_LAYOUTS.items()
               if layout is not None and all(k != "s" for _, k in layout)}


def read_fragment_body(r: Reader, ftype: int) -> tuple[bytes | None, dict | None]:
    """(the field bytes a relay sends on, the fields or None where ``fields_of``
    decodes them later from those bytes).  The bytes are None for what a
    reference sender does not send at all (a 0-point ramp)."""
    size = FIXED_SIZES.get(ftype)
    if size is not None:
        return r.take(size), None
    fields = read_fragment(r, ftype)
    return write_fragment(ftype, fields), fields


def fields_of(ftype: int, body: bytes) -> dict:
    return read_fragment(Reader(body), ftype)


def _read_ramp(r: Reader) -> dict:
    fields = {"type": r.u8(), "channel": r.u8(), "mapping": r.u16()}
    count = r.u8()
    points = []
    while len(points) < count and len(points) < RAMP_MAX_POINTS and r.left() >= 32:
        points.append(tuple(real64_value(r.take(8)) for _ in range(4)))
    fields["points"] = points             # the receiver lowers point_count to what it read
    return fields


def read_fragment(r: Reader, ftype: int) -> dict:
    """The fields of a fragment of type ``ftype`` (0..15) as the reference reads them."""
    r.need(_MIN_BYTES.get(ftype, 0))
    if ftype == 12:
        return _read_ramp(r)
    fields = {}
    for name, kind in FRAGMENT_LAYOUTS[ftype]:
        if kind == "s":
            fields[name] = r.string(16)
        elif kind == "r":
            fields[name] = real64_value(r.take(8))
        else:
            raw = r.take(_SIZES[kind])
            fields[name] = int.from_bytes(raw, "big")
        if ftype == 15 and name == "label":
            r.need(4)
    return fields


def write_fragment(ftype: int, fields: dict) -> bytes | None:
    """The field bytes a reference sender writes (a relay re-packs what it
    read): a ramp stops at the first position not above the one before and at
    48 points; a ramp with no points is not sent at all (None)."""
    if ftype == 12:
        points = list(fields["points"])
        if not points:
            return None
        out = bytearray(bytes((fields["type"] & 0xFF, fields["channel"] & 0xFF)) + U16.pack(fields["mapping"]))
        kept, last = [], points[0][0] - 1
        for p in points[:RAMP_MAX_POINTS]:
            if not p[0] > last:
                break
            kept.append(p)
            last = p[0]
        out.append(len(kept))
        for p in kept:
            for x in p:
                out += real64_bytes(x)
        return bytes(out)
    out = bytearray()
    for name, kind in FRAGMENT_LAYOUTS[ftype]:
        v = fields[name]
        if kind == "s":
            out += pack_string(v.encode("utf-8", "surrogateescape"), 16)
        elif kind == "r":
            out += real64_bytes(v)
        else:
            out += int(v).to_bytes(_SIZES[kind], "big")
    return bytes(out)


_COMMAND_HEAD = struct.Struct(">BIHB")      # command byte, then FRAGMENT_HEAD


def fragment_command(node_id: int, frag_id: int, ftype: int, body: bytes) -> bytes:
    return _COMMAND_HEAD.pack(M_FRAGMENT, node_id, frag_id, ftype) + body


def fragment_destroy_command(node_id: int, frag_id: int) -> bytes:
    return bytes((M_FRAGMENT,)) + U32.pack(node_id) + U16.pack(frag_id) + bytes((DESTROY_TYPE,))


def node_create_command(node_id: int, ntype: int, owner: int) -> bytes:
    return bytes((NODE_CREATE,)) + U32.pack(node_id) + bytes((ntype, owner))


def node_name_command(node_id: int, name: str) -> bytes:
    return bytes((NODE_NAME_SET,)) + U32.pack(node_id) + pack_string(name, 512)


def address_of(command: bytes) -> bytes:
    """What a newer command with the same effect shares with an older one (the
    reference's "unique address": the command byte and its ids); a newer one
    replaces an unsent older one and cancels its re-send."""
    cmd = command[0]
    if cmd == M_FRAGMENT:
        return command[:7]
    if cmd in (NODE_CREATE, NODE_SUBSCRIBE, NODE_NAME_SET):
        return command[:5]
    return command
