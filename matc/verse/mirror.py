"""The mirror of the material nodes a session subscribes to, built from
what the server sends (the ids it echoes are the truth: the reference
server renumbers sparse ids), and the recognition of the session's own
echoes in it.  matc.verse.session's Session is a Mirror.
"""
from __future__ import annotations

import itertools
import operator
import time
from dataclasses import dataclass, field
from typing import Optional

from matc.ir.fragments import Fragment
from matc.verse import codec

TABLE_STEP = 32            # the reference server grows a node's table 32 slots at a time


@dataclass
class MaterialNode:
    node_id: int
    owner: int
    name: Optional[str] = None
    subscribed: bool = False
    listing: bool = False            # subscribed to learn the name: fragments kept unread in ``listed``
    listed: dict = field(default_factory=dict)        # frag id -> the command's bytes, not yet read (listing)
    fresh: bool = False              # the mirror is a subscription's answer, and nothing was sent since
    slots: dict = field(default_factory=dict)         # frag id -> the command's bytes, as received
    fragments: dict = field(default_factory=dict)     # frag id -> Fragment
    ours: dict = field(default_factory=dict)          # frag id -> [(bytes or None, Fragment)] sent, not yet echoed
    foreign: dict = field(default_factory=dict)       # frag id -> bytes or None: others' latest changes
    expect: object = field(default_factory=dict)      # .get(frag id) -> (bytes, Fragment) of the layout pushed
    changed_at: float = 0.0                          # when an echo of ours last arrived
    high: int = -1                                    # the highest fragment id the server has echoed

    def table_size(self) -> int:
        """What the server's table holds at least (a lower bound from the
        echoes: its table grows 32 slots at a time and never shrinks)."""
        return -(-(self.high + 1) // TABLE_STEP) * TABLE_STEP


@dataclass(frozen=True)
class Expected:
    """A pushed layout's (bytes, Fragment) by fragment id, read from its own
    two tables when asked (an echo that is none of the creates in flight),
    not copied into a third at every push (65,000 pairs for a big one)."""
    slots: dict
    fragments: dict

    def get(self, fid: int):
        raw = self.slots.get(fid)
        return None if raw is None else (raw, self.fragments[fid])


class Mirror:
    """What a session knows of its nodes: ``nodes`` (id -> MaterialNode),
    kept from the server's fragment commands; ``transport`` reads with the
    hooks set here."""

    def _hook(self, transport) -> None:
        transport.known = self._known
        transport.taken = self._take_echoes
        transport.names = self._name_of
        transport.skip = self._skip

    def _name_of(self, node_id: int) -> Optional[str]:
        node = self.nodes.get(node_id)
        return node.name if node is not None else None

    def _skip(self, node_id: int) -> bool:
        node = self.nodes.get(node_id)
        return node is None or not node.subscribed or node.listing

    def _known(self, address: bytes):
        node = self.nodes.get(int.from_bytes(address[1:5], "big"))
        if node is None:
            return ()
        return _candidates(node, int.from_bytes(address[5:7], "big"))

    def _take_echoes(self, data: bytes, at: int) -> Optional[tuple[int, int]]:
        """The m_fragment_creates from ``data[at]`` on that echo what matc sent
        to a subscribed node, stored at once, without an event or a decode (a
        push's echoes are nearly all its traffic): (where the run ends, how
        many).  None: none at ``at``; read it the general way."""
        end, count, head, node, touched = len(data), 0, None, None, []
        inline = self.on_fragment is None
        if inline:
            node, took = _echoed_run(self.nodes, data, at)
            if took:
                node.changed_at = time.monotonic()
                return end, took
        while at + 7 <= end and data[at] == codec.CMD_FRAGMENT_CREATE:
            if head is None or not data.startswith(head, at):
                # another node than the one in hand (head: its command byte and node id)
                node = self.nodes.get(int.from_bytes(data[at + 1:at + 5], "big"))
                if node is None or not node.subscribed or node.listing:
                    break
                head, ours, slots, fragments = data[at:at + 5], node.ours, node.slots, node.fragments
                touched.append(node)
            fid = data[at + 5] << 8 | data[at + 6]
            sent = ours.get(fid)
            if inline and sent and len(sent) == 1:
                raw, frag = sent[0]
                if frag is not None and data.startswith(raw, at):
                    # the one create in flight for it, echoed as sent: what _store does, inline
                    sent.clear()
                    slots[fid] = raw
                    fragments[fid] = frag
                    if fid > node.high:
                        node.high = fid
                    at += len(raw)
                    count += 1
                    continue
            for raw, frag in _candidates(node, fid):
                if data.startswith(raw, at):
                    self._store(node, fid, raw, frag)
                    break
            else:
                break
            at += len(raw)
            count += 1
        now = time.monotonic()
        for node in touched:
            node.changed_at = now
        return (at, count) if count else None

    def _fragment(self, ev: codec.FragmentSet) -> None:
        c = ev
        node = self.nodes.get(c.node_id)
        if node is None or not node.subscribed:
            return
        if c.frag_id == 0xFFFF:
            peer = self.transport.peer_text
            self.diagnostics.append(codec.bad_data(peer, "fragment id 0xFFFF names no slot; ignored",
                                                   codec.fragment_place(peer, c.node_id, c.frag_id, node.name)))
            return
        self._store(node, c.frag_id, ev.raw if c.fragment is not None else None, c.fragment)

    def _store(self, node: MaterialNode, fid: int, raw: Optional[bytes], fragment: Optional[Fragment]) -> None:
        """What the server says fragment ``fid`` of ``node`` now is (``raw``
        None: destroyed); an echo of ours settles what we sent, anything else
        is another client's change."""
        if raw is None:
            node.slots.pop(fid, None)
            node.fragments.pop(fid, None)
        else:
            node.slots[fid] = raw
            node.fragments[fid] = fragment
            if fid > node.high:
                node.high = fid
        sent = node.ours.get(fid)
        for i, (cmd, _) in enumerate(sent or ()):
            if cmd == raw:
                del sent[:i + 1]        # ours, and what we sent before it
                # only our echoes are a push's progress: a server (or client) that keeps changing
                # the node held sync._settle's wait for ever, and the list of changes grew with it
                node.changed_at = time.monotonic()
                break
        else:
            node.foreign[fid] = raw     # one entry an id, however often it changes
        if self.on_fragment is not None:
            self.on_fragment(node, fid, raw)


_FIRST, _SECOND = operator.itemgetter(0), operator.itemgetter(1)


def _echoed_run(nodes: dict, data: bytes, at: int) -> tuple[Optional[MaterialNode], int]:
    """(node, how many) where the rest of ``data`` from ``at`` is exactly the
    echoes of the oldest create in flight of each of consecutive ids of one node (a
    push's echoes nearly always are: the test host keeps the order, the
    reference server's hash-bucket queue did for 97 of 100 here), stored in
    whole-list steps; (None, 0) where it is not, and nothing is stored: the
    caller reads the datagram command by command."""
    end = len(data)
    if at + 7 > end:
        return None, 0
    node = nodes.get(int.from_bytes(data[at + 1:at + 5], "big"))
    if node is None or not node.subscribed or node.listing:
        return None, 0
    ours, fid = node.ours, data[at + 5] << 8 | data[at + 6]
    first = ours.get(fid)
    if not first or len(first) != 1 or first[0][1] is None:
        return None, 0
    size = len(first[0][0])
    count, odd = divmod(end - at, size)             # as many as fit if all are as long as the first
    if odd or count < 2 or fid + count > 0xFFFF:
        return None, 0
    # the last is the echo of the last id's create: else the lists are not worth making (a
    # material of fragments of several types, whose commands differ in length, nearly always)
    last = ours.get(fid + count - 1)
    if not last or last[0][0] is None or not data.startswith(last[0][0], end - size):
        return None, 0
    fids = range(fid, fid + count)
    try:
        # each id's records in flight, the first of each, its bytes: a missing id (KeyError), one
        # with none in flight (IndexError) or a destroy's (TypeError in the join) is not such a run
        sents = list(map(ours.__getitem__, fids))
        pairs = list(map(_FIRST, sents))
        raws = list(map(_FIRST, pairs))
        if data[at:] != b"".join(raws):
            return None, 0
    except (KeyError, IndexError, TypeError):
        return None, 0
    frags = list(map(_SECOND, pairs))
    if any(map(operator.is_, frags, itertools.repeat(None))):
        return None, 0
    # what _store does for an echo of the oldest create in flight (del sent[:1]), for all of them
    list(map(operator.delitem, sents, itertools.repeat(0)))
    node.slots.update(zip(fids, raws))
    node.fragments.update(zip(fids, frags))
    node.high = max(node.high, fids[-1])
    return node, count


def _candidates(node: MaterialNode, fid: int):
    """The (bytes, Fragment) an echo of fragment ``fid`` may be: the creates
    matc sent and has not seen echoed, and the layout pushed."""
    sent = node.ours.get(fid)
    expected = node.expect.get(fid)
    if not sent:
        return (expected,) if expected is not None else ()
    if len(sent) == 1 and sent[0][1] is not None and (expected is None or expected[0] == sent[0][0]):
        return sent                 # one create in flight: a push's common case
    got = [x for x in sent if x[1] is not None]       # creates (a destroy has no fragment)
    if expected is not None:
        got.append(expected)
    return got
