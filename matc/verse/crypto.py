"""The connect handshake's RSA and the data stream's XOR, as Verse release 6
uses them (shared/spec/verse-session.md, KEYS and XOR).

RSA-512 with e = 65537, textbook modular exponentiation without padding: the
same routine encrypts and decrypts.  Numbers travel as 64 big-endian bytes.
The client makes a fresh key pair on every connect, as the reference does.
"""
from __future__ import annotations

import functools
import secrets

KEY_BYTES = 64                 # 512 bits
PUBLIC_EXPONENT = 65537
_SMALL_PRIMES = (3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97)


def _probably_prime(n: int, rounds: int = 10) -> bool:
    if any(n % p == 0 for p in _SMALL_PRIMES):
        return n in _SMALL_PRIMES
    d, s = n - 1, 0
    while d % 2 == 0:
        d, s = d // 2, s + 1
    for _ in range(rounds):
        x = pow(secrets.randbelow(n - 3) + 2, d, n)
        if x in (1, n - 1):
            continue
        for _ in range(s - 1):
            x = x * x % n
            if x == n - 1:
                break
        else:
            return False
    return True


def _prime(bits: int) -> int:
    """A random prime with its top two bits set (so p * q has all 512 bits)."""
    while True:
        n = secrets.randbits(bits) | (3 << (bits - 2)) | 1
        if (n - 1) % PUBLIC_EXPONENT and _probably_prime(n):
            return n


class KeyPair:
    """An RSA-512 key: ``e`` and ``n`` go to the peer, ``d`` stays here."""

    def __init__(self) -> None:
        while True:
            p, q = _prime(256), _prime(256)
            if p == q:
                continue
            phi = (p - 1) * (q - 1)
            try:
                self.d = pow(PUBLIC_EXPONENT, -1, phi)
            except ValueError:      # e shares a factor with phi: try again
                continue
            self.e, self.n = PUBLIC_EXPONENT, p * q
            return

    def decrypt(self, block: bytes) -> bytes:
        return modexp(block, self.d, self.n)


def to_bytes(x: int) -> bytes:
    return x.to_bytes(KEY_BYTES, "big")


def from_bytes(b: bytes) -> int:
    return int.from_bytes(b, "big")


def modexp(block: bytes, exponent: int, n: int) -> bytes:
    """block ** exponent mod n, both ends 64 big-endian bytes.  A block not
    below n cannot survive the round trip: ValueError."""
    x = from_bytes(block)
    if not 0 < n or x >= n:
        raise ValueError("the block is not below the RSA modulus")
    return to_bytes(pow(x, exponent, n))


def xor_body(datagram: bytes, key: bytes) -> bytes:
    """A datagram with bytes 4.. XORed with the 64-byte data key, starting at
    the offset the clear packet id picks (K[id mod 64]).  Its own inverse."""
    if len(datagram) <= 4:
        return bytes(datagram)
    packet_id = int.from_bytes(datagram[:4], "big")
    n = len(datagram) - 4
    off = key[packet_id % KEY_BYTES]
    if n <= _STREAM:
        stream = _stream_prefix(key, off, n)
    else:
        stream = int.from_bytes(_keystream(key, off, n // KEY_BYTES + 1)[:n], "little")
    # one big-integer XOR per datagram, never a Python loop over its bytes; little-endian, as
    # the XOR is bytewise either way and CPython converts that order ~10 % faster
    body = int.from_bytes(datagram[4:], "little") ^ stream
    return datagram[:4] + body.to_bytes(n, "little")


_STREAM = 1500                 # a datagram's most bytes: one cached stream per offset covers any


@functools.lru_cache(maxsize=256)
def _keystream(key: bytes, off: int, repeats: int) -> bytes:
    """The key bytes that datagram bytes 4.. are XORed with (byte j with
    K[(j + off) mod 64]), ``repeats`` times 64 of them: made once per key and
    offset (a session has 64 offsets), not once per datagram."""
    start = (4 + off) % KEY_BYTES
    return (key[start:] + key[:start]) * repeats


@functools.lru_cache(maxsize=256)
def _stream_number(key: bytes, off: int) -> int:
    """The first _STREAM bytes of _keystream(key, off) as one little-endian
    number (the conversion was a third of a datagram's XOR)."""
    return int.from_bytes(_keystream(key, off, _STREAM // KEY_BYTES + 1)[:_STREAM], "little")


@functools.lru_cache(maxsize=2048)
def _stream_prefix(key: bytes, off: int, n: int) -> int:
    """The stream's first ``n`` bytes as a number (the low n bytes of
    _stream_number): a session's datagrams come in a few lengths per offset,
    so each is cut once, not at every datagram (at most 2,048 of up to 1,500
    bytes are kept: 3 MB)."""
    return _stream_number(key, off) & ((1 << (n << 3)) - 1)
