"""A Verse session as a material client sees it: the material nodes the
server lists, their names, and for each subscribed node a mirror of its
fragments built from what the server sends (the ids it echoes are the
truth: the reference server renumbers sparse ids).  matc.verse.sync plans
what to send; this module sends it and waits for the server to agree.
"""
from __future__ import annotations

import operator
import time
from typing import Callable, Optional

from matc.backends.wire import NODE_TYPE_MATERIAL
from matc.diagnostics import Diagnostic
from matc.ir.fragments import Fragment
from matc.verse import codec
from matc.verse.handshake import handshake
from matc.verse.mirror import MaterialNode, Mirror
from matc.verse.transport import DEFAULT_PORT, Transport, VerseError, fail

MAX_NODES = 65536          # material nodes tracked at most (a hostile index is not followed further)
QUIET = 0.12               # s without a datagram: what the server had to say has arrived (at most) ...
QUIET_FLOOR = 0.02         # ... and at least: 4 round trips, measured from the ACKs, in between
READ_BACK_QUIET = 1.0      # s of silence after which a read-back that disagrees is taken as complete


class Session(Mirror):
    """Made by :func:`matc.verse.connect`; a context manager that ends with
    connect_terminate however it is left."""

    def __init__(self, transport: Transport, *, timeout: float):
        self.transport = transport
        self.timeout = timeout
        self.nodes: dict[int, MaterialNode] = {}
        self.indexed = False
        self.creating = 0                  # node_creates sent whose nodes are still to come
        self.surplus_destroyed = 0         # nodes a re-sent node_create made twice, destroyed again
        self.terminated: Optional[str] = None
        self.on_fragment: Optional[Callable] = None
        self._hook(transport)

    # ------------------------------------------------------------------ plumbing

    @property
    def diagnostics(self) -> list[Diagnostic]:
        return self.transport.diagnostics

    @property
    def avatar(self) -> int:
        return self.transport.avatar

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self, bye: str = "matc: done", drain: float = 0.5) -> None:
        """connect_terminate, after up to ``drain`` s for what is still queued
        or unacknowledged (a surplus node's destroy, say) to be delivered."""
        t = self.transport
        deadline = time.monotonic() + drain
        try:
            while not t.closed and t.key and not t.idle and time.monotonic() < deadline:
                t.pump(0.01)
        except (VerseError, OSError):
            pass
        t.terminate(bye)

    def pump(self, wait: float = 0.0, wake=None) -> int:
        """Send and receive for up to ``wait`` s (less when descriptor ``wake``
        becomes readable); the number of events that arrived."""
        t = self.transport
        events = t.pump(wait, wake)
        for ev in events:
            self._apply(ev)
        silent = time.monotonic() - t.last_in
        if self.terminated is not None:
            raise fail("E940", f"Verse server {t.peer_text} ended the session: {self.terminated}")
        if silent > max(self.timeout, 3.0) + 1.0:     # the keep-alive gets an ACK every second
            raise fail("E940", f"Verse server {t.peer_text} has not answered for {silent:.1f} s; "
                               "the connection is lost")
        return len(events)

    def _apply(self, ev) -> None:
        if isinstance(ev, codec.FragmentSet):         # most of what arrives, so asked first
            self._fragment(ev)
        elif isinstance(ev, codec.Listed):
            node = self.nodes.get(ev.node_id)
            if node is not None and node.listing:
                node.listed[ev.frag_id] = ev.raw       # a destroy too: read in order when adopted
        elif isinstance(ev, codec.NodeCreated):
            if ev.node_type != NODE_TYPE_MATERIAL or ev.node_id in self.nodes:
                return
            if ev.owner == codec.OWNER_MINE and not self.creating and self.indexed:
                # A re-sent node_create whose first copy had arrived (its ACK was
                # lost): a node nobody asked for, destroyed again.
                self.transport.send(codec.node_destroy(ev.node_id))
                self.surplus_destroyed += 1
            elif len(self.nodes) < MAX_NODES:
                self.nodes[ev.node_id] = MaterialNode(ev.node_id, ev.owner)
        elif isinstance(ev, codec.NodeDestroyed):
            self.nodes.pop(ev.node_id, None)
        elif isinstance(ev, codec.NodeNamed):
            node = self.nodes.get(ev.node_id)
            if node is not None:
                node.name = ev.name
        elif isinstance(ev, codec.Terminated):
            self.terminated = ev.message or "no reason given"

    def wait(self, done: Callable[[], bool], what: str, limit: Optional[float] = None) -> None:
        """Pump until ``done()``; E940 naming ``what`` after ``limit`` s (the timeout)."""
        deadline = time.monotonic() + (self.timeout if limit is None else limit)
        # what has arrived is read before the first look: settled() judges the
        # silence by the last datagram read, and a caller busy for a while
        # (reading a listing's fragments) has left datagrams unread
        self.pump(0)
        while not done():
            if time.monotonic() > deadline:
                raise fail("E940", f"Verse server {self.transport.peer_text}: no answer while {what} "
                                   f"within {self.timeout if limit is None else limit:g} s")
            self.pump(0.02)

    def settled(self) -> bool:
        """Everything sent is acknowledged, no gap is waiting and the server has been quiet."""
        t = self.transport
        return t.idle and not t.naks and time.monotonic() - t.last_in >= self.quiet()

    def quiet(self) -> float:
        """Silence after which what the server had to say has arrived: four
        of the shortest round trips seen (the server has ACKed all we sent, so
        its answers went out with the ACKs or before; the smoothed round trip
        counts the queueing of a push's burst), within QUIET_FLOOR..QUIET s.
        A fixed QUIET cost each of a push's waits 0.12 s on localhost."""
        rtt = self.transport.rtt_min
        return QUIET if rtt is None else min(QUIET, max(QUIET_FLOOR, 4 * rtt))

    # ------------------------------------------------------------------ nodes

    def index(self) -> dict[int, MaterialNode]:
        """Every material node on the server, named.  A node's name comes only
        to a subscriber, after its fragments (vs_node_head.c), so each node is
        subscribed to ("listing"): its fragments are kept unread, and
        :meth:`subscribe` of a listed node reads them instead of asking the
        server for all of them again; :meth:`release` ends the listing of the
        nodes not wanted."""
        if not self.indexed:
            self.transport.send(codec.node_index_subscribe((NODE_TYPE_MATERIAL,)))
            self.indexed = True
            self.wait(self.settled, "listing the material nodes")
        for node in self.nodes.values():
            if node.name is None and not node.subscribed:
                node.subscribed, node.listing, node.listed = True, True, {}
                self.transport.send(codec.node_subscribe(node.node_id))
        deadline = time.monotonic() + self.timeout
        while any(n.name is None for n in self.nodes.values()):
            self.pump(0.01)
            if time.monotonic() > deadline or (self.settled() and time.monotonic() - self.transport.last_in > 0.5):
                break
        for node_id in [i for i, n in self.nodes.items() if n.name is None]:
            # A node that never says its name cannot be found by name: left out.
            peer = self.transport.peer_text
            self.diagnostics.append(codec.bad_data(peer, "the material node sent no name; left out",
                                                   codec.node_place(peer, node_id)))
            self.unsubscribe(self.nodes.pop(node_id))
        return self.nodes

    def release(self, keep) -> None:
        """Unsubscribe the listed nodes not in ``keep`` (their fragments unread)."""
        kept = {id(n) for n in keep}
        for node in self.nodes.values():
            if node.listing and id(node) not in kept:
                self.unsubscribe(node)

    def find(self, name: str) -> Optional[MaterialNode]:
        """The material node called ``name`` (the lowest id when several are)."""
        for node_id in sorted(self.index()):
            if self.nodes[node_id].name == name:
                return self.nodes[node_id]
        return None

    def subscribe(self, node: MaterialNode) -> None:
        """Subscribe to ``node``; one subscribed while listing reads the
        fragments the listing kept (the server sent all it holds then)."""
        if node.listing:
            self._adopt(node)
            return
        node.subscribed, node.listing, node.fresh = True, False, not node.slots
        self.transport.send(codec.node_subscribe(node.node_id))

    def _adopt(self, node: MaterialNode) -> None:
        """The listed fragments of ``node`` read into its mirror (for each id
        the last command that came: a destroy after a create leaves none),
        each with the reader's checks, as though they arrived now."""
        listed, node.listed, node.listing = node.listed, {}, False
        node.fresh = True
        for raw in listed.values():
            events, diags = codec.read_body(b"\0\0\0\0" + raw, source=self.transport.peer_text,
                                            names=self._name_of)
            self.diagnostics.extend(diags)
            for ev in events:
                self._apply(ev)

    def unsubscribe(self, node: MaterialNode) -> None:
        node.subscribed, node.listing, node.listed = False, False, {}
        self.transport.send(codec.node_subscribe(node.node_id, on=False))

    def create(self, names: list[str]) -> list[MaterialNode]:
        """New material nodes called ``names``, subscribed.  The server picks
        the ids and answers each node_create with one owned by us; a node
        created twice (a re-sent node_create whose first copy did arrive) is
        destroyed again."""
        self.index()
        known = set(self.nodes)
        for _ in names:
            self.transport.send(codec.node_create_material())

        def new_mine():
            return sorted(i for i, n in self.nodes.items() if i not in known and n.owner == codec.OWNER_MINE)
        self.creating += len(names)
        try:
            self.wait(lambda: len(new_mine()) >= len(names), "creating material nodes")
        finally:
            self.creating -= len(names)
        got = new_mine()
        made = [self.nodes[i] for i in got[:len(names)]]
        for extra in got[len(names):]:
            self.transport.send(codec.node_destroy(extra))
            del self.nodes[extra]
            self.surplus_destroyed += 1
        for node, name in zip(made, names):
            self.rename(node, name)
            self.subscribe(node)
        return made

    def open_nodes(self, names) -> tuple[dict, list]:
        """The material nodes called ``names`` (found, or created where none
        is), subscribed, with what the server holds in their mirrors; and the
        names of those created."""
        found = {n: self.find(n) for n in dict.fromkeys(names)}
        missing = [n for n, node in found.items() if node is None]
        for node in self.create(missing) if missing else []:
            found[node.name] = node
        for node in found.values():
            if not node.subscribed or node.listing:
                self.subscribe(node)
        self.release(found.values())
        self.wait(self.settled, "reading the nodes")
        return found, missing

    def rename(self, node: MaterialNode, name: str) -> None:
        node.name = name
        self.transport.send(codec.node_name_set(node.node_id, name))

    # ------------------------------------------------------------------ fragments

    def send_fragment(self, node: MaterialNode, frag_id: int, command: Optional[bytes],
                      fragment: Optional[Fragment] = None) -> None:
        """An m_fragment_create (``command``, its bytes, made from ``fragment``)
        or, with None, a destroy."""
        self.send_fragments(node, ((frag_id, command, fragment),))

    def send_fragments(self, node: MaterialNode, items) -> None:
        """send_fragment of each (frag id, command or None, fragment), queued at once."""
        items = items if isinstance(items, list) else list(items)
        commands = [c if c is not None else codec.fragment_destroy(node.node_id, f) for f, c, _ in items]
        self.send_creates(node, [f for f, _, _ in items], commands, [frag for _, _, frag in items],
                          destroys=any(c is None for _, c, _ in items))

    def send_creates(self, node: MaterialNode, fids: list, commands: list, fragments: list,
                     destroys: bool = True) -> None:
        """Queue ``commands`` (m_fragment_create bytes of ``fragments``, or
        destroys where the fragment is None) for ``fids`` of ``node``, in
        whole-list steps where nothing of these ids is in flight (a push);
        ``destroys``: False where the caller knows there is none."""
        if not fids:
            return
        node.fresh = False
        ours = node.ours
        if (not destroys and not any(map(ours.get, fids))
                and (all(map(operator.lt, fids, fids[1:])) or len(set(fids)) == len(fids))):    # no id twice
            # one (command, fragment) each, set in one update
            ours.update(zip(fids, map(list, zip(zip(commands, fragments)))))     # [(command, fragment)] each
        else:
            for frag_id, command, fragment in zip(fids, commands, fragments):
                record = (None if command[7] > 15 else command, fragment)     # type > 15: a destroy
                sent = ours.get(frag_id)
                if sent:
                    sent.append(record)
                else:
                    ours[frag_id] = [record]
        self.transport.send_many(commands)

    def read_back(self, nodes: list, agreed: Callable[[], bool], limit: Optional[float] = None) -> None:
        """Fresh subscriptions: forget the mirrors and let the server send all
        the nodes hold (unsubscribe and subscribe go in one datagram, in order);
        pump until ``agreed()`` and the server is quiet, or it has been quiet
        READ_BACK_QUIET s."""
        for node in nodes:
            self.unsubscribe(node)
            node.slots.clear()
            node.fragments.clear()
            node.ours.clear()
            self.subscribe(node)
        deadline = time.monotonic() + (self.timeout if limit is None else limit)
        while time.monotonic() < deadline:
            self.pump(0.01)
            quiet = time.monotonic() - self.transport.last_in
            # agreeing ends it at once; a disagreement only after a second of
            # silence, so that a dump that pauses (a loaded server) is not cut short
            if self.settled() and (agreed() or quiet > READ_BACK_QUIET):
                return


def foreign_edit(node: MaterialNode, frag_ids: list[int], what: str) -> Diagnostic:
    """W944: another client changed ``frag_ids`` of ``node``; ``what`` matc does about it."""
    from matc.diagnostics import diag
    ids = ", ".join(map(str, frag_ids[:8])) + (", ..." if len(frag_ids) > 8 else "")
    return diag("W944", f"node {node.node_id} ({node.name!r}): another client changed fragment"
                        f"{'s' if len(frag_ids) > 1 else ''} {ids}; {what}")


def no_such_node(server, name: str) -> VerseError:
    return fail("E901", f"Verse server {server[0]}:{server[1]} has no material node called {name!r}")


def connect(host: str, port: int = DEFAULT_PORT, *, user: str, password: str, timeout: float = 5.0) -> Session:
    """A session with the Verse server at ``host:port``, logged in as ``user``.
    Raises matc.verse.VerseError (E940: nobody answered within ``timeout`` s;
    E941: refused)."""
    transport = Transport(host, port, timeout=timeout)
    try:
        handshake(transport, user, password)
    except BaseException:
        transport.sock.close()
        raise
    return Session(transport, timeout=timeout)


__all__ = ["MaterialNode", "Session", "VerseError", "connect"]
