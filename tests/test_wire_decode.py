"""The byte-stream decoder: the reference receiver's quirks, diagnostics with
byte offsets, and encode -> decode round trips."""
from __future__ import annotations

import importlib.util
import math
import struct
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from matc.backends.wire import encode_material, encode_program, wire_ids
from matc.readers.wire import decode_stream
from matc.diagnostics import Severity
from matc.ir.fragments import Color, Material, Output, Span, View, fragment_key, relink
from strategies import materials, programs
from test_wire import golden_programs

ROOT = Path(__file__).resolve().parent.parent


def h(text: str) -> bytes:
    return bytes.fromhex(text.replace("|", " "))


def create(node: int, frag: int, ftype: int, fields: str = "") -> bytes:
    return struct.pack(">BIHB", 68, node, frag, ftype) + h(fields)


def VIEW(node=1, frag=1):
    return create(node, frag, 5)


def keyed(m: Material) -> dict:
    return {g: fragment_key(f) for g, f in m.fragments.items()}


def renumbered(m: Material) -> dict:
    ids = wire_ids(m)
    return {ids[g]: fragment_key(relink(f, ids)) for g, f in m.fragments.items()}


# --------------------------------------------------------------------------- basics

def test_decodes_a_color_and_output():
    data = h("44 00000005 0001 00 | 00000000 3ff00000 | 00000000 3fe00000 | 00000000 3fd00000"
             "44 00000005 0002 0f | 636f6c6f7200 | 0001 | ffff")
    res = decode_stream(data, source="cap.bin")
    assert res.diagnostics == [] and res.node_ids == (5,) and res.consumed == len(data)
    (m,) = res.materials
    assert m.name == "node5"
    assert m.fragments == {1: Color(1.0, 0.5, 0.25), 2: Output("color", 1, None)}
    # spans: the command's bytes, 1-based columns, end exclusive
    assert m.fragments[1].span == Span("cap.bin", 1, 1, 1, 33)
    assert m.fragments[2].span == Span("cap.bin", 1, 33, 1, 33 + 18)


def test_big_endian_order():
    data = h("44 00000005 0001 00 | 3ff00000 00000000 | 3fe00000 00000000 | 7ff00000 00000000")
    (m,) = decode_stream(data, real64_order="big-endian").materials
    assert m.fragments[1].rgb == (1.0, 0.5, math.inf)
    # read as the other order it is garbage, not an error: 1.0's words swapped is a denormal
    (m,) = decode_stream(data).materials
    assert m.fragments[1].red == struct.unpack(">d", h("00000000 3ff00000"))[0]


def test_unknown_real64_order_is_a_diagnostic(codes):
    res = decode_stream(b"", real64_order="middle")
    assert codes(res) == ["E901"] and res.materials == ()


def test_empty_input():
    res = decode_stream(b"")
    assert res.materials == () and res.diagnostics == [] and res.consumed == 0


def test_bytearray_and_memoryview_inputs():
    data = VIEW()
    for d in (bytearray(data), memoryview(data)):
        assert decode_stream(d).materials[0].fragments == {1: View()}


# --------------------------------------------------------------------------- framing errors

def test_unknown_command_stops_with_its_offset():
    data = VIEW() + h("07 00000001") + VIEW(frag=2)
    res = decode_stream(data)
    (d,) = res.diagnostics
    assert d.code == "E501" and "byte 8" in d.message and d.span.col == 9
    assert "command id 7" in d.message
    assert res.materials[0].fragments == {1: View()}     # what came before is kept
    assert res.consumed == 8


def test_truncation_at_every_length_is_reported_and_keeps_earlier_commands():
    m = Material("m", {1: Color(0.5, 0.5, 0.5), 2: Output("color", 1, 1)})
    data = encode_material(m, 3, create_node=True)
    boundaries = {0, 7, 7 + 32, len(data)}      # node_create 7 bytes, color 32, output 18
    for n in range(len(data) + 1):
        res = decode_stream(data[:n])
        if n in boundaries:
            assert res.diagnostics == [], n
        else:
            (d,) = res.diagnostics
            assert d.code == "E500", n
            start = max(b for b in boundaries if b < n)
            assert d.message.startswith(f"byte {start}:"), (n, d.message)
            assert d.span.col == start + 1
        frags = res.materials[0].fragments if res.materials else {}
        assert len(frags) == (0 if n < 39 else 1 if n < len(data) else 2)


def test_truncated_string_is_e500(codes):
    res = decode_stream(create(1, 1, 13, "616263"))     # animation label without its NUL
    assert codes(res) == ["E500"] and "animation.label" in res.diagnostics[0].message


# --------------------------------------------------------------------------- reference quirks

def test_destroy_removes_the_fragment():
    data = VIEW(frag=1) + VIEW(frag=2) + create(1, 1, 255)
    (m,) = decode_stream(data).materials
    assert list(m.fragments) == [2]


def test_destroy_of_missing_fragment_is_a_note(codes):
    res = decode_stream(VIEW(frag=1) + create(1, 9, 16))
    assert codes(res) == ["E502"] and res.diagnostics[0].level == Severity.NOTE
    assert list(res.materials[0].fragments) == [1]


def test_later_create_replaces_earlier():
    data = VIEW(frag=1) + create(1, 1, 0, "0000000000000000" * 3)
    (m,) = decode_stream(data).materials
    assert m.fragments == {1: Color(0.0, 0.0, 0.0)}


def test_server_chosen_ids_take_the_lowest_free_slot_from_zero():
    data = VIEW(frag=0xFFFF) + VIEW(frag=2) + VIEW(frag=0xFFFF) + VIEW(frag=0xFFFF) \
        + create(1, 1, 255) + VIEW(frag=0xFFFF)
    (m,) = decode_stream(data).materials
    # 0, then 2 explicitly, then 1, then 3; 1 destroyed and chosen again
    assert sorted(m.fragments) == [0, 1, 2, 3]


def test_explicit_id_more_than_32_past_the_table_is_server_chosen():
    (m,) = decode_stream(VIEW(frag=33)).materials
    assert list(m.fragments) == [0]
    (m,) = decode_stream(VIEW(frag=32)).materials      # exactly 32 past: kept
    assert list(m.fragments) == [32]
    (m,) = decode_stream(VIEW(frag=32) + VIEW(frag=96)).materials   # table is 64 now
    assert list(m.fragments) == [32, 96]
    (m,) = decode_stream(VIEW(frag=32) + VIEW(frag=97)).materials
    assert list(m.fragments) == [0, 32]


def test_table_full_is_reported(codes):
    # Fill every slot 0..0xFFFE with server-chosen ids, then ask for one more.
    data = VIEW(frag=0xFFFF) * 0xFFFF + VIEW(frag=0xFFFF)
    res = decode_stream(data)
    assert codes(res) == ["E209"]
    assert len(res.materials[0].fragments) == 0xFFFF


def test_node_create_declares_material_nodes_and_skips_others(codes):
    data = (h("0a 00000007 02 00") + h("0a 00000008 00 00")
            + VIEW(node=8) + VIEW(node=9) + h("0a 00000007 02 00"))
    res = decode_stream(data)
    assert res.node_ids == (7, 9)
    assert [m.name for m in res.materials] == ["node7", "node9"]
    assert res.materials[0].fragments == {}
    assert res.materials[0].span == Span("<bytes>", 1, 1, 1, 8)
    assert codes(res) == ["E502"]       # the object node's fragment, ignored
    assert res.diagnostics[0].level == Severity.WARNING
    assert "byte 14" in res.diagnostics[0].message


def test_materials_come_in_first_seen_order_with_fragments_by_id():
    data = VIEW(node=4, frag=3) + VIEW(node=2, frag=1) + VIEW(node=4, frag=1)
    res = decode_stream(data)
    assert res.node_ids == (4, 2)
    assert list(res.materials[0].fragments) == [1, 3]


def test_sixteen_character_name_desyncs_exactly_like_the_reference(codes):
    # output "abcdefghijklmnop" (16 chars), front 1, back 0xFFFF
    data = create(1, 1, 15, "6162636465666768696a6b6c6d6e6f70 00 | 0001 | ffff")
    res = decode_stream(data)
    # 15 characters, 'p' taken as the terminator; front = 00 00, back = 01 ff;
    # the last ff is read as a command id
    (m,) = res.materials
    assert m.fragments[1] == Output("abcdefghijklmno", 0, 0x01FF)
    assert codes(res) == ["E202", "E501"]
    assert "byte 8" in res.diagnostics[0].message and "0x70" in res.diagnostics[0].message
    assert "byte 28" in res.diagnostics[1].message


def test_fifteen_character_name_is_fine():
    data = create(1, 1, 13, "6162636465666768696a6b6c6d6e6f 00")
    res = decode_stream(data)
    assert res.diagnostics == [] and res.materials[0].fragments[1].label == "abcdefghijklmno"


def test_invalid_utf8_is_reported_and_replaced(codes):
    res = decode_stream(create(1, 1, 13, "61ff62 00"))
    assert codes(res) == ["E502"] and "byte 9" in res.diagnostics[0].message
    assert res.materials[0].fragments[1].label == "a\ufffdb"


def _ramp(count: int, points: int) -> bytes:
    pt = "0000000000000000" * 4
    return create(1, 1, 12, f"01 00 ffff {count:02x}" + pt * points)


def test_ramp_count_above_48_reads_48_and_desyncs(codes):
    res = decode_stream(_ramp(50, 50))
    ramp = res.materials[0].fragments[1]
    assert len(ramp.points) == 48
    assert codes(res)[0] == "E502" and "point_count is 50" in res.diagnostics[0].message
    # the two unread points are zero bytes: command id 0 is unknown
    assert codes(res)[1:] == ["E501"]
    assert f"byte {13 + 48 * 32}" in res.diagnostics[1].message


def test_ramp_count_above_the_bytes_is_lowered(codes):
    res = decode_stream(_ramp(5, 3) + b"\0" * 7)
    assert len(res.materials[0].fragments[1].points) == 3
    assert codes(res) == ["E500", "E501"]
    assert "holds only 3 points" in res.diagnostics[0].message


def test_zero_point_ramp_decodes_empty():
    res = decode_stream(_ramp(0, 0))
    assert res.diagnostics == [] and res.materials[0].fragments[1].points == ()


def test_out_of_range_enums_are_kept_for_the_validator():
    res = decode_stream(create(1, 1, 1, "09 | 0000000000000000 | ffffffff | 00 00 00")
                        + create(1, 2, 9, "07 ffff ffff ffff"))
    assert res.diagnostics == []
    light, blender = res.materials[0].fragments.values()
    assert light.type == 9 and not hasattr(light.type, "name")
    assert blender.type == 7


def test_boolean_byte_other_than_0_1_is_true_with_a_warning(codes):
    res = decode_stream(create(1, 1, 10, "02" + "0000000000000000" * 3 + "ffff"))
    assert res.materials[0].fragments[1].min is True
    assert codes(res) == ["E502"] and res.diagnostics[0].level == Severity.WARNING


def test_links_keep_dangling_ids_and_ffff_is_none():
    res = decode_stream(create(1, 1, 15, "00 | 0063 | ffff"))
    assert res.materials[0].fragments[1] == Output("", 99, None)


def test_fragment_for_node_ffffffff_is_ignored(codes):
    res = decode_stream(VIEW(node=0xFFFFFFFF))
    assert res.materials == () and codes(res) == ["E502"]


# --------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("name", sorted(golden_programs()))
def test_golden_programs_round_trip(name):
    program, kw = golden_programs()[name]
    res = decode_stream(encode_program(program, **kw), real64_order=kw.get("real64_order", "reference"))
    assert res.diagnostics == []
    first = kw["first_node_id"]
    assert res.node_ids == tuple(range(first, first + len(program.materials)))
    for m, back in zip(program.materials, res.materials):
        assert keyed(back) == renumbered(m)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(materials(), st.sampled_from(["reference", "big-endian"]), st.integers(0, 0xFFFFFFFE))
@pytest.mark.slow
def test_encode_decode_round_trip(m, order, node_id):
    data = encode_material(m, node_id, real64_order=order)
    res = decode_stream(data, real64_order=order)
    assert res.diagnostics == []
    (back,) = res.materials
    assert back.name == f"node{node_id}"
    assert keyed(back) == renumbered(m)
    # and decoding is the inverse: the decoded graph encodes to the same bytes
    assert encode_material(back, node_id, real64_order=order) == data


@settings(deadline=None, max_examples=30, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_program_round_trip(p):
    res = decode_stream(encode_program(p, 10, create_node=True))
    assert res.diagnostics == [] and len(res.materials) == len(p.materials)
    for m, back in zip(p.materials, res.materials):
        assert keyed(back) == renumbered(m)


@settings(deadline=None, max_examples=300)
@given(st.binary(max_size=300))
def test_never_raises_on_random_bytes(data):
    res = decode_stream(data)
    for d in res.diagnostics:
        assert d.span is not None and 1 <= d.span.col <= len(data) + 1
        assert d.message.startswith("byte ")


def test_small_fuzz_run():
    spec = importlib.util.spec_from_file_location("fuzz_decoder", ROOT / "bench" / "fuzz_decoder.py")
    fuzz = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = fuzz       # dataclasses look their module up
    spec.loader.exec_module(fuzz)
    stats = fuzz.run(2000, seed=7)
    assert stats.failures == []
    assert stats.inputs >= 2000 and stats.reencoded > 100 and stats.codes["E500"] > 0


# --------------------------------------------------------------------------- one command in place (matc.verse)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(materials(), st.integers(0, 40))
def test_one_command_in_place_reads_as_the_stream_and_its_length_agrees(m, cut):
    from matc.backends.wire import fragment_create, material_commands
    from matc.readers.wire import fragment_command_length, read_fragment_command
    try:
        cmds = [c.data for c in material_commands(m, 1)]
    except ValueError:
        return
    stream = b"".join(cmds)
    pos = 0
    for c in cmds:
        got = read_fragment_command(stream, pos)
        assert got.end - pos == len(c) == fragment_command_length(stream, pos)
        assert fragment_create(1, got.frag_id, got.fragment) == c        # bit for bit (NaN included)
        pos = got.end
    short = cmds[0][:max(len(cmds[0]) - 1 - cut, 1)]
    got = read_fragment_command(short, 0)          # never an exception: E500, or a ramp read short with E500
    assert [d.code for d in (got if isinstance(got, list) else got.diagnostics)][:1] == ["E500"]
    assert fragment_command_length(short, 0) is None or fragment_command_length(short, 0) <= len(short)
