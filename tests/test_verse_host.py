"""The test-side Verse host (tests/verse) against itself: its own tiny client
(tests/verse/miniclient.py) connects, creates material nodes, sends
fragments and subscribes, directly and through the lossy proxy; the bytes it
holds are compared with what matc's protocol back-end writes for the stdlib.
All traffic stays on 127.0.0.1."""
import glob
import os
import socket

import pytest

from verse import codec
from verse.codec import U32
from verse.miniclient import MiniClient, Refused
from verse.proxy import LossyProxy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUTPUT = 15
COLOR = 0


def _client(address, **kw):
    return MiniClient(address, resend_after=0.1, **kw)


@pytest.fixture(scope="module")
def stdlib_program():
    from matc import api
    got = api.compile(sorted(glob.glob(os.path.join(ROOT, "matc", "data", "stdlib_materials", "*.mat"))))
    assert got.program is not None, got.diagnostics
    return got.program


# ---------------------------------------------------------------------- codec

def test_real64_goes_low_word_first():
    assert codec.real64_bytes(1.0) == bytes.fromhex("000000003ff00000")
    assert codec.real64_bytes(0.1) == bytes.fromhex("9999999a3fb99999")
    assert codec.real64_value(codec.real64_bytes(-2.5e-300)) == -2.5e-300


def test_rsa_round_trip_and_xor_is_its_own_inverse():
    key = codec.RSAKey(seed=1)
    assert key.n.bit_length() == 512
    block = codec.login_block("alice", "secret")
    e, n = key.public_bytes()
    assert codec.split_login(key.decrypt(codec.rsa_apply(block, e, n))) == ("alice", "secret")
    data_key = codec.new_data_key()
    datagram = U32.pack(7) + bytes(range(40))
    sealed = codec.xor_stream(datagram, data_key)
    assert sealed[:4] == datagram[:4] and sealed != datagram
    assert codec.xor_stream(sealed, data_key) == datagram
    # byte j ^= key[(j + key[id % 64]) % 64], for every byte after the id
    for pid in (2, 63, 64, 0xFFFFFFFF):
        datagram = U32.pack(pid) + bytes(range(200)) * 7
        sealed = codec.xor_stream(datagram, data_key)
        off = data_key[pid % 64]
        assert sealed == datagram[:4] + bytes(b ^ data_key[(j + off) % 64] for j, b in enumerate(datagram) if j >= 4)


def test_a_sixteen_character_string_puts_the_receiver_one_byte_out_of_step():
    body = codec.pack_string("x" * 16, 16) + b"\x00\x01\x00\x02"
    fields = codec.read_fragment(codec.Reader(body), OUTPUT)
    assert fields["label"] == "x" * 15
    assert (fields["front"], fields["back"]) == (0x0000, 0x0100)


# ---------------------------------------------------------------------- handshake

def test_connect_creates_an_avatar_and_terminate_ends_the_session(verse_host):
    with _client(verse_host.address, seed=2) as c:
        seconds = c.connect("alice", "pw")
        assert seconds < 2
        assert verse_host.connected() == ["alice"]
        assert verse_host.nodes() == [(c.avatar, "object", f"Object_Node_{c.avatar}", c.avatar)]
        c.terminate("done")
        assert verse_host.wait_until(lambda h: not h.connected(), 2)
    assert ("terminate", "alice", "terminated: done") in verse_host.events
    assert verse_host.received["connect_terminate"] == 1
    assert verse_host.nodes() == []             # the avatar went with its client


def test_accounts_refuse_a_wrong_password_as_the_reference_server_does(verse_host_factory):
    host = verse_host_factory(accounts={"alice": "right"})
    with _client(host.address, seed=3) as c:
        c.connect("alice", "right")
    with _client(host.address, seed=4) as c:
        with pytest.raises(Refused):
            c.connect("alice", "wrong", timeout=2)
    assert host.stats["refused"] == 1 and host.connected() == ["alice"]
    assert ("refused", "alice") in host.events


@pytest.mark.parametrize("in_clear", [False, True])
def test_the_refusal_is_one_terminate_datagram_encrypted_unless_asked(verse_host_factory, in_clear):
    host = verse_host_factory(mode="refuse", refuse_in_clear=in_clear)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2)
    try:
        key = codec.RSAKey(seed=5)
        e, n = key.public_bytes()
        sock.sendto(U32.pack(0) + bytes((0, 0)) + e + n, host.address)
        reply = sock.recv(2000)
        assert len(reply) == 143 and reply[4:7] == bytes((0, 1, codec.RELEASE))
        block = codec.rsa_apply(codec.login_block("bob", "x"), reply[15:79], reply[79:143])
        sock.sendto(U32.pack(1) + bytes((0, 2)) + block, host.address)
        bye = sock.recv(2000)
    finally:
        sock.close()
    plain = U32.pack(3) + bytes((codec.TERMINATE,)) + codec.pack_string("I'm sorry but you are not welcome here.", 512)
    assert len(bye) == len(plain) and bye[:4] == plain[:4]
    # encrypted: not one byte of the body need differ (a key byte may be 0: its first byte alone was the
    # terminate code in 1 run of 256), but the whole body, and the text, show only through the key
    assert (bye == plain) == in_clear and (b"sorry" in bye) == in_clear


def test_a_silent_host_or_another_release_never_accepts(verse_host_factory):
    for mode in ("silent", "version"):
        host = verse_host_factory(mode=mode)
        with _client(host.address, seed=6) as c:
            with pytest.raises(TimeoutError):
                c.connect("a", "b", timeout=0.3)
            assert (c.stats["wrong_release"] > 0) == (mode == "version")


def test_restart_on_the_same_port_forgets_the_nodes(verse_host):
    port = verse_host.port
    with _client(verse_host.address, seed=7) as c:
        c.connect()
        c.create_material("m")
    verse_host.restart()
    assert verse_host.port == port and verse_host.material_nodes() == {}
    with _client(verse_host.address, seed=8) as c:
        c.connect()
        assert c.create_material("m") == 1            # node 0 is this client's avatar
    verse_host.restart(keep_nodes=True)
    assert list(verse_host.material_nodes()) == ["m"]


# ---------------------------------------------------------------------- nodes and fragments

def test_node_create_is_echoed_to_index_subscribers_with_the_owner(verse_host):
    with _client(verse_host.address, seed=9) as a, _client(verse_host.address, seed=10) as b:
        a.connect("a")
        b.connect("b")
        b.send(bytes((codec.NODE_INDEX_SUBSCRIBE,)) + U32.pack(1 << codec.MATERIAL))
        nid = a.create_material("shiny")
        assert b.wait(lambda c: nid in c.nodes)
        assert a.nodes[nid][1] == codec.OWNER_MINE and b.nodes[nid][1] == codec.OWNER_OTHER
        assert verse_host.node_id("shiny") == nid
        assert verse_host.wait_until(lambda h: h.received["node_name_set"] == 1)


def test_fragment_ids_are_renumbered_as_the_reference_server_does(verse_host):
    color = {"red": 1.0, "green": 0.5, "blue": 0.25}
    with _client(verse_host.address, seed=11) as c:
        c.connect()
        nid = c.create_material("m")
        for fid in range(4):
            c.fragment(nid, fid, COLOR, color)
        c.destroy(nid, 2)
        c.fragment(nid, 500, COLOR, {**color, "red": 5.0})      # more than 32 past: the first free slot
        c.fragment(nid, 0xFFFF, COLOR, {**color, "red": 6.0})   # "server chooses": the first free slot
        c.fragment(nid, 36, COLOR, {**color, "red": 7.0})       # within 32 of the 32-slot array: kept
        c.destroy(nid, 20)                                      # nothing there: ignored
        assert c.wait(MiniClient.settled)
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] == 7)
    frags = verse_host.material_nodes()["m"]
    assert {i: f[1]["red"] for i, f in frags.items()} == {0: 1.0, 1: 1.0, 2: 5.0, 3: 1.0, 4: 6.0, 36: 7.0}
    assert verse_host.stats["renumbered"] == 1 and verse_host.stats["reference_overflow"] == 0
    assert verse_host.received["m_fragment_destroy"] == 2


@pytest.mark.parametrize("crash", [False, True])
def test_an_id_exactly_32_past_the_array_is_where_the_reference_server_crashes(verse_host_factory, crash):
    host = verse_host_factory(reference_crash=crash)
    color = {"red": 1.0, "green": 0.5, "blue": 0.25}
    with _client(host.address, seed=21) as c:
        c.connect()
        nid = c.create_material("m")
        c.fragment(nid, 0, COLOR, color)                 # the array is 32 slots now
        c.fragment(nid, 64, COLOR, color)                # a 64-slot array would be needed: one past a grow
        assert host.wait_until(lambda h: h.stats["reference_overflow"] == 1)
        c.fragment(nid, 33, COLOR, color)
        # a crashed host never gets the third (a short wait); a live one does
        assert host.wait_until(lambda h: h.received["m_fragment_create"] == 3, 0.5 if crash else 5) != crash
    assert (("crashed",) in host.events) == crash
    assert host.connected() == ([] if crash else ["tester"])
    if not crash:
        assert sorted(host.material_nodes()["m"]) == [0, 33, 64]


def test_a_subscriber_gets_the_state_then_every_change_from_any_client(verse_host):
    with _client(verse_host.address, seed=12) as a, _client(verse_host.address, seed=13) as b:
        a.connect("a")
        b.connect("b")
        nid = a.create_material("m")
        a.fragment(nid, 0, OUTPUT, {"label": "color", "front": 1, "back": 0xFFFF})
        a.fragment(nid, 1, COLOR, {"red": 0.1, "green": 0.2, "blue": 0.3})
        assert a.wait(MiniClient.settled)
        b.subscribe(nid)
        assert b.wait(lambda c: len(c.frags[nid]) == 2 and c.nodes.get(nid, [None] * 3)[2] == "m")
        assert b.frags[nid][1] == (COLOR, {"red": 0.1, "green": 0.2, "blue": 0.3})
        a.fragment(nid, 1, COLOR, {"red": 0.9, "green": 0.2, "blue": 0.3})      # another session's edit
        assert b.wait(lambda c: c.frags[nid][1][1]["red"] == 0.9)
        assert verse_host.edit_fields("m", 1, green=0.75) == 1                # the host's "other client"
        assert b.wait(lambda c: c.frags[nid][1][1]["green"] == 0.75)
        verse_host.destroy("m", 0)
        assert b.wait(lambda c: 0 not in c.frags[nid])
        assert verse_host.stats["edits_from_another_client"] == 2
        b.send(bytes((codec.NODE_SUBSCRIBE,)) + U32.pack(nid) + b"\x00")
        assert verse_host.wait_until(lambda h: h.subscribers("m") == 0)


@pytest.mark.slow
def test_the_stdlib_arrives_bit_for_bit_as_matc_encodes_it(verse_host, stdlib_program):
    from matc.backends.wire import material_commands
    with _client(verse_host.address, seed=14) as c:
        c.connect()
        sent = {}
        for m in stdlib_program.materials:
            nid = c.create_material(m.name)
            sent[nid] = [cmd.data for cmd in material_commands(m, nid)]
            c.send(*sent[nid])
        assert c.wait(MiniClient.settled, 30)         # generous: a loaded CI machine
        total = sum(map(len, sent.values()))
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] == total, 30)
    for nid, commands in sent.items():
        assert verse_host.fragment_commands(nid) == sorted(commands, key=lambda b: b[5:7])


SLOT_STEP = 32          # the slots the host's (and the reference server's) table grows by


def _synthetic(nid: int, count: int) -> list[bytes]:
    """An output and a chain of blenders over colors: ``count`` fragments of several types."""
    out = [codec.fragment_command(nid, 0, OUTPUT, codec.write_fragment(OUTPUT, {"label": "color", "front": 1,
                                                                                "back": 0xFFFF}))]
    for i in range(1, count):
        if i % 2:
            fields = {"type": i % 5, "data_a": i + 1, "data_b": i + 2, "control": 0xFFFF}
            out.append(codec.fragment_command(nid, i, 9, codec.write_fragment(9, fields)))
        else:
            fields = {"red": i / 3, "green": -i * 1e-7, "blue": float(i)}
            out.append(codec.fragment_command(nid, i, COLOR, codec.write_fragment(COLOR, fields)))
    return out


def test_through_the_lossy_proxy_a_material_converges(verse_host):
    # a tenth of the datagrams lost: under load each resend waits its turn for a core, so the waits are long
    with LossyProxy(verse_host.address, drop=0.1, duplicate=0.05, reorder=0.05, seed=22) as proxy:
        with _client(proxy.address, seed=15) as c, _client(proxy.address, seed=19) as watcher:
            c.connect(timeout=30)
            watcher.connect(timeout=30)
            nid = c.create_material("lossy")
            watcher.subscribe(nid)
            assert verse_host.wait_until(lambda h: h.subscribers(nid) == 1)
            commands = _synthetic(nid, 300)
            for i, command in enumerate(commands):      # one command a datagram: many datagrams to lose
                if i and i % SLOT_STEP == 0:
                    # The slot rule (host.py): an id more than 32 past the table lands in another
                    # slot, so id f goes only once ids below f - 32 are acknowledged.  Sent in one
                    # burst, a loaded machine's kernel dropped 20-44 datagrams in a row at the
                    # proxy's socket (its thread waited for a core): 8-11 ids renumbered, and the
                    # watcher stuck at 289-292 of 300 (1 run in 3 with 3 CPU hogs).
                    assert c.wait(MiniClient.settled, 60)
                c.send(command)
            assert c.wait(MiniClient.settled, 60)
            assert watcher.wait(lambda w: len(w.frags[nid]) == len(commands), 60)
            c.subscribe(nid)
            assert c.wait(lambda c: len(c.frags[nid]) == len(commands), 60)
            assert c.frags[nid] == watcher.frags[nid]
    assert verse_host.stats["renumbered"] == 0 and verse_host.stats["reference_overflow"] == 0
    assert verse_host.fragment_commands(nid) == commands
    assert proxy.stats["up_dropped"] > 10 and proxy.stats["down_dropped"] > 0 and proxy.stats["up_duplicated"] > 0
    assert proxy.stats["up_reordered"] > 0
    assert verse_host.stats["naks_out"] > 0 and verse_host.stats["commands_resent"] > 0


# ---------------------------------------------------------------------- the packet layer

def _raw_session(host):
    """A connected MiniClient whose datagrams the test writes itself."""
    c = _client(host.address, seed=16)
    c.connect()
    return c


def test_a_gap_is_naked_and_an_old_id_dropped(verse_host):
    with _raw_session(verse_host) as c:
        nid = c.create_material("m")
        pid = c.out_next
        late = codec.fragment_command(nid, 0, COLOR, codec.write_fragment(COLOR, {"red": 1, "green": 1, "blue": 1}))
        c.sock.sendto(codec.xor_stream(U32.pack(pid + 1) + late, c.data_key), verse_host.address)
        assert verse_host.wait_until(lambda h: h.stats["naks_out"] == 1)
        c.sock.sendto(codec.xor_stream(U32.pack(pid) + late, c.data_key), verse_host.address)
        assert verse_host.wait_until(lambda h: h.stats["dropped_old"] == 1)
        assert verse_host.received["m_fragment_create"] == 1
        # an id far ahead (hostile, or a client's wrapped counter) NAKs at most 256 ids
        c.sock.sendto(codec.xor_stream(U32.pack(0xFFFFFF00) + late, c.data_key), verse_host.address)
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] == 2)
        assert verse_host.stats["naks_out"] == 1 + 256


def _replies(c, want: bytes, timeout: float = 2.0) -> int:
    """Reads the host's datagrams on ``c``'s socket until one holds ``want``; its packet id."""
    c.sock.settimeout(timeout)
    while True:
        data = c.sock.recv(2000)
        if U32.unpack_from(data)[0] > 1 and want in codec.xor_stream(data, c.data_key)[4:]:
            return U32.unpack_from(data)[0]


def test_a_nak_goes_again_when_the_datagram_carrying_it_is_naked(verse_host):
    with _raw_session(verse_host) as c:
        c.create_material("m")
        pid = c.out_next
        nak = bytes((codec.NAK,)) + U32.pack(pid)
        c.sock.sendto(codec.xor_stream(U32.pack(pid + 1) + b"\x09" + U32.pack(0), c.data_key), verse_host.address)
        carrier = _replies(c, nak)
        # "the datagram with your NAK never came": the NAK comes again, in another datagram
        c.sock.sendto(codec.xor_stream(U32.pack(pid + 2) + bytes((codec.NAK,)) + U32.pack(carrier), c.data_key),
                      verse_host.address)
        assert _replies(c, nak) > carrier


def test_a_malformed_command_drops_the_rest_of_its_datagram_only(verse_host):
    with _raw_session(verse_host) as c:
        nid = c.create_material("m")
        good = codec.fragment_command(nid, 0, COLOR, codec.write_fragment(COLOR, {"red": 1, "green": 1, "blue": 1}))
        c.send(good[:-3] + b"\xff\xff\xff" + bytes((200,)) + good)   # the 2nd command is unknown
        c.send(good[:10])                                            # cut short
        assert verse_host.wait_until(lambda h: h.stats["malformed"] == 1 and h.stats["unknown_commands"] == 1)
        assert verse_host.received["m_fragment_create"] == 1
        c.send(good)
        assert verse_host.wait_until(lambda h: h.received["m_fragment_create"] == 2)


def test_unacknowledged_datagrams_are_sent_again(verse_host_factory):
    host = verse_host_factory(resend_after=0.05)
    with _client(host.address, seed=17) as c:
        c.connect()
        nid = c.create_material("m")
        c.subscribe(nid)
        assert host.wait_until(lambda h: h.subscribers(nid) == 1)
        host.edit(nid, 0, COLOR, {"red": 1.0, "green": 0.0, "blue": 0.0})
        # the client reads nothing for a while: the host sends the edit again, under new ids
        assert host.wait_until(lambda h: h.stats["resent_after_timeout"] >= 2, 3)
        assert c.wait(lambda c: 0 in c.frags[nid])


def test_an_idle_client_keeps_hearing_the_host(verse_host_factory):
    host = verse_host_factory(keepalive=0.1)
    with _client(host.address, seed=20) as c:
        c.connect()
        c.create_material("m")
        before = c.stats["dropped"]
        c.pump(0.5)
        assert c.stats["dropped"] - before >= 2          # the same datagram again: an old id, dropped
    assert host.stats["keepalives"] >= 2


# ---------------------------------------------------------------------- hostile modes

@pytest.mark.parametrize("mode", ["malformed", "huge_ids", "unrepresentable"])
def test_hostile_modes_answer_a_subscription_with_bad_data(verse_host_factory, mode):
    host = verse_host_factory(mode=None)
    with _client(host.address, seed=18) as c:
        c.connect()
        nid = c.create_material("m")
        host.mode = mode
        c.subscribe(nid)
        c.pump(0.3)
    if mode == "malformed":
        assert c.stats["malformed"] >= 3
    elif mode == "huge_ids":
        assert 65534 in c.frags[nid] and 0xFFFFFFFE in c.nodes
        assert len(c.frags[nid][40000][1]["points"]) == 1        # 255 announced, one there
    else:
        assert c.frags[nid][1][1]["type"] == 99 and c.frags[nid][4][1]["type"] == 42
