"""Fuzz the byte-stream decoder: random and mutated inputs must give
diagnostics, never an exception or a hang.

    python bench/fuzz_decoder.py --count 100000 --seed 1

For each input it checks that :func:`decode_stream` returns, within a time
bound, diagnostics with known codes and spans inside the input; and that every
decoded material the encoder accepts survives encode -> decode unchanged (up to
renumbering), which ties the decoder's reading to the encoder's writing.
The test suite runs a small version (tests/test_wire_decode.py).
"""
from __future__ import annotations

import argparse
import math
import random
import signal
import struct
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from matc.backends.wire import EncodeError, encode_material, wire_ids  # noqa: E402
from matc.readers.wire import decode_stream  # noqa: E402
from matc.diagnostics import CODES, Diagnostic  # noqa: E402
from matc.ir.fragments import (ENUM, FRAGMENT_CLASSES, MATRIX16, NAME, NODE, RAMP_POINTS, REAL,  # noqa: E402
                     REF, BOOL, FragmentType, Material, RampPoint, fragment_key, relink,
                     wire_fields)

INTERESTING_BYTES = (0x00, 0x01, 0x02, 0x0A, 0x0F, 0x10, 0x2E, 0x30, 0x31, 0x44, 0x7F, 0x80,
                     0xFE, 0xFF)
FLOATS = (0.0, -0.0, 1.0, 0.5, -1.0, math.nan, math.inf, -math.inf, 5e-324, 1e308)


class Hang(Exception):
    pass


@dataclass
class Stats:
    inputs: int = 0
    clean: int = 0
    codes: Counter = field(default_factory=Counter)
    fragments: int = 0
    reencoded: int = 0
    failures: list = field(default_factory=list)
    slowest: float = 0.0

    def report(self) -> str:
        codes = " ".join(f"{c}={n}" for c, n in sorted(self.codes.items()))
        return (f"inputs {self.inputs}  clean {self.clean}  fragments decoded {self.fragments}  "
                f"re-encoded round trips {self.reencoded}  failures {len(self.failures)}  "
                f"slowest {self.slowest * 1000:.1f} ms\ndiagnostics: {codes}")


# --------------------------------------------------------------------------- inputs


def _random_value(rng: random.Random, kind: str, enum, n_before: int):
    if kind == REAL:
        return rng.choice(FLOATS) if rng.random() < 0.5 else rng.uniform(-10, 10)
    if kind == ENUM:
        return rng.choice(list(enum))
    if kind == BOOL:
        return rng.random() < 0.5
    if kind == NODE:
        return rng.choice((0xFFFFFFFF, rng.randrange(1 << 32)))
    if kind == NAME:
        return "".join(rng.choice("abcxyz_\u00e9") for _ in range(rng.randrange(8)))
    if kind == REF:
        return rng.randrange(n_before) if n_before and rng.random() < 0.8 else None
    if kind == MATRIX16:
        return tuple(_random_value(rng, REAL, None, 0) for _ in range(16))
    if kind == RAMP_POINTS:
        n = rng.randrange(1, 6)
        return tuple(RampPoint(float(i), *(_random_value(rng, REAL, None, 0) for _ in range(3)))
                     for i in range(n))
    raise AssertionError(kind)


def random_material(rng: random.Random) -> Material:
    frags = {}
    for i in range(rng.randrange(1, 10)):
        cls = FRAGMENT_CLASSES[FragmentType(rng.randrange(16))]
        frags[i] = cls(**{wf.name: _random_value(rng, wf.kind, wf.enum, i) for wf in wire_fields(cls)})
    return Material("fuzz", frags)


def seeds(rng: random.Random, n: int = 64) -> list[bytes]:
    out = []
    for i in range(n):
        out.append(encode_material(random_material(rng), rng.randrange(1, 20),
                                   create_node=rng.random() < 0.5,
                                   real64_order=rng.choice(("reference", "big-endian"))))
    return out


def mutate(rng: random.Random, data: bytes, pool: list[bytes]) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randrange(1, 5)):
        op = rng.randrange(8)
        if op == 0 and b:                                  # flip a bit
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1 and b:                                # an interesting byte
            b[rng.randrange(len(b))] = rng.choice(INTERESTING_BYTES)
        elif op == 2:                                      # insert random bytes
            i = rng.randrange(len(b) + 1)
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 9)))
        elif op == 3 and b:                                # delete a range
            i = rng.randrange(len(b))
            del b[i:i + rng.randrange(1, 17)]
        elif op == 4 and b:                                # truncate
            del b[rng.randrange(len(b)):]
        elif op == 5:                                      # splice another seed in
            other = rng.choice(pool)
            i = rng.randrange(len(b) + 1)
            b[i:i] = other[rng.randrange(len(other) + 1):]
        elif op == 6 and b:                                # a 16-bit field set to an edge
            i = rng.randrange(len(b))
            b[i:i + 2] = struct.pack(">H", rng.choice((0, 1, 32, 33, 0xFFFE, 0xFFFF)))
        elif op == 7 and len(b) >= 8:                      # duplicate a slice (repeat commands)
            i = rng.randrange(len(b))
            b[i:i] = b[i:i + rng.randrange(1, 64)]
    return bytes(b)


def random_input(rng: random.Random, pool: list[bytes]) -> bytes:
    r = rng.random()
    if r < 0.15:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 64)))
    if r < 0.25:   # a plausible command header, then noise
        head = bytes([0x44]) + struct.pack(">IHB", rng.randrange(4), rng.choice((0, 1, 0xFFFF)),
                                          rng.randrange(256))
        return head + bytes(rng.randrange(256) for _ in range(rng.randrange(0, 80)))
    if r < 0.3:    # commands concatenated, including destroys and server-chosen ids
        parts = []
        for _ in range(rng.randrange(1, 20)):
            fid = rng.choice((0, 1, 2, 31, 32, 33, 64, 0xFFFF))
            if rng.random() < 0.3:
                parts.append(struct.pack(">BIHB", 0x44, 1, fid, 0xFF))
            else:
                parts.append(struct.pack(">BIHB", 0x44, 1, fid, 5))
        return b"".join(parts)
    return mutate(rng, rng.choice(pool), pool)


# --------------------------------------------------------------------------- checks


def _same_up_to_renumbering(m: Material, back: Material) -> bool:
    ids = wire_ids(m)
    want = {ids[g]: fragment_key(relink(f, ids)) for g, f in m.fragments.items()}
    got = {g: fragment_key(f) for g, f in back.fragments.items()}
    return want == got


def check_one(data: bytes, stats: Stats, time_limit: float) -> None:
    stats.inputs += 1
    t0 = time.perf_counter()
    try:
        signal.setitimer(signal.ITIMER_REAL, time_limit)
        try:
            res = decode_stream(data, source="fuzz")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    except Hang:
        stats.failures.append(("hang", data))
        return
    except Exception as e:  # noqa: BLE001 - any exception is the finding
        stats.failures.append((f"{type(e).__name__}: {e}", data))
        return
    stats.slowest = max(stats.slowest, time.perf_counter() - t0)
    for d in res.diagnostics:
        if not isinstance(d, Diagnostic) or d.code not in CODES or d.span is None \
                or not 1 <= d.span.col <= len(data) + 1 or "byte " not in d.message:
            stats.failures.append((f"bad diagnostic {d!r}", data))
            return
        stats.codes[d.code] += 1
    if not res.diagnostics:
        stats.clean += 1
    for m in res.materials:
        stats.fragments += len(m.fragments)
        if not m.fragments:
            continue               # an empty node encodes to no bytes at all
        try:
            again = encode_material(m, 1)
        except EncodeError:
            continue               # not sendable (dangling link, long name...): fine
        back = decode_stream(again)
        if back.diagnostics or len(back.materials) != 1 or not _same_up_to_renumbering(m, back.materials[0]):
            stats.failures.append(("re-encoded material does not decode to itself", data))
            return
        stats.reencoded += 1


def _on_alarm(signum, frame):
    raise Hang()


def run(count: int, seed: int = 0, time_limit: float = 2.0) -> Stats:
    rng = random.Random(seed)
    pool = seeds(rng)
    stats = Stats()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    try:
        for data in pool:
            check_one(data, stats, time_limit)
        big = b"".join(pool) * 8           # an oversized but valid stream
        check_one(big, stats, time_limit * 5)
        check_one(bytes(rng.randrange(256) for _ in range(1 << 16)), stats, time_limit)
        while stats.inputs < count:
            check_one(random_input(rng, pool), stats, time_limit)
    finally:
        signal.signal(signal.SIGALRM, old)
    return stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=100000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=2.0, help="seconds per input")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    stats = run(args.count, args.seed, args.time_limit)
    print(stats.report())
    print(f"{time.perf_counter() - t0:.1f} s")
    for why, data in stats.failures[:10]:
        print(f"FAIL {why}: {data[:80].hex()}{'...' if len(data) > 80 else ''}")
    return 1 if stats.failures else 0


if __name__ == "__main__":
    sys.exit(main())
