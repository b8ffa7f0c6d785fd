"""What to send so that a material node holds a compiled material, and the
loop that sends it until the server's echo agrees bit for bit.

Fragment ids are allocated densely from 1 (0xFFFF is "no link", and the
reference server renumbers an id more than 32 past its table): a material
pushed to an empty node gets ids 1..N in the back-end's emission order, the
same bytes ``matc compile`` writes for that node id.  On a node that already
holds fragments, and on each save under ``matc watch``, a fragment identical
to one held keeps that id; a changed one takes the id its graph position had
(one m_fragment_create on it); new ones take the lowest free ids; what is
left over is destroyed.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

from matc.backends.wire import NO_LINK, fragment_create, ordered_fragments
from matc.ir.fragments import Material, Output, is_id, link_fields
from matc.verse.mirror import TABLE_STEP, Expected, MaterialNode
from matc.verse.session import Session
from matc.verse.transport import fail

MAX_ROUNDS = 8           # passes of send, settle and read back before E943
CHUNK = 1024             # commands queued at a time: the lossy check comes between chunks


@dataclass
class Layout:
    """A material placed on a node: its commands by fragment id, and which
    graph fragment has which id (what the next save is matched against)."""
    node_id: int
    slots: dict = field(default_factory=dict)       # frag id -> m_fragment_create bytes
    by_graph: dict = field(default_factory=dict)    # graph id -> frag id
    fragments: dict = field(default_factory=dict)   # frag id -> Fragment


def _content(command: bytes) -> bytes:
    """A command without its fragment id: what two equal fragments share."""
    return command[:5] + command[7:]


def place(material: Material, node_id: int, held: dict, previous: Optional[Layout] = None,
          held_fragments: Optional[dict] = None) -> Layout:
    """Fragment ids for ``material`` on a node that holds ``held`` (frag id ->
    bytes); ``previous``: the layout of the last push, whose graph ids a
    changed fragment keeps.  Without it, ``held_fragments`` (frag id ->
    Fragment, the node's mirror) gives the graph positions: a fragment at the
    place in the held graph where the material has a changed one is changed
    in place, so the fragments above it keep their bytes and their ids."""
    by_content: dict[bytes, list[int]] = {}
    for fid in sorted(held):
        by_content.setdefault(_content(held[fid]), []).append(fid)
    if previous is not None and previous.node_id == node_id:
        prev = previous.by_graph
    else:
        prev = _positions(material, held_fragments) if held_fragments else {}
    reserved = set(held) | set(prev.values())
    claimed: set[int] = set()
    out = Layout(node_id)
    next_free = 1

    for gid, frag in ordered_fragments(material):
        key = _content(fragment_create(node_id, 0, frag, out.by_graph))
        fid = None
        p = prev.get(gid)
        if p is not None and p not in claimed and p in held and _content(held[p]) == key:
            fid = p
        if fid is None:
            fid = next((c for c in by_content.get(key, ()) if c not in claimed), None)
        if fid is None and p is not None and p not in claimed:
            fid = p                                   # changed in place
        if fid is None:
            while next_free in reserved or next_free in claimed:
                next_free += 1
            fid = next_free
        if fid >= NO_LINK:      # pragma: no cover - E209 keeps materials below 65535 fragments
            raise fail("E943", f"material {material.name!r} needs more fragment ids than a node has")
        claimed.add(fid)
        out.by_graph[gid] = fid
        out.slots[fid] = fragment_create(node_id, fid, frag, out.by_graph)
        out.fragments[fid] = frag
    return out


def _positions(material: Material, held: dict) -> dict:
    """Graph id -> the held fragment id at the same place in the held graph:
    outputs paired by label (then in order), then, down from each pair of
    the same type, the fragments their same link fields name."""
    out: dict[int, int] = {}
    used: set[int] = set()
    held_outputs = [fid for fid in sorted(held) if isinstance(held[fid], Output)]
    todo = []
    for gid, frag in material.fragments.items():
        if not isinstance(frag, Output):
            continue
        fid = next((f for f in held_outputs if f not in used and held[f].label == frag.label),
                   next((f for f in held_outputs if f not in used), None))
        if fid is not None:
            out[gid] = fid
            used.add(fid)
            todo.append((gid, fid))
    while todo:
        gid, fid = todo.pop()
        mine, theirs = material.fragments[gid], held[fid]
        if type(mine) is not type(theirs):
            continue
        for name in link_fields(mine):
            g, f = getattr(mine, name), getattr(theirs, name)
            if is_id(g) and is_id(f) and g in material.fragments and f in held \
                    and g not in out and f not in used:
                out[g] = f
                used.add(f)
                todo.append((g, f))
    return out


def differences(layout: Layout, held: dict) -> tuple[list[int], list[int]]:
    """(ids to create, ids to destroy) to make ``held`` into the layout."""
    if not held:                    # a fresh node: everything, and no look-up per fragment
        return sorted(layout.slots), []
    create = sorted([f for f, cmd in layout.slots.items() if held.get(f) != cmd])
    destroy = sorted([f for f in held if f not in layout.slots])
    return create, destroy


@dataclass
class Pushed:
    node_id: int
    fragments: int
    sent: int                 # commands sent (creates and destroys)
    rounds: int               # passes needed until the echo agreed
    seconds: float


def push(session: Session, node: MaterialNode, layout: Layout, *, verify: bool = True,
         limit: Optional[float] = None) -> Pushed:
    """push_all of one node."""
    return push_all(session, [(node, layout)], verify=verify, limit=limit)[0]


def push_all(session: Session, work: list, *, verify: bool = True, limit: Optional[float] = None) -> list[Pushed]:
    """For each (node, layout): send what the node lacks until the server's
    echo holds exactly ``layout.slots``; with ``verify``, prove it with a
    fresh subscription (the server sends all the node holds).  E943 when a
    node does not converge within MAX_ROUNDS rounds or ``limit`` seconds without
    progress.  All nodes go at once, so the round trips are shared."""
    t0 = time.monotonic()
    limit = session.timeout if limit is None else limit
    sent = {id(n): 0 for n, _ in work}
    rounds = 0
    todo = list(work)
    done_at = {}
    for node, layout in work:
        node.expect = Expected(layout.slots, layout.fragments)
    while todo and rounds < MAX_ROUNDS:
        rounds += 1
        for node, layout in todo:
            sent[id(node)] += _send_round(session, node, layout)
        _settle(session, todo, limit)
        if verify:
            # A node sent nothing since a subscription's answer agreed (a re-push of what the
            # server holds) is proven already: the answer was the read-back.
            agreed = [(n, lay) for n, lay in todo if n.slots == lay.slots and not n.fresh]
            if agreed:
                session.read_back([n for n, _ in agreed], lambda: all(n.slots == lay.slots for n, lay in agreed),
                                  limit)
        now = time.monotonic()
        for node, layout in todo:
            if node.slots == layout.slots:
                done_at[id(node)] = (rounds, now - t0)
        todo = [(n, lay) for n, lay in todo if n.slots != lay.slots]
    for node, layout in todo:
        create, destroy = differences(layout, node.slots)
        raise fail("E943", f"node {node.node_id} ({node.name!r}) does not hold what was sent after "
                           f"{rounds} rounds: {len(create)} fragments differ or are missing, "
                           f"{len(destroy)} are extra (ids {_ids(create + destroy)})")
    return [Pushed(n.node_id, len(lay.slots), sent[id(n)], *done_at[id(n)]) for n, lay in work]


def _ids(ids: list[int]) -> str:
    shown = ", ".join(str(i) for i in ids[:8])
    return shown + (", ..." if len(ids) > 8 else "")


def _send_round(session: Session, node: MaterialNode, layout: Layout) -> int:
    """One pass of creates (in id order) and destroys; the number of commands.
    While the path is clean they go CHUNK at a time with a full window; while
    it is lossy, no id goes further past the server's known table than it
    accepts in place (a datagram lost ahead of later ones would otherwise let
    an id land 32 or more past the table: renumbered, or the reference
    server's overflow)."""
    create, destroy = differences(layout, node.slots)
    t = session.transport
    i = 0
    try:
        while i < len(create):
            i = _send_chunk(session, node, layout, create, i)
    finally:
        t.hold_tail = False
    session.send_fragments(node, [(f, None, None) for f in destroy])
    return len(create) + len(destroy)


def _send_chunk(session: Session, node: MaterialNode, layout: Layout, create: list, i: int) -> int:
    """Queue up to CHUNK of ``create`` from ``i`` and send while the queue
    holds CHUNK or more; where the next chunk goes on from.  Between chunks
    of a clean path the last commands short of a datagram wait for the next
    chunk (hold_tail): each chunk's end was a short datagram and an empty
    one (about 190 of a 65,000-fragment push's 1,590)."""
    t = session.transport
    t.hold_tail = False             # a lossy wait below needs every queued id sent
    stop = min(i + CHUNK, len(create))
    if t.lossy:
        session.wait(lambda: not t.lossy or create[i] < _in_place_below(node),
                     "waiting for the server's table to grow", session.timeout)
        if t.lossy:
            below = _in_place_below(node)
            stop = next((k for k in range(i + 1, stop) if create[k] >= below), stop)
    take = create[i:stop]
    session.send_creates(node, take, list(map(layout.slots.__getitem__, take)),
                         list(map(layout.fragments.__getitem__, take)), destroys=False)
    i += len(take)
    t.hold_tail = i < len(create) and not t.lossy
    while t.queued >= CHUNK:        # what the window holds back: wait for ACKs, not a sleep
        session.pump(0.01)
    return i


def _in_place_below(node: MaterialNode) -> int:
    """Ids below this the server stores where they are sent (its table, grown
    32 slots at a time, takes an id up to 31 past its end)."""
    return node.table_size() + TABLE_STEP - 1


def _settle(session: Session, work: list, limit: float) -> None:
    """Pump until every echo matches and the server is quiet, or the server
    has been quiet a while with nothing left to send (what is still missing
    goes in the next round), or no echo of ours has come for ``limit`` s (another
    client's changes are no progress: a node changed again and again held
    the wait for ever)."""
    last = time.monotonic()
    seen = [n.changed_at for n, _ in work]
    while True:
        session.pump(0.01)
        now = time.monotonic()
        changed = [n.changed_at for n, _ in work]
        if changed != seen:
            seen, last = changed, now
        quiet = now - session.transport.last_in
        t = session.transport
        if t.idle and not t.naks and all(n.slots == lay.slots for n, lay in work):
            return                  # every echo agrees and all is ACKed: no silence to wait for
        if session.settled() and quiet > 0.3:
            return
        if now - last > limit:
            return
