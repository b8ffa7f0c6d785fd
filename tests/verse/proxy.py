"""A lossy UDP proxy for fault tests: clients talk to ``proxy.address``; each
client gets an upstream socket of its own towards the host (so the host still
sees one peer per client).  Every datagram, either way, is dropped,
duplicated or held back (reordered: sent after the next datagram of its
direction, or after ``hold`` seconds at the latest) by a seeded RNG, so a
failing run can be repeated.  Stdlib only.
"""
from __future__ import annotations

import collections
import random
import select
import socket
import threading
import time
from typing import Optional


class LossyProxy:
    def __init__(self, upstream: tuple, *, drop: float = 0.10, duplicate: float = 0.05, reorder: float = 0.05,
                 seed: int = 22, hold: float = 0.02, port: int = 0):
        self.upstream = upstream
        self.drop, self.duplicate, self.reorder = drop, duplicate, reorder
        self.hold = hold
        self.rng = random.Random(seed)
        self.port = port
        self.stats = collections.Counter()      # forwarded / dropped / duplicated / reordered, by direction
        self.blackhole = False                  # True: drop everything (a cut cable)
        self._lock = threading.Lock()
        self._thread: Optional[threading.Thread] = None

    @property
    def address(self) -> tuple:
        return ("127.0.0.1", self.port)

    @property
    def server(self) -> str:
        return f"127.0.0.1:{self.port}"

    def start(self) -> "LossyProxy":
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", self.port))
        self.port = self._front.getsockname()[1]
        self._uplinks: dict = {}          # client address -> its socket towards the host
        self._clients: dict = {}          # that socket -> client address
        self._held: dict = {}             # direction -> (due, socket, data, to)
        self._wake = socket.socketpair()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f"lossy-proxy-{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stopping = True
        self._wake[1].send(b"x")
        self._thread.join(5)
        self._thread = None
        for s in [self._front, *self._uplinks.values(), *self._wake]:
            s.close()

    def __enter__(self) -> "LossyProxy":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stopping:
            now = time.monotonic()
            timeout = min([h[0] - now for h in self._held.values()] + [0.5])
            socks = [self._front, self._wake[0], *self._uplinks.values()]
            try:
                ready, _, _ = select.select(socks, [], [], max(timeout, 0.0005))
            except (OSError, ValueError):
                return
            if self._stopping:
                return
            for sock in ready:
                if sock is self._wake[0]:
                    continue
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:
                    continue
                if sock is self._front:
                    up = self._uplinks.get(addr)
                    if up is None:
                        up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                        up.bind(("127.0.0.1", 0))
                        self._uplinks[addr], self._clients[up] = up, addr
                    self._pass("up", up, data, self.upstream)
                else:
                    self._pass("down", self._front, data, self._clients[sock])
            now = time.monotonic()
            for direction, (due, sock, data, to) in list(self._held.items()):
                if now >= due:
                    del self._held[direction]
                    self._send(sock, data, to)

    def _pass(self, direction: str, sock, data: bytes, to) -> None:
        with self._lock:
            r = self.rng.random()
            dup = self.rng.random() < self.duplicate
            late = self.rng.random() < self.reorder
        if self.blackhole or r < self.drop:
            self.stats[direction + "_dropped"] += 1
            return
        held = self._held.pop(direction, None)
        if late and held is None:
            self.stats[direction + "_reordered"] += 1
            self._held[direction] = (time.monotonic() + self.hold, sock, data, to)
        else:
            self._send(sock, data, to)
        if dup:
            self.stats[direction + "_duplicated"] += 1
            self._send(sock, data, to)
        if held is not None:
            self._send(held[1], held[2], held[3])           # the held one now comes after this one

    def _send(self, sock, data: bytes, to) -> None:
        try:
            sock.sendto(data, to)
            self.stats["forwarded"] += 1
        except OSError:
            self.stats["send_errors"] += 1
