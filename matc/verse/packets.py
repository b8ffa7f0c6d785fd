"""The data phase's packet bookkeeping, apart from the socket: outgoing ids,
the command queue (a newer command with the same address replaces an older
one), what is in flight until its ACK, the ACKs and NAKs still to send, and
the gaps in what arrived (shared/spec/verse-session.md).  matc.verse.transport
does the I/O and calls these.
"""
from __future__ import annotations

import operator
import struct
import time
from bisect import bisect_left, bisect_right
from collections import deque
from dataclasses import dataclass
from itertools import accumulate, chain
from typing import Optional

from matc.verse import codec

MAX_DATAGRAM = 1500
WINDOW_BYTES = 100_000      # unacknowledged command bytes in flight, as the reference
RESEND_AFTER = 0.6          # s without an ACK (at least; 6 round trips) before a datagram's commands go again
LOSSY_FOR = 1.0             # s after the last gap, NAK or timed-out datagram that the path still counts as lossy
ACK_REPEATS = 3
MAX_NAKS = 4096             # gaps asked for at once: a server whose ids leap ahead is not followed without bound
MAX_COMMAND = MAX_DATAGRAM - 4 - 15         # room left for the packet id and three ACKs
U32 = struct.Struct(">I")
_SMALLEST = 8               # a fragment destroy's bytes; a shorter command is looked at in a second batch
_COMMANDS = operator.itemgetter(2)
_HEAD, _FIRST_BYTE = operator.itemgetter(slice(0, 7)), operator.itemgetter(0)
_same = operator.eq


@dataclass
class _Sent:
    at: float
    commands: list            # [(addresses, generations, commands)]: the queue's runs it carried, in order
    size: int


@dataclass
class Stats:
    datagrams_out: int = 0
    datagrams_in: int = 0
    command_bytes_out: int = 0
    resent: int = 0
    naks_in: int = 0
    gaps_in: int = 0


class Packets:
    """Ids, queue, ACK/NAK and resend state of one session."""

    def __init__(self):
        self.stats = Stats()
        self.lossy_until = 0.0              # monotonic time until which the path counts as lossy
        self.out_id = 2
        self.in_expected = 2
        self.seen_data = False
        self.rtt = 0.05                     # smoothed seconds from a datagram to its ACK ...
        self.rtt_measured = False           # ... until the first ACK, a guess
        self.rtt_min: Optional[float] = None    # the shortest: the path and the server's turn, no queueing
        # runs of commands queued by one send_many each: [addresses, generations, commands, where the
        # unsent rest starts]; never an empty one, so an empty queue is one with nothing to send
        self.queue: deque = deque()
        self.generation: dict = {}
        self._gen = 0
        # the last generation of the newest send_many that queued an address queued before (or
        # twice): a command of a later generation has not been replaced, and needs no look-up
        self._replaced_at = 0
        # set by a caller about to queue more at once (a push between its chunks): the queue's last
        # commands, short of a datagram, wait for them instead of going in a datagram of their own
        self.hold_tail = False
        self.unacked: dict[int, _Sent] = {}
        self.unacked_bytes = 0
        self.acks: deque = deque()          # [packet id, times left to send, may wait]
        self.naks: dict[int, tuple[float, int]] = {}

    def send(self, command: bytes) -> None:
        """Queue one command; a newer one with the same address replaces it."""
        self.send_many((command,))

    def send_many(self, commands) -> None:
        """Queue ``commands`` in order, each encoded once.  Whole-list steps
        (a push of 65,000 fragments passes here with all of them): each
        command's address (a fragment's is its first 7 bytes), the newest
        generation of each address and the queue items are made by
        comprehensions and zip, not a Python loop of dict and deque calls per
        command."""
        commands = commands if isinstance(commands, list) else list(commands)
        if not commands:
            return
        if max(map(len, commands)) > MAX_COMMAND:
            raise ValueError("command too long for a datagram")
        fragment, address = codec.CMD_FRAGMENT_CREATE, codec.address
        every = all(map(fragment.__eq__, map(_FIRST_BYTE, commands)))
        if every:
            addrs = list(map(_HEAD, commands))          # a fragment command's address: its first 7 bytes
        else:
            addrs = [c[:7] if c[0] == fragment else address(c) for c in commands]
        gens = range(self._gen + 1, self._gen + 1 + len(commands))
        self._gen += len(commands)
        known = len(self.generation)        # it never shrinks: it grows by each address new to it
        if not every and None in addrs:     # a command every copy of which counts (node_create of a new node)
            self.generation.update((a, g) for a, g in zip(addrs, gens) if a is not None)
            fresh = len(addrs) - addrs.count(None)
        else:
            self.generation.update(zip(addrs, gens))    # a later command to an address wins, as it should
            fresh = len(addrs)
        if len(self.generation) - known != fresh:
            self._replaced_at = self._gen
        self.queue.append([addrs, gens, commands, 0])

    @property
    def queued(self) -> int:
        """Commands waiting to be sent (replaced ones among them until they are looked at)."""
        return sum(len(run[2]) - run[3] for run in self.queue)

    def tail_held(self) -> bool:
        """What is queued is a held tail (hold_tail, and less than a datagram of it left)."""
        if not self.hold_tail or len(self.queue) != 1:
            return False
        _, _, cmds, pos = self.queue[0]
        return (len(cmds) - pos) * max(len(cmds[pos]), _SMALLEST) <= MAX_DATAGRAM - 4

    @property
    def lossy(self) -> bool:
        """A gap, NAK or timed-out datagram within the last LOSSY_FOR s: the
        sender keeps to the strict window while it is, the full one after."""
        return time.monotonic() < self.lossy_until

    def _lost(self, now: float) -> None:
        self.lossy_until = now + LOSSY_FOR

    @property
    def idle(self) -> bool:
        """Nothing queued and nothing waiting for an ACK."""
        return not self.queue and not self.unacked

    def _current(self, addr, gen) -> bool:
        return addr is None or self.generation.get(addr) == gen

    def _numbered(self, body: bytes, carried: list, now: float, size: Optional[int] = None) -> bytes:
        """The next datagram (before the XOR) of ``body``, its commands
        ``carried`` (``size`` bytes of them, where the caller knows) kept
        until it is ACKed."""
        if not body:
            # Never an empty datagram (receivers drop those as runts and the id
            # looks lost): repeat the ACK of the last datagram received.
            body = codec.ack((self.in_expected - 1) & 0xFFFFFFFF)
        pid = self.out_id
        self.out_id = (self.out_id + 1) & 0xFFFFFFFF or 1
        if carried:
            if size is None:
                size = sum(map(len, chain.from_iterable(map(_COMMANDS, carried))))
            self.unacked[pid] = _Sent(now, carried, size)
            self.unacked_bytes += size
            self.stats.command_bytes_out += size
        return U32.pack(pid) + body

    def _fill(self, body: bytearray) -> list:
        """Move queued commands into ``body`` while they fit in one datagram and
        the window is not full (the last may overshoot it, as the reference's
        does): the runs carried, [(addresses, generations, commands)].
        Replaced ones are dropped here.

        A datagram's worth of a run is looked at as one batch (its sizes
        summed by accumulate, its cut found by bisect, its generations
        compared by map, or not at all where no address was queued again
        after its commands were) and taken by slicing the run's lists: no Python step
        per command, and no item per command in the queue; the per-command
        loop is only for a batch with a replaced command in it."""
        queue, carried = self.queue, []
        room = MAX_DATAGRAM - 4 - len(body)
        window = WINDOW_BYTES - self.unacked_bytes - len(body)
        generation = self.generation.get
        while queue and window > 0 and room > 0:
            run = queue[0]
            addrs, gens, cmds, pos = run
            # a look of what fits if the rest are as long as the first (a push's are), a few more
            batch = cmds[pos:pos + room // max(len(cmds[pos]), _SMALLEST) + 4]
            sizes = list(accumulate(map(len, batch)))
            # as many as fit in the room, and no more once the window is reached
            k = min(bisect_right(sizes, room), bisect_left(sizes, window) + 1)
            if k == 0 or self.hold_tail and len(queue) == 1 and k == len(batch) == len(cmds) - pos:
                break           # nothing fits, or the held tail: all that is left, and it fits
            a, g = addrs[pos:pos + k], gens[pos:pos + k]
            if pos + k < len(cmds):
                run[3] = pos + k
            else:
                queue.popleft()
            if (g[0] > self._replaced_at or all(map(_same, map(generation, a), g))
                    or None in a and self._all_current(a, g)):
                carried.append((a, g, batch[:k] if k < len(batch) else batch))
                room -= sizes[k - 1]
                window -= sizes[k - 1]
                continue
            # one or more of the batch were replaced: drop those, and look again at the rest
            kept = [i for i in range(k) if self._current(a[i], g[i])]
            if kept:
                queue.appendleft([[a[i] for i in kept], [g[i] for i in kept], [batch[i] for i in kept], 0])
        for _, _, c in carried:
            body += b"".join(c)
        return carried

    def _forget(self, runs: list) -> None:
        """The generations of ACKed commands dropped (those still the newest
        of their address): the table holds what is queued or in flight, not
        every address a session ever sent (a push's 65,000), so a later push
        fills a small table, not a growing one."""
        generation = self.generation
        for a, g, _ in runs:
            if g[0] > self._replaced_at and None not in a:
                list(map(generation.__delitem__, a))      # none replaced since: each is its address's newest
            else:
                for addr, gen in zip(a, g):
                    if addr is not None and generation.get(addr) == gen:
                        del generation[addr]

    def _all_current(self, addrs, gens) -> bool:
        return all(map(self._current, addrs, gens))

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
        """A datagram's commands queued again, first, those not replaced since."""
        self.unacked_bytes -= sent.size
        for a, g, c in reversed(sent.commands):
            if not self._all_current(a, g):
                kept = [i for i in range(len(c)) if self._current(a[i], g[i])]
                if not kept:
                    continue
                a, g, c = [a[i] for i in kept], [g[i] for i in kept], [c[i] for i in kept]
            self.queue.appendleft([a, g, c, 0])

    def _resend_stale(self, now: float) -> None:
        after = min(max(RESEND_AFTER, 6 * self.rtt), 3.0)
        for pid in [p for p, s in self.unacked.items() if now - s.at > after]:
            self.stats.resent += 1
            self._lost(now)
            self._requeue(self.unacked.pop(pid))

    def _count_in(self, pid: int, now: float) -> None:
        """Datagram ``pid`` arrived (newer than any before): NAK the ids it skipped."""
        first = not self.seen_data
        self.seen_data = True
        # each datagram may leap 4,096 ids ahead (transport): the NAKs kept stay below MAX_NAKS, the
        # highest ids skipped going unasked (a gap that large is no loss to mend but a hostile server)
        for missing in range(self.in_expected, min(pid, self.in_expected + max(MAX_NAKS - len(self.naks), 0))):
            # The reference server's first data datagram is id 3, not 2: a
            # NAK for an id never sent is ignored, so ask once, but it is no
            # loss (asked three times, 0.15 s apart, it held every first wait
            # for silence, settled(), 0.3 s: the listing of a re-push's nodes).
            never_sent = first and missing == 2
            if not never_sent:
                self.stats.gaps_in += 1
                self._lost(now)
            self.naks[missing] = (now, 1 if never_sent else 3)
        self.in_expected = pid + 1
        self.naks.pop(pid, None)

    def _settle(self, pid: int, events: list, now: float) -> list:
        """Take the ACKs and NAKs among the ``events`` of datagram ``pid``;
        the other events, and the ACK of ``pid`` queued."""
        out = []
        only_control = True
        for ev in events:
            if isinstance(ev, codec.Ack):
                sent = self.unacked.pop(ev.packet_id, None)
                if sent is not None:
                    self.unacked_bytes -= sent.size
                    self._forget(sent.commands)
                    # the first measure replaces the guess (smoothing from it would
                    # take dozens of ACKs, and every wait for silence is 4 round trips)
                    self.rtt = 0.875 * self.rtt + 0.125 * (now - sent.at) if self.rtt_measured else now - sent.at
                    self.rtt_measured = True
                    if self.rtt_min is None or now - sent.at < self.rtt_min:
                        self.rtt_min = now - sent.at
            elif isinstance(ev, codec.Nak):
                self.stats.naks_in += 1
                self._lost(now)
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
