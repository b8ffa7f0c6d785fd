"""matc's Verse client (matc.verse) and matc push / watch / pull, against the
test-side host (tests/verse) and its lossy proxy; UDP on 127.0.0.1 only."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_support import ROOT, matc
from matc.backends.wire import material_commands
from matc.commands.verse_common import ServerAddress, compile_materials
from matc.verse import codec, crypto, packets, sync
from matc.verse.session import MaterialNode

STDLIB = sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))
CREDS = {"MATC_VERSE_USER": "tester", "MATC_VERSE_PASSWORD": "s3cret-pw", "MATC_VERSE_CONFIG": "/nonexistent"}
ONE = "material m {\n    c = rgb(%s, 0.2, 0.3)\n    output color(front: c * light())\n}\n"


def _material(text: str, tmp_path: Path, name="m.mat"):
    f = tmp_path / name
    f.write_text(text)
    program, _ = compile_materials([str(f)])
    return program.materials[0]


# --------------------------------------------------------------------------- pieces


def test_rsa_round_trip_and_xor_stream_are_their_own_inverse():
    k = crypto.KeyPair()
    block = bytes([0x41]) + os.urandom(62) + b"\0"
    assert k.decrypt(crypto.modexp(block, k.e, k.n)) == block
    key = bytes(range(64))
    dgram = (70).to_bytes(4, "big") + b"\x07\x00\x00\x00\x02"
    enc = crypto.xor_body(dgram, key)
    assert enc[:4] == dgram[:4] and enc != dgram
    # byte j >= 4 is XORed with K[(j + K[id mod 64]) mod 64]
    assert enc[4] == dgram[4] ^ key[(4 + key[70 % 64]) % 64]
    assert crypto.xor_body(enc, key) == dgram


def test_the_xor_stream_of_every_length_is_the_byte_rule():
    key = os.urandom(64)
    for pid in (2, 70, 127):
        for n in (1, 2, 63, 64, 65, 700, 1495, 1496, 1497, 3000):
            body = os.urandom(n)
            enc = crypto.xor_body(pid.to_bytes(4, "big") + body, key)
            off = key[pid % 64]
            assert enc[4:] == bytes(b ^ key[(j + 4 + off) % 64] for j, b in enumerate(body))


@pytest.mark.parametrize("body", [
    b"\x44\x00\x00\x00\x01\x00",                     # cut inside m_fragment_create
    b"\x63rest",                                     # unknown command id
    b"\x13\x00\x00\x00\x01" + b"n" * 600,            # node_name_set without terminator in the datagram
    b"\x0a\x00\x00",                                 # node_create cut short
])
def test_hostile_bodies_are_w942_never_an_exception(body):
    events, diags = codec.read_body(b"\0\0\0\x05" + body)
    assert [d.code for d in diags] == ["W942"]
    assert "dropped" in diags[0].message


def test_server_address_parsing():
    conv = ServerAddress().convert
    assert conv("example.org", None, None) == ("example.org", 4950)
    assert conv("127.0.0.1:4951", None, None) == ("127.0.0.1", 4951)
    assert conv("[::1]:7", None, None) == ("::1", 7)
    import click
    for bad in ("host:0", "host:x", ":5"):
        with pytest.raises(click.BadParameter):
            conv(bad, None, None)


def test_layout_of_a_fresh_node_is_the_compile_back_ends_bytes(tmp_path):
    m = _material(ONE % "0.1", tmp_path)
    lay = sync.place(m, 7, {})
    assert sorted(lay.slots) == list(range(1, len(m.fragments) + 1))
    assert [lay.slots[k] for k in sorted(lay.slots)] == [c.data for c in material_commands(m, 7)]


def test_one_constant_edit_is_one_create_on_its_id(tmp_path):
    a = sync.place(_material(ONE % "0.1", tmp_path), 3, {})
    b = sync.place(_material(ONE % "0.5", tmp_path), 3, a.slots, a)
    create, destroy = sync.differences(b, a.slots)
    assert len(create) == 1 and destroy == []
    assert set(b.slots) == set(a.slots)


def test_removed_fragments_are_destroyed_and_new_ones_take_free_ids(tmp_path):
    two = "material m {\n    c = rgb(0.1, 0.2, 0.3) * noise(mapping: view())\n    output color(front: c * light())\n}\n"
    a = sync.place(_material(two, tmp_path), 3, {})
    b = sync.place(_material(ONE % "0.1", tmp_path), 3, a.slots, a)
    create, destroy = sync.differences(b, a.slots)
    assert destroy and all(f in a.slots for f in destroy)
    c = sync.place(_material(two, tmp_path), 3, b.slots, b)
    new = set(c.slots) - set(b.slots)
    assert new and max(c.slots) <= len(c.slots) + len(destroy)      # dense: holes are reused


def test_foreign_echo_is_told_from_our_own(tmp_path):
    from matc.verse.session import Session
    s = Session.__new__(Session)
    s.nodes, s.on_fragment = {}, None
    node = s.nodes[1] = MaterialNode(1, 1, "m", subscribed=True)
    ours = b"\x44\x00\x00\x00\x01\x00\x02\x05"          # a view fragment
    from matc.ir.fragments import View
    node.ours[2] = [(ours, View())]
    for raw in (ours, b"\x44\x00\x00\x00\x01\x00\x03\x05"):
        got = codec.read_body(b"\0\0\0\x09" + raw)[0][0]
        s._fragment(got)
    assert node.foreign == {3: b"\x44\x00\x00\x00\x01\x00\x03\x05"}
    assert set(node.slots) == {2, 3}
    # another client changing one id again and again: one entry, the latest; and no progress of ours
    echoed = node.changed_at
    for k in range(50):             # destroyed and made a view again, by turns
        s._fragment(codec.read_body(b"\0\0\0\x09" + b"\x44\x00\x00\x00\x01\x00\x03" + bytes((5 if k % 2 else 0xFF,)))[0][0])
    assert node.foreign == {3: b"\x44\x00\x00\x00\x01\x00\x03\x05"}
    assert node.changed_at == echoed > 0


def test_a_first_data_datagram_of_id_3_is_no_loss_but_a_later_gap_is():
    from matc.verse.transport import Transport
    t = Transport("127.0.0.1", 9, timeout=1)
    try:
        t.key = bytes(64)
        t._receive((3).to_bytes(4, "big") + codec.node_subscribe(5))     # the reference server starts at 3
        assert not t.lossy and 2 in t.naks                               # asked for, harmlessly
        t._control_into(bytearray(), time.monotonic())
        assert 2 not in t.naks          # once: asked again, it held up the first wait for silence 0.3 s
        t._receive((5).to_bytes(4, "big") + codec.node_subscribe(5))
        assert t.lossy and 4 in t.naks and t.stats.gaps_in == 1
        t.lossy_until -= packets.LOSSY_FOR          # a second on without another loss
        assert not t.lossy                          # the full window is back (it stayed strict for good)
    finally:
        t.sock.close()


def test_ids_that_leap_ahead_again_and_again_keep_at_most_max_naks_gaps_asked_for():
    from matc.verse.transport import Transport
    t = Transport("127.0.0.1", 9, timeout=1)
    try:
        t.key = bytes(64)
        pid = 2
        for _ in range(20):                 # a hostile server: each datagram 4,000 ids past the last
            pid += 4000
            t._receive(pid.to_bytes(4, "big") + codec.node_subscribe(5))
        assert t.in_expected == pid + 1 and 0 < len(t.naks) <= packets.MAX_NAKS
    finally:
        t.sock.close()


def _offline_session():
    """A Session over a Transport that sends nowhere: (session, transport, datagrams it sent)."""
    from matc.verse.session import Session
    from matc.verse.transport import Transport
    t = Transport("127.0.0.1", 9, timeout=1)
    t.key = bytes(range(1, 65))
    sent = []
    t.send_raw = sent.append
    return Session(t, timeout=1), t, sent


def test_a_push_packs_its_commands_to_the_datagram_size_and_its_echoes_are_taken_in_place(tmp_path):
    m = sync.place(_big(300), 1, {})
    s, t, sent = _offline_session()
    try:
        node = s.nodes[1] = MaterialNode(1, 1, "big", subscribed=True)
        s.send_fragments(node, [(f, m.slots[f], m.fragments[f]) for f in sorted(m.slots)])
        t.flush()
        bodies = [d for d in sent if len(d) > 100]
        assert sum(len(d) - 4 for d in bodies) >= sum(map(len, m.slots.values()))
        assert all(len(d) > packets.MAX_DATAGRAM - 40 for d in bodies[:-1])   # full datagrams, not one per command
        # the server's echo of them, one datagram: stored without an event per fragment
        echo = b"".join(m.slots[f] for f in sorted(m.slots)[:40])
        events = t._receive(crypto.xor_body((2).to_bytes(4, "big") + echo, t.key))
        assert events == [codec.Taken(40)]
        assert {f: node.slots[f] for f in sorted(m.slots)[:40]} == {f: m.slots[f] for f in sorted(m.slots)[:40]}
        assert not node.foreign and all(not node.ours[f] for f in sorted(m.slots)[:40])
        assert t.acks[-1][1:] == [packets.ACK_REPEATS, False]      # acknowledged as carrying commands, at once
    finally:
        t.sock.close()


def test_a_datagram_that_is_not_exactly_our_echoes_is_read_command_by_command():
    """The whole-datagram step (mirror._echoed_run) takes a datagram only when all
    of it is the echoes of consecutive creates in flight; a cut-short one, or one
    with another client's version of a fragment in it, is read one command at a
    time: ours taken, theirs applied as theirs, the cut reported."""
    m = sync.place(_big(60), 1, {})
    ids = sorted(m.slots)[:10]
    theirs = m.slots[ids[5]][:-1] + b"\x01"                  # another client's blue for id 6
    for body, taken, foreign in ((b"".join(m.slots[f] for f in ids)[:-3], 9, {}),
                                 (b"".join(theirs if f == ids[5] else m.slots[f] for f in ids), 5,
                                  {ids[5]: theirs})):
        s, t, _ = _offline_session()
        try:
            node = s.nodes[1] = MaterialNode(1, 1, "big", subscribed=True)
            s.send_creates(node, ids, [m.slots[f] for f in ids], [m.fragments[f] for f in ids], destroys=False)
            events = t._receive(crypto.xor_body((2).to_bytes(4, "big") + body, t.key))
            for ev in events:
                s._apply(ev)
            assert codec.Taken(taken) in events
            assert node.foreign == foreign
            assert [f for f in ids if not node.ours[f]] == [f for f in ids if node.slots.get(f) == m.slots[f]]
            if foreign:
                # ours after theirs went the general way too, and each id holds what the datagram said
                assert all(node.slots[f] == m.slots[f] for f in ids if f != ids[5]) and node.slots[ids[5]] == theirs
            else:
                assert sorted(node.slots) == ids[:9] and node.ours[ids[9]]     # the cut one still in flight
                assert [d.code for d in t.diagnostics] == ["W942"]
        finally:
            t.sock.close()


def test_a_newer_command_to_an_address_replaces_the_queued_one_and_the_one_to_resend():
    def view(fid):
        return b"\x44\x00\x00\x00\x01" + fid.to_bytes(2, "big") + b"\x05"
    s, t, sent = _offline_session()
    try:
        t.send_many([view(1), view(2), view(3)])
        t.send(codec.fragment_destroy(1, 2))            # replaces view(2), still queued
        t.flush()
        assert t.queued == 0
        body = crypto.xor_body(sent[0], t.key)[4:]
        assert body == view(1) + view(3) + codec.fragment_destroy(1, 2)
        pid = int.from_bytes(sent[0][:4], "big")
        t.send(codec.fragment_destroy(1, 3))            # replaces view(3), in flight
        assert t.queued == 1
        t._requeue(t.unacked.pop(pid))                  # as a NAK of it does
        del sent[:]
        t.flush()
        body = crypto.xor_body(sent[0], t.key)[4:]
        assert body == view(1) + codec.fragment_destroy(1, 2) + codec.fragment_destroy(1, 3)
        assert t.idle is False and t.queued == 0 and len(t.unacked) == 1
    finally:
        t.sock.close()


def test_a_run_queued_after_the_last_replacement_goes_unlooked_and_a_repeat_within_one_run_is_dropped():
    def view(fid, kind=5):
        return b"\x44\x00\x00\x00\x01" + fid.to_bytes(2, "big") + bytes((kind,))
    s, t, sent = _offline_session()
    try:
        t.send_many([view(1), view(2), view(1, 6)])     # view(1) twice in one run: the later wins
        t.flush()
        assert crypto.xor_body(sent[0], t.key)[4:] == view(2) + view(1, 6)
        replaced_at = t._replaced_at
        assert replaced_at == 3
        t.send_many([view(3), view(4)])                 # new addresses: no replacement is recorded
        assert t._replaced_at == replaced_at
        t.send(view(3, 7))                              # replaces view(3), queued before it
        del sent[:]
        t.flush()
        assert crypto.xor_body(sent[0], t.key)[4:] == view(4) + view(3, 7)
    finally:
        t.sock.close()


def test_an_acked_command_leaves_the_generation_table_and_one_still_queued_keeps_its_place():
    def view(fid, kind=5):
        return b"\x44\x00\x00\x00\x01" + fid.to_bytes(2, "big") + bytes((kind,))
    s, t, sent = _offline_session()
    try:
        t.send_many([view(1), view(2)])
        t.flush()
        t.send(view(2, 6))                  # queued again while view(2) is in flight
        pid = int.from_bytes(sent[0][:4], "big")
        t._receive(crypto.xor_body((2).to_bytes(4, "big") + codec.ack(pid), t.key))
        assert set(t.generation) == {view(2)[:7]}       # view(1) is done; the newer view(2) is queued
        del sent[:]
        t.flush()
        assert crypto.xor_body(sent[0], t.key)[4:].endswith(view(2, 6))
    finally:
        t.sock.close()


def test_a_held_tail_waits_for_the_next_chunk_and_goes_with_it():
    def color(fid):
        return b"\x44\x00\x00\x00\x01" + fid.to_bytes(2, "big") + b"\x00" + bytes(24)     # 32 bytes
    s, t, sent = _offline_session()
    try:
        t.hold_tail = True                      # a push between its chunks
        t.send_many([color(f) for f in range(50)])
        t.flush()
        assert len(sent) == 1 and len(sent[0]) == 4 + 46 * 32      # one full datagram; 4 held, no empty one
        assert t.tail_held() and t.queued == 4
        t.send_many([color(f) for f in range(50, 100)])
        t.hold_tail = False                     # the last chunk
        t.flush()
        bodies = [crypto.xor_body(d, t.key)[4:] for d in sent]
        assert [len(b) // 32 for b in bodies[:3]] == [46, 46, 8]
        assert b"".join(bodies[:3]) == b"".join(color(f) for f in range(100))
    finally:
        t.sock.close()


def test_the_waits_for_silence_follow_the_shortest_round_trip_from_the_first_ack():
    from matc.verse import session as S
    s, t, sent = _offline_session()
    try:
        assert s.quiet() == S.QUIET                       # nothing measured yet: the cautious wait
        t.send(codec.node_subscribe(5))
        t.flush()
        pid = int.from_bytes(sent[0][:4], "big")
        t._receive(crypto.xor_body((2).to_bytes(4, "big") + codec.ack(pid), t.key))
        assert t.rtt_min is not None and t.rtt == t.rtt_min    # the first ACK replaces the 50 ms guess
        assert s.quiet() == max(S.QUIET_FLOOR, 4 * t.rtt_min) < S.QUIET     # was a fixed 0.12 s per wait
    finally:
        t.sock.close()


def test_an_edit_by_another_client_ahead_of_our_echo_in_one_datagram_is_applied_first():
    from matc.ir.fragments import View
    s, t, _ = _offline_session()
    try:
        node = s.nodes[1] = MaterialNode(1, 1, "m", subscribed=True)
        ours, theirs = b"\x44\x00\x00\x00\x01\x00\x02\x05", b"\x44\x00\x00\x00\x01\x00\x02\x0f" + b"x\0\xff\xff\xff\xff"
        s.send_fragment(node, 2, ours, View())
        for pid, body, last in ((2, theirs + ours, ours), (3, ours + theirs, theirs)):
            for ev in t._receive(crypto.xor_body(pid.to_bytes(4, "big") + body, t.key)):
                s._apply(ev)
            assert node.slots[2] == last          # in the datagram's order, whichever comes first
            s.send_fragment(node, 2, ours, View())
    finally:
        t.sock.close()


def _big(n: int):
    from matc.ir import fragments as ir
    frags = {i: ir.Color(red=i / n, green=0.5, blue=0.25) for i in range(n - 1)}
    frags[n - 1] = ir.Output(label="color", front=0, back=None)
    return ir.Material("big", frags)


def test_server_data_diagnostics_point_at_the_node_and_fragment():
    def names(node_id):
        return {1: "my mat"}.get(node_id)
    label = b"\x44\x00\x00\x00\x01\x00\x03\x0f" + b"A" * 40          # output label never ends
    cut = b"\x44\x00\x00\x00\x07\x00\x02\x00\x01"                     # node 7 (no name yet), colour cut short
    _, diags = codec.read_body(b"\0\0\0\x05" + label, source="127.0.0.1:4950", names=names)
    _, more = codec.read_body(b"\0\0\0\x05" + cut, source="127.0.0.1:4950", names=names)
    _, none = codec.read_body(b"\0\0\0\x05" + b"\x63rest", source="127.0.0.1:4950", names=names)
    read = [d for d in diags if d.code != "W942"]     # (the label's rest then reads as unknown commands)
    assert read and {str(d.span) for d in read} == {"verse://127.0.0.1:4950/node/my%20mat/fragment/3:1:9"}
    assert all("byte 8" in d.message for d in read)   # byte 8 of the command, its label; not of the datagram
    assert [str(d.span) for d in more] == ["verse://127.0.0.1:4950/node-id/7/fragment/2:1:1"]
    assert none[0].span is None and none[0].message.startswith("verse://127.0.0.1:4950: ")


# --------------------------------------------------------------------------- against the host


def test_push_creates_the_node_and_reads_it_back(verse_host, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    r = matc("push", f, "--server", verse_host.server, "-f", "json", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    (one,) = rep["materials"]
    assert one["node"] == "m" and one["created"] and one["read_back"] == "identical"
    m = _material(ONE % "0.1", tmp_path)
    assert verse_host.fragment_commands("m") == [c.data for c in material_commands(m, one["node_id"])]
    assert "s3cret" not in r.stdout + r.stderr
    assert verse_host.stats["runts"] == 0           # no body-less datagram (a receiver drops those)
    # a second push finds the node by name and sends nothing
    r2 = matc("push", f, "--server", verse_host.server, "-f", "json", env=CREDS, text=True)
    assert r2.returncode == 0, r2.stderr
    again = json.loads(r2.stdout)["materials"][0]
    assert again["node_id"] == one["node_id"] and not again["created"] and again["commands"] == 0


def test_a_re_push_reads_each_node_once_and_mends_what_another_client_changed(verse_host, tmp_path):
    # The listing's subscription (which learns the name) holds the node's fragments already:
    # no second subscription to read the node, and none to read it back when nothing was sent.
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    assert matc("push", f, "--server", verse_host.server, env=CREDS).returncode == 0
    subscribed = verse_host.received["node_subscribe"]
    r = matc("push", f, "--server", verse_host.server, "-f", "json", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["materials"][0]["commands"] == 0
    assert verse_host.received["node_subscribe"] - subscribed == 1
    # another client's edit is in what the listing kept: the re-push sends it back and reads back
    fid = next(i for i, (t, _) in verse_host.material_nodes()["m"].items() if t == 0)
    verse_host.edit_fields("m", fid, red=0.9)
    subscribed = verse_host.received["node_subscribe"]
    r = matc("push", f, "--server", verse_host.server, "-f", "json", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["materials"][0]["commands"] >= 1
    assert [v["red"] for t, v in verse_host.material_nodes()["m"].values() if t == 0] == [0.1]
    assert verse_host.received["node_subscribe"] - subscribed == 2      # the listing, and the read-back


def test_a_re_push_of_an_edited_material_changes_the_fragment_in_place(verse_host, tmp_path):
    # Found by hand against the reference server: a re-push of a material with one constant
    # changed gave the colour a new id, so everything above it changed too (a 10,000-fragment
    # chain: 6,670 commands); the held graph's positions keep them where they were: one command.
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    assert matc("push", f, "--server", verse_host.server, env=CREDS).returncode == 0
    f.write_text(ONE % "0.7")
    received = sum(verse_host.received[k] for k in ("m_fragment_create", "m_fragment_destroy"))
    r = matc("push", f, "--server", verse_host.server, "-f", "json", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["materials"][0]["commands"] == 1
    assert sum(verse_host.received[k] for k in ("m_fragment_create", "m_fragment_destroy")) - received == 1
    m = _material(ONE % "0.7", tmp_path, "n.mat")
    assert verse_host.fragment_commands("m") == [c.data for c in material_commands(m, verse_host.node_id("m"))]


def test_place_on_a_held_node_keeps_the_graph_positions_of_changed_fragments(tmp_path):
    from matc.ir.fragments import Material
    from matc.ir.graph import same_graph
    from matc.readers.wire import read_fragment_command

    def chain(first):
        terms = [f"rgb({first}, 0.1, 0.5) * light()"] + [f"rgb(0.0{i}, 0.{i}, 0.5) * light()" for i in range(2, 9)]
        return "material m {\n    output color(front: " + " + ".join(terms) + ")\n}\n"

    def mirror(slots):
        return {fid: read_fragment_command(cmd, 0).fragment for fid, cmd in slots.items()}

    old, new = _material(chain("0.01"), tmp_path), _material(chain("0.07"), tmp_path, "n.mat")
    held = sync.place(old, 3, {}).slots
    assert sync.differences(sync.place(new, 3, held, held_fragments=mirror(held)), held) == ([1], [])
    # without the held graph, the changed colour moves, and everything above it with it
    create, destroy = sync.differences(sync.place(new, 3, held), held)
    assert len(create) > 1 and destroy
    # a held graph of another shape: the ids chosen still make exactly the material
    held = sync.place(_material(ONE % "0.5", tmp_path, "o.mat"), 3, {}).slots
    lay = sync.place(new, 3, held, held_fragments=mirror(held))
    assert same_graph(Material("m", mirror(lay.slots)), new)


@pytest.mark.slow
def test_push_of_the_stdlib_through_a_lossy_proxy_converges(verse_host, lossy_proxy):
    r = matc("push", *STDLIB, "--server", lossy_proxy.server, "-f", "json", "--timeout", "10", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    program, _ = compile_materials([str(p) for p in STDLIB])
    for m, got in zip(program.materials, rep["materials"]):
        assert verse_host.fragment_commands(m.name) == [c.data for c in material_commands(m, got["node_id"])]
    assert sum(lossy_proxy.stats[k] for k in ("up_dropped", "down_dropped")) > 0
    # ids stay within the server's table even out of order: none moved, none where the reference crashes
    assert verse_host.stats["renumbered"] == 0 and verse_host.stats["reference_overflow"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [4, 5])
def test_a_node_create_sent_twice_leaves_no_surplus_node(verse_host, seed):
    """A lost ACK makes the datagram with the node_creates go again; the nodes
    its first copy made are destroyed again, not left on the server."""
    from verse.proxy import LossyProxy
    with LossyProxy(verse_host.address, seed=seed) as proxy:
        r = matc("push", *STDLIB, "--server", proxy.server, "-f", "json", "--timeout", "10", env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    assert verse_host.wait_until(
        lambda h: sorted(n[2] for n in h.nodes() if n[1] == "material") == sorted(p.stem for p in STDLIB if p.stem != "common"),
        timeout=5), verse_host.nodes()


class _DropFirstAccept:
    """A relay that loses the server's first connect_accept (id 1, cmd 1): the
    reference server sends it once, so the session it made must be given up."""

    def __init__(self, upstream):
        import threading
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.upstream, self.ups, self.dropped, self.stop = upstream, {}, 0, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        import select as sel
        while not self.stop:
            socks = [self.sock, *self.ups.values()]
            for r in sel.select(socks, [], [], 0.05)[0]:
                data, addr = r.recvfrom(2048)
                if r is self.sock:
                    if addr not in self.ups:
                        self.ups[addr] = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    self.ups[addr].sendto(data, self.upstream)
                else:
                    client = next(a for a, u in self.ups.items() if u is r)
                    if data[:5] == b"\0\0\0\x01\x01" and not self.dropped:
                        self.dropped += 1
                        continue
                    self.sock.sendto(data, client)


def test_a_lost_accept_is_survived_by_contacting_again_from_a_new_port(verse_host, tmp_path):
    relay = _DropFirstAccept(verse_host.address)
    try:
        f = tmp_path / "m.mat"
        f.write_text(ONE % "0.1")
        port = relay.sock.getsockname()[1]
        r = matc("push", f, "--server", f"127.0.0.1:{port}", "--timeout", "8", env=CREDS, text=True)
    finally:
        relay.stop = True
        relay.thread.join()
    assert relay.dropped == 1
    assert r.returncode == 0, r.stderr


def test_no_server_is_e940_within_the_timeout(tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    mute = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # bound, never answers
    mute.bind(("127.0.0.1", 0))
    try:
        t = time.monotonic()
        r = matc("push", f, "--server", f"127.0.0.1:{mute.getsockname()[1]}", "--timeout", "0.8", env=CREDS, text=True)
        assert time.monotonic() - t < 5
    finally:
        mute.close()
    assert r.returncode == 2
    assert "[E940]" in r.stderr and "within 0.8 s" in r.stderr and "internal" not in r.stderr


@pytest.mark.slow
def test_a_closed_port_is_e940_at_once(tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()                                   # nothing listens there now: ICMP port unreachable
    t = time.monotonic()
    r = matc("push", f, "--server", f"127.0.0.1:{port}", "--timeout", "3", env=CREDS, text=True)
    assert r.returncode == 2 and "[E940]" in r.stderr
    assert "nothing is listening" in r.stderr or "no Verse server answered" in r.stderr
    assert time.monotonic() - t < 10


@pytest.mark.slow
def test_wrong_password_is_e941(verse_host_factory, tmp_path):
    host = verse_host_factory(accounts={"tester": "right"})
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    r = matc("push", f, "--server", host.server, "--timeout", "2", env=CREDS, text=True)
    assert r.returncode == 2
    assert "[E941]" in r.stderr and "tester" in r.stderr and "s3cret" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("mode, code, words", [
    ("silent", "E940", "no Verse server answered"),
    ("refuse", "E941", "refused the login"),
    ("version", "E941", "speaks protocol release 5"),
    ("huge_ids", "E943", "does not hold what was sent"),        # the read-back never agrees
])
def test_a_server_that_will_not_do_is_exit_2_with_its_reason(verse_host, mode, code, words, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    verse_host.mode = mode
    r = matc("push", f, "--server", verse_host.server, "--timeout", "1", env=CREDS, text=True)
    assert r.returncode == 2
    assert f"[{code}]" in r.stderr and words in r.stderr and "internal" not in r.stderr
    if mode == "huge_ids":
        assert "[W942]" in r.stderr       # what could not be read is said, also when the push fails


def test_a_config_file_others_can_read_is_refused(verse_host, tmp_path):
    conf = tmp_path / "verse.toml"
    conf.write_text('user = "u"\npassword = "hunter2"\n')
    conf.chmod(0o644)
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    r = matc("push", f, "--server", verse_host.server, env={"MATC_VERSE_CONFIG": str(conf)}, text=True)
    assert r.returncode == 2 and "[E945]" in r.stderr and "chmod 600" in r.stderr
    assert "hunter2" not in r.stderr
    conf.chmod(0o600)
    os.environ.pop("MATC_VERSE_USER", None)
    r = matc("push", f, "--server", verse_host.server, env={"MATC_VERSE_CONFIG": str(conf)}, text=True)
    assert r.returncode == 0, r.stderr
    assert ("connect", "u") in verse_host.events


def _within(call, seconds: float = 60):
    """What ``call()`` returned or raised, asserting that it came back within ``seconds`` (not a hang)."""
    import threading
    got: list = []

    def run():
        try:
            got.append(call())
        except BaseException as e:      # noqa: BLE001 - handed back to the test
            got.append(e)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"still waiting after {seconds} s"
    return got[0]


@pytest.mark.skipif(os.name != "posix", reason="FIFOs and POSIX modes")
@pytest.mark.parametrize("kind, says", [("fifo", "a FIFO (named pipe), not a regular file"),
                                        ("zero", "a character device, not a regular file"),
                                        ("huge", "larger than 16 MiB, the most matc reads"),
                                        ("directory", "a directory, not a regular file")])
def test_a_credentials_file_that_is_no_file_is_refused_not_waited_on(tmp_path, monkeypatch, kind, says):
    """A private FIFO with no writer, a scratch copy of /dev/zero, a 10 GB sparse file or a directory
    at the config's path: E945 at once, through the one bounded reader, never a wait or the file read
    into memory."""
    from robust_support import make_device, make_fifo, make_sparse
    from matc.verse.credentials import credentials
    from matc.verse.transport import VerseError
    conf = tmp_path / "verse.toml"
    made = {"fifo": lambda: make_fifo(conf), "zero": lambda: make_device(conf, "zero"),
            "huge": lambda: make_sparse(conf, 10 << 30), "directory": lambda: conf.mkdir() or conf}[kind]()
    if made is None:
        pytest.skip(f"cannot make a {kind} here")
    conf.chmod(0o700 if kind == "directory" else 0o600)     # private: past the mode check, to the reader
    monkeypatch.setenv("MATC_VERSE_CONFIG", str(conf))
    monkeypatch.delenv("MATC_VERSE_USER", raising=False)
    monkeypatch.delenv("MATC_VERSE_PASSWORD", raising=False)
    got = _within(lambda: credentials("localhost:4950"))
    assert isinstance(got, VerseError), got
    (d,) = got.diagnostics
    assert d.code == "E945" and str(conf) in d.message and says in d.message, d.message


@pytest.mark.parametrize("mode", ["malformed", "huge_ids", "unrepresentable"])
def test_hostile_server_data_is_a_diagnostic(verse_host, mode, tmp_path):
    verse_host.create_material("evil")
    verse_host.mode = mode
    r = matc("pull", "--server", verse_host.server, "--node", "evil", "-o", tmp_path / "out", "--timeout", "2",
             env=CREDS, text=True)
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr
    assert r.returncode in (0, 1, 2)
    assert "[W942]" in r.stderr or "[E2" in r.stderr, r.stderr
    # each once: the node is read once (its listing's subscription), not listed and then pulled
    found = [line for line in r.stderr.splitlines() if "[W942]" in line or "[E" in line]
    assert len(found) == len(set(found)), r.stderr
    # a place a person can use: the node and fragment, never HOST:PORT:1:COL of a datagram
    assert f"verse://{verse_host.server}/node/evil/fragment/" in r.stderr, r.stderr
    assert f"\n{verse_host.server}:1:" not in "\n" + r.stderr, r.stderr


def test_pull_writes_source_that_compiles_back_to_the_same_bytes(verse_host, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.25")
    assert matc("push", f, "--server", verse_host.server, env=CREDS).returncode == 0
    out = tmp_path / "pulled"
    r = matc("pull", "--server", verse_host.server, "--all", "-o", out, env=CREDS, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["m.mat"]
    a = _material(ONE % "0.25", tmp_path)
    b = compile_materials([str(out / "m.mat")])[0].materials[0]
    assert [c.data for c in material_commands(a, 1)] == [c.data for c in material_commands(b, 1)]


def test_a_file_with_errors_is_exit_1_and_nothing_is_sent(verse_host, tmp_path):
    f = tmp_path / "bad.mat"
    f.write_text("material m {\n    c = rgb(0.1,\n}\n")
    r = matc("push", f, "--server", verse_host.server, env=CREDS, text=True)
    assert r.returncode == 1 and "[E1" in r.stderr
    assert verse_host.stats["contacts"] == 0


def test_dry_run_prints_the_commands_and_connects_to_nothing(tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    r = matc("push", f, "--server", "127.0.0.1:9", "--dry-run", text=True)
    assert r.returncode == 0
    assert "\n44 00000000 0001 00 " in r.stdout        # m_fragment_create, node 0 (the server's), id 1, color


@pytest.mark.slow
def test_watch_sends_one_command_per_constant_edit_and_stops_on_sigterm(verse_host, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    env = {**os.environ, **CREDS, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "matc", "watch", str(f), "--server", verse_host.server, "-v"],
                         stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("m", {})) == 4, timeout=60)
        time.sleep(0.3)
        before = verse_host.received["m_fragment_create"]
        f.write_text(ONE % "0.5")
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] > before, timeout=30)
        time.sleep(0.3)
        assert verse_host.received["m_fragment_create"] - before == 1
        f.write_text("material m {\n    c = rgb(0.5,\n}\n")          # a save with errors
        time.sleep(0.5)
        verse_host.edit_fields("m", 1, red=0.9)                       # another client
        time.sleep(0.5)
        assert verse_host.material_nodes()["m"][1][1]["red"] == 0.9     # theirs kept
        p.send_signal(signal.SIGTERM)
        err = p.communicate(timeout=20)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "1 command (1 m_fragment_create" in err
    assert " ms of CPU)" in err             # -v: beside the echo time, the part of it that was work
    assert "the server keeps m as it was" in err
    assert "[W944]" in err
    assert verse_host.wait_until(lambda h: h.received["connect_terminate"] >= 1, timeout=5)


@pytest.mark.slow
def test_watch_sees_an_edited_import_at_the_next_save(verse_host, tmp_path):
    """The whole watch is one run, which reads each imported file once
    (run_state): every save forgets them, so an import edited between two
    saves is read again."""
    lib, f = tmp_path / "lib.mat", tmp_path / "m.mat"
    lib.write_text("fn tint(x) = x * rgb(0.1, 0.2, 0.3)\n")
    f.write_text('import "lib.mat"\n\nmaterial m {\n    c = tint(1)\n    output color(front: c * light())\n}\n')
    def reds(h) -> set:
        return {fields.get("red") for _, fields in h.material_nodes().get("m", {}).values()}
    p = _watch(f, verse_host)
    try:
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("m", {})) == 4, timeout=60)
        assert 0.1 in reds(verse_host)
        lib.write_text("fn tint(x) = x * rgb(0.75, 0.2, 0.3)\n")
        time.sleep(0.3)
        f.write_text(f.read_text() + "\n")                           # the next save of the watched file
        assert verse_host.wait_until(lambda h: 0.75 in reds(h), timeout=30)
        p.send_signal(signal.SIGINT)
        err = p.communicate(timeout=20)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signal.SIGINT, err


def _watch(f: Path, host, *extra):
    env = {**os.environ, **CREDS, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "matc", "watch", str(f), "--server", host.server, *extra],
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.slow
def test_watch_refills_a_restarted_server_and_force_reasserts(verse_host, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    p = _watch(f, verse_host, "--timeout", "1", "--force")
    try:
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("m", {})) == 4, timeout=60)
        time.sleep(0.3)
        verse_host.edit_fields("m", 1, red=0.9)                       # --force: matc's comes back
        assert verse_host.wait_until(lambda h: h.material_nodes()["m"][1][1]["red"] == 0.1, timeout=10)
        verse_host.restart(keep_nodes=False)
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("m", {})) == 4, timeout=30)
        f.write_text(ONE % "0.75")
        assert verse_host.wait_until(lambda h: h.material_nodes()["m"][1][1]["red"] == 0.75, timeout=10)
        p.send_signal(signal.SIGINT)
        err = p.communicate(timeout=20)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signal.SIGINT, err
    assert "reconnected" in err and "sent matc's fragments back (--force)" in err


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_push_sends_connect_terminate(verse_host, sig):
    env = {**os.environ, **CREDS, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "matc", "push", *map(str, STDLIB), "--server", verse_host.server],
                         stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] > 0, timeout=60)
        p.send_signal(sig)
        err = p.communicate(timeout=20)[1]
    finally:
        if p.poll() is None:
            p.kill()
    if p.returncode == 0:
        pytest.skip("the push finished before the signal")
    assert p.returncode == 128 + sig, err
    assert f"interrupted by {signal.Signals(sig).name}" in err and "internal" not in err
    assert verse_host.wait_until(lambda h: h.received["connect_terminate"] == 1, timeout=5)


@pytest.mark.slow
def test_watch_pushes_a_material_added_to_the_file(verse_host, tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    p = _watch(f, verse_host)
    try:
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("m", {})) == 4, timeout=60)
        f.write_text(ONE % "0.1" + (ONE % "0.6").replace("material m", "material n"))
        assert verse_host.wait_until(lambda h: len(h.material_nodes().get("n", {})) == 4, timeout=30)
        p.send_signal(signal.SIGTERM)
        err = p.communicate(timeout=20)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "new material n: pushing" in err
    m = _material((ONE % "0.6").replace("material m", "material n"), tmp_path, "n.mat")
    assert verse_host.fragment_commands("n") == [c.data for c in material_commands(m, verse_host.node_id("n"))]


def test_a_save_wakes_the_watch_at_once_where_the_system_tells_of_changes(tmp_path):
    import select
    from matc.system.file_watch import POLL, FileWatch
    f = tmp_path / "m.mat"
    f.write_text(ONE % "0.1")
    w = FileWatch(f)
    try:
        assert not w.changed()
        if w.fileno() is None:                  # no inotify here: the stamp is looked at every POLL s
            assert not sys.platform.startswith("linux") and w.interval == POLL
            return
        assert select.select([w.fileno()], [], [], 0)[0] == []
        f.write_text(ONE % "0.2")               # written in place
        assert select.select([w.fileno()], [], [], 5)[0] == [w.fileno()]
        assert w.changed() and not w.changed()
        new = tmp_path / "m.mat.tmp"
        new.write_text(ONE % "0.3")
        new.replace(f)                          # an editor's save: a new file renamed over the old
        assert select.select([w.fileno()], [], [], 5)[0] == [w.fileno()]
        assert w.changed() and not w.changed()
    finally:
        w.close()
