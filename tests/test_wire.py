"""The protocol-bytes encoder, against bytes worked out by hand from
shared/spec/wire-format.md (never from the encoder itself)."""
from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from matc.passes import writable_problems
from matc.backends.wire import (Command, EncodeError, encode_material,
                                encode_program, format_commands, material_commands,
                                ordered_fragments, pack_real64, program_commands, wire_ids)
from matc.diagnostics import MatcError
from matc.ir.fragments import (IDENTITY16, NO_NODE, Alternative, Animation, Blender, BlendType, Clamp,
                     Color, Geometry, Light, LightType, Material, Matrix, Noise, NoiseType,
                     Output, Program, Ramp, RampChannel, RampPoint, RampType, Reflection, Span,
                     Texture, Transparency, View, Volume)

GOLDEN = Path(__file__).parent / "golden" / "wire"


def h(text: str) -> bytes:
    """Hex with spaces and '|' between fields, as written in the tests."""
    return bytes.fromhex(text.replace("|", " "))


# real64 values by hand, "reference" order: low 32-bit word first, each word big-endian.
R_1 = "00000000 3ff00000"
R_HALF = "00000000 3fe00000"
R_QUARTER = "00000000 3fd00000"
R_2 = "00000000 40000000"
R_1_5 = "00000000 3ff80000"
R_0 = "00000000 00000000"

# Header of an m_fragment_create for node 5: command 68 (0x44), node id u32.
N5 = "44 00000005"


def one(frag, *, order="reference", **kw) -> bytes:
    return encode_material(Material("m", {0: frag}), 5, real64_order=order, **kw)


# --------------------------------------------------------------------------- scalars

def test_color_example_from_the_brief():
    # Wire ids start at 1 (the spec's advice: 0xFFFF is "none", real ids from 1).
    got = one(Color(1.0, 0.5, 0.25))
    assert got == h(f"44 00000005 0001 00 | {R_1} | {R_HALF} | {R_QUARTER}")
    assert len(got) == 1 + 4 + 2 + 1 + 3 * 8


def test_color_big_endian_order():
    got = one(Color(1.0, 0.5, 0.25), order="big-endian")
    assert got == h("44 00000005 0001 00 | 3ff00000 00000000 | 3fe00000 00000000 | 3fd00000 00000000")


@pytest.mark.parametrize("x, ref, be", [
    (0.0, "00000000 00000000", "00000000 00000000"),
    (-0.0, "00000000 80000000", "80000000 00000000"),
    (math.inf, "00000000 7ff00000", "7ff00000 00000000"),
    (-math.inf, "00000000 fff00000", "fff00000 00000000"),
    (math.nan, "00000000 7ff80000", "7ff80000 00000000"),
    (5e-324, "00000001 00000000", "00000000 00000001"),      # smallest denormal
    (0.1, "9999999a 3fb99999", "3fb99999 9999999a"),
    (1e308, "85ebc8a0 7fe1ccf3", "7fe1ccf3 85ebc8a0"),
])
def test_real64_both_orders(x, ref, be):
    assert pack_real64(x, "reference") == h(ref)
    assert pack_real64(x, "big-endian") == h(be)
    assert one(Color(x, 0.0, 0.0)) == h(f"{N5} 0001 00 | {ref} | {R_0} | {R_0}")


def test_unknown_real64_order_is_refused():
    with pytest.raises(ValueError):
        pack_real64(1.0, "middle-endian")
    with pytest.raises(ValueError):
        one(Color(1.0, 1.0, 1.0), order="little")


# --------------------------------------------------------------------------- every layout

def test_light_layout():
    frag = Light(LightType.BACK_AMBIENT, 0.5, NO_NODE, "r", "", "abc")
    # type u8, normal_falloff real64, brdf u32, three string16
    assert one(frag) == h(f"{N5} 0001 01 | 04 | {R_HALF} | ffffffff | 7200 | 00 | 61626300")


def test_reflection_transparency_volume_view_layouts():
    assert one(Reflection(0.25)) == h(f"{N5} 0001 02 | {R_QUARTER}")
    assert one(Transparency(0.0, 1.5)) == h(f"{N5} 0001 03 | {R_0} | {R_1_5}")
    assert one(Volume(0.5, 1.0, 0.0, 2.0)) == h(f"{N5} 0001 04 | {R_HALF} | {R_1} | {R_0} | {R_2}")
    assert one(View()) == h(f"{N5} 0001 05")


def test_geometry_texture_layout():
    m = Material("m", {10: Geometry("map_u", "map_v", ""),
                       11: Texture(7, "color_r", "color_g", "color_b", False, 10)})
    assert encode_material(m, 5) == h(
        f"{N5} 0001 06 | 6d61705f7500 | 6d61705f7600 | 00"
        f"{N5} 0002 07 | 00000007 | 636f6c6f725f7200 | 636f6c6f725f6700 | 636f6c6f725f6200"
        " | 00 | 0001")


def test_noise_blender_layout():
    m = Material("m", {1: Noise(NoiseType.POINT_MINUS_ONE_TO_ONE, None),
                       2: View(),
                       3: Blender(BlendType.DIVIDE, 1, 2, None)})
    assert encode_material(m, 5) == h(
        f"{N5} 0001 08 | 03 | ffff"
        f"{N5} 0002 05"
        f"{N5} 0003 09 | 04 | 0001 | 0002 | ffff")


def test_clamp_matrix_layout():
    m = Material("m", {0: View(), 1: Clamp(True, 0.5, 1.0, 0.0, 0), 2: Matrix(IDENTITY16, None)})
    ident = " ".join(R_1 if i % 5 == 0 else R_0 for i in range(16))
    assert encode_material(m, 5) == h(
        f"{N5} 0001 05"
        f"{N5} 0002 0a | 01 | {R_HALF} | {R_1} | {R_0} | 0001"
        f"{N5} 0003 0b | {ident} | ffff")


def test_ramp_layout():
    pts = (RampPoint(0.0, 1.0, 0.5, 0.25), RampPoint(1.0, 0.0, 0.0, 2.0))
    m = Material("m", {0: View(), 1: Ramp(RampType.SMOOTH, RampChannel.BLUE, 0, pts)})
    assert encode_material(m, 5) == h(
        f"{N5} 0001 05"
        f"{N5} 0002 0c | 02 | 02 | 0001 | 02"
        f" | {R_0} {R_1} {R_HALF} {R_QUARTER} | {R_1} {R_0} {R_0} {R_2}")


def test_ramp_of_46_points_fits_one_command():
    pts = tuple(RampPoint(float(i), 0.0, 0.0, 0.0) for i in range(46))
    data = one(Ramp(RampType.LINEAR, RampChannel.RED, None, pts))
    assert len(data) == 13 + 32 * 46 <= 1496
    assert data[8:13] == h("01 00 ffff 2e")


def test_animation_alternative_output_layout():
    m = Material("m", {5: Animation("anim"), 6: Alternative(5, None),
                       7: Output("displacement", 6, 6)})
    assert encode_material(m, 5) == h(
        f"{N5} 0001 0d | 616e696d00"
        f"{N5} 0002 0e | 0001 | ffff"
        f"{N5} 0003 0f | 646973706c6163656d656e7400 | 0002 | 0002")


def test_output_without_links_writes_ffff_for_none():
    assert one(Output("color", None, None)) == h(f"{N5} 0001 0f | 636f6c6f7200 | ffff | ffff")


# --------------------------------------------------------------------------- strings

def test_string_of_15_bytes_is_sent_with_one_nul():
    got = one(Animation("abcdefghijklmno"))
    assert got == h(f"{N5} 0001 0d | 6162636465666768696a6b6c6d6e6f 00")


def test_multibyte_string_counts_bytes():
    name = "\u00e9" * 7 + "a"          # 15 bytes in UTF-8
    assert one(Animation(name)) == h(f"{N5} 0001 0d | {'c3a9' * 7}61 00")
    with pytest.raises(EncodeError) as e:
        one(Animation("\u00e9" * 8))   # 16 bytes
    assert [d.code for d in e.value.diagnostics] == ["E202"]


def test_string_of_16_bytes_is_refused():
    with pytest.raises(EncodeError) as e:
        one(Animation("abcdefghijklmnop"))
    (d,) = e.value.diagnostics
    assert d.code == "E202" and "16 bytes" in d.message and "animation with id 0: field 'label'" in d.message


def test_nul_and_unencodable_strings_are_refused():
    for bad in ("a\0b", "\ud800"):
        with pytest.raises(EncodeError) as e:
            one(Geometry(bad, "", ""))
        assert e.value.diagnostics[0].code == "E200"


# --------------------------------------------------------------------------- node_create, ids

def test_node_create_precedes_fragments():
    got = encode_material(Material("m", {0: View()}), 5, create_node=True, owner=7)
    assert got == h("0a 00000005 02 07" f"{N5} 0001 05")


def test_large_node_id():
    got = encode_material(Material("m", {0: View()}), 0xFFFFFFFE)
    assert got == h("44 fffffffe 0001 05")


@pytest.mark.parametrize("node_id, owner", [(0xFFFFFFFF, 0), (-1, 0), (2 ** 32, 0), (1, 256),
                                            (1, -1), (True, 0)])
def test_bad_node_id_or_owner_is_refused(node_id, owner):
    with pytest.raises(EncodeError) as e:
        encode_material(Material("m", {0: View()}), node_id, owner=owner)
    assert e.value.diagnostics[0].code == "E901"


def test_program_uses_consecutive_node_ids():
    p = Program((Material("a", {0: View()}), Material("b", {0: View()})))
    assert encode_program(p, 9, create_node=True) == h(
        "0a 00000009 02 00" "44 00000009 0001 05" "0a 0000000a 02 00" "44 0000000a 0001 05")
    with pytest.raises(EncodeError):
        encode_program(p, 0xFFFFFFFE)       # the second would be 0xFFFFFFFF


# --------------------------------------------------------------------------- order

def test_dependencies_go_first_and_ties_keep_material_order():
    m = Material("m", {
        30: Output("color", 20, 10),
        20: Blender(BlendType.ADD, 10, 11, None),
        10: Color(1.0, 0.0, 0.0),
        11: View(),
        12: Reflection(0.0),          # nothing links to it: still sent
    })
    # Whenever several fragments are ready, the earliest in the material goes first.
    assert [g for g, _ in ordered_fragments(m)] == [10, 11, 20, 30, 12]
    assert wire_ids(m) == {10: 1, 11: 2, 20: 3, 30: 4, 12: 5}
    data = encode_material(m, 1)
    # the blender is the third command and links to wire ids 1 and 2
    assert h("44 00000001 0003 09 01 0001 0002 ffff") in data
    assert h("44 00000001 0004 0f 636f6c6f7200 0003 0001") in data
    assert data.endswith(h(f"44 00000001 0005 02 {R_0}"))


def test_graph_already_in_order_keeps_its_order():
    m = Material("m", {1: Color(0, 0, 0), 2: View(), 3: Blender(BlendType.ADD, 2, 1), 4: Output("color", 3)})
    assert [g for g, _ in ordered_fragments(m)] == [1, 2, 3, 4]


def test_cycle_is_refused():
    m = Material("m", {1: Alternative(2, None), 2: Alternative(1, None), 3: Output("color", 1)})
    with pytest.raises(EncodeError) as e:
        encode_material(m, 1)
    assert [d.code for d in e.value.diagnostics] == ["E300"]
    assert "alternative with id 1" in e.value.diagnostics[0].message


def test_self_link_is_a_cycle():
    with pytest.raises(EncodeError) as e:
        one(Clamp(True, 0, 0, 0, 0))
    assert e.value.diagnostics[0].code == "E300"


def test_dangling_link_is_refused_with_the_fragment_span():
    sp = Span("a.vml", 3, 5, 3, 9)
    m = Material("m", {1: Output("color", 99, span=sp)})
    with pytest.raises(EncodeError) as e:
        encode_material(m, 1)
    (d,) = e.value.diagnostics
    assert d.code == "E206" and d.span == sp and "99" in d.message


# --------------------------------------------------------------------------- refusals

@pytest.mark.parametrize("frag, code", [
    (Light(9), "E201"),
    (Noise(4), "E201"),
    (Blender(5), "E201"),
    (Ramp(3, RampChannel.RED, None, (RampPoint(0, 0, 0, 0),)), "E201"),
    (Ramp(RampType.LINEAR, 3, None, (RampPoint(0, 0, 0, 0),)), "E201"),
    (Light(RampType.LINEAR), "E200"),               # an enum of the wrong kind
    (Color("1", 0, 0), "E200"),
    (Color(True, 0, 0), "E200"),
    (Clamp(2, 0, 0, 0), "E200"),
    (Texture(-1), "E200"),
    (Texture(2 ** 32), "E200"),
    (Matrix((1.0,) * 15), "E200"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None, ()), "E205"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None,
          tuple(RampPoint(float(i), 0, 0, 0) for i in range(47))), "E204"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None,
          (RampPoint(0.0, 0, 0, 0), RampPoint(0.0, 1, 1, 1))), "E203"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None,
          (RampPoint(0.0, 0, 0, 0), RampPoint(math.nan, 1, 1, 1))), "E208"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None, (RampPoint(math.nan, 0, 0, 0),)), "E208"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None, (RampPoint(-math.inf, 0, 0, 0),)), "E208"),
    (Ramp(RampType.LINEAR, RampChannel.RED, None, (RampPoint(1e17, 0, 0, 0),)), "E208"),
])
def test_unsendable_fields_are_refused(frag, code):
    with pytest.raises(EncodeError) as e:
        one(frag)
    assert [d.code for d in e.value.diagnostics] == [code]


def test_plain_ints_for_enums_and_floats_are_sent():
    assert one(Noise(3, None)) == h(f"{N5} 0001 08 03 ffff")
    assert one(Color(1, 0, 2)) == h(f"{N5} 0001 00 | {R_1} | {R_0} | {R_2}")


def test_infinite_ramp_positions_are_increasing():
    # -inf cannot come first (the sender would drop the point): E208, above
    pts = (RampPoint(-1.0, 0, 0, 0), RampPoint(-0.0, 0, 0, 0), RampPoint(math.inf, 0, 0, 0))
    data = one(Ramp(RampType.SQUARE, RampChannel.GREEN, None, pts))
    assert data[8:13] == h("00 01 ffff 03")
    assert data[13:21] == h("00000000 bff00000") and data[45:53] == h("00000000 80000000")
    assert data[77:85] == h("00000000 7ff00000")


def test_all_problems_are_reported_at_once():
    m = Material("m", {1: Animation("x" * 20), 2: Output("color", 7), 3: Noise(9)})
    with pytest.raises(EncodeError) as e:
        encode_material(m, 1)
    assert sorted(d.code for d in e.value.diagnostics) == ["E201", "E202", "E206"]
    assert isinstance(e.value, ValueError) and isinstance(e.value, MatcError)
    assert writable_problems(m) == list(e.value.diagnostics)


def test_too_many_fragments():
    m = Material("m", {i: View() for i in range(0xFFFF)})
    assert [d.code for d in writable_problems(m)] == ["E209"]


def test_check_material_is_empty_for_sendable():
    assert writable_problems(Material("m", {0: Output("color", None)})) == []


# --------------------------------------------------------------------------- golden dumps

def golden_programs():
    gray = Material("gray", {1: Color(0.5, 0.5, 0.5), 2: Output("color", 1, 1)})
    textured = Material("textured", {
        1: Geometry("map_u", "map_v", ""),
        2: Texture(42, "color_r", "color_g", "color_b", True, 1),
        3: Light(LightType.DIRECT_AND_AMBIENT, 0.0, NO_NODE, "", "", ""),
        4: Blender(BlendType.MULTIPLY, 2, 3, None),
        5: Reflection(0.1),
        6: Color(0.2, 0.2, 0.2),
        7: Blender(BlendType.FADE, 5, 4, 6),
        8: Output("color", 7, None),
    })
    ramp = Material("ramp", {
        10: Output("color", 14, None),
        11: View(),
        12: Matrix((0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                    0.0, 0.0, 0.0, 1.0), 11),
        13: Ramp(RampType.SMOOTH, RampChannel.BLUE, 12,
                 (RampPoint(-1.0, 0.0, 0.0, 0.2), RampPoint(0.0, 0.1, 0.3, 0.9),
                  RampPoint(1.0, 1.0, 1.0, 1.0))),
        14: Alternative(13, 15),
        15: Clamp(False, 0.0, 0.0, 0.0, 16),
        16: Noise(NoiseType.PERLIN_MINUS_ONE_TO_ONE, 11),
        17: Animation("wobble"),
        18: Volume(0.0, 0.5, 0.5, 1.0),
        19: Transparency(0.0, 1.33),
        20: Output("displacement", 16, None),
    })
    extremes = Material("extremes", {
        1: Color(math.nan, math.inf, -math.inf),
        2: Color(-0.0, 5e-324, 1.7976931348623157e308),
        3: Blender(BlendType.DIVIDE, 1, 2, None),
        4: Output("audio", 3, 3),
    })
    return {
        "gray": (Program((gray,)), dict(first_node_id=5)),
        "gray_big_endian": (Program((gray,)), dict(first_node_id=5, real64_order="big-endian")),
        "textured": (Program((textured,)), dict(first_node_id=1, create_node=True)),
        "ramp": (Program((ramp,)), dict(first_node_id=3)),
        "extremes": (Program((extremes,)), dict(first_node_id=1)),
        "program": (Program((gray, extremes)), dict(first_node_id=100, create_node=True, owner=1)),
    }


def golden_text(program, kw) -> str:
    per_material = program_commands(program, **kw)
    order = kw.get("real64_order", "reference")
    lines = [f"# matc wire golden: real64 order {order}; one command per line, fields apart"]
    for m, cmds in zip(program.materials, per_material):
        lines.append(f"# material {m.name!r}")
        lines.append(format_commands(cmds).rstrip("\n"))
    return "\n".join(lines) + "\n"


def parse_dump(text: str) -> bytes:
    return b"".join(h(line.split("#", 1)[0]) for line in text.splitlines())


@pytest.mark.parametrize("name", sorted(golden_programs()))
def test_golden(name):
    program, kw = golden_programs()[name]
    text = golden_text(program, kw)
    path = GOLDEN / f"{name}.hex"
    if os.environ.get("MATC_UPDATE_GOLDEN") == "1":
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    assert path.read_text() == text, f"{path} differs; MATC_UPDATE_GOLDEN=1 rewrites it"
    assert parse_dump(text) == encode_program(program, **kw)


def test_golden_gray_by_hand():
    # The plain-gray example of the published text, checked byte by byte.
    text = (GOLDEN / "gray.hex").read_text()
    assert parse_dump(text) == h(
        f"{N5} 0001 00 | {R_HALF} | {R_HALF} | {R_HALF}"
        f"{N5} 0002 0f | 636f6c6f7200 | 0001 | 0001")


def test_format_commands_shape():
    text = format_commands([Command((b"\x0a", b"\x00\x00\x00\x05"), "node_create")])
    assert text == "0a 00000005  # node_create\n"


def test_command_comments_name_fields():
    cmds = material_commands(Material("m", {1: View(), 2: Output("color", 1)}), 5)
    assert cmds[1].comment == "#2 output label='color' front=#1 back=none"


def test_color_for_node_5_fragment_0_by_hand():
    # The example, byte by byte from wire-format.md: command 68, node id
    # u32, frag id u16 = 0, type u8 = 0 (color), then three real64 in the
    # reference order (low 32-bit word first, each word big-endian).
    from matc.backends.wire import fragment_create
    got = fragment_create(5, 0, Color(1.0, 0.5, 0.25))
    assert got == bytes([0x44, 0, 0, 0, 5, 0, 0, 0,
                         0, 0, 0, 0, 0x3F, 0xF0, 0, 0,
                         0, 0, 0, 0, 0x3F, 0xE0, 0, 0,
                         0, 0, 0, 0, 0x3F, 0xD0, 0, 0])


def test_fragment_create_links_are_wire_ids():
    from matc.backends.wire import fragment_create
    from matc.ir.fragments import Blender, BlendType
    got = fragment_create(1, 3, Blender(BlendType.ADD, 0, 1, None))
    assert got == h("44 00000001 0003 09 | 01 | 0000 | 0001 | ffff")
