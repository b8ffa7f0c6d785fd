"""Colour management end to end: #rrggbb literals are sRGB-encoded and read
as linear values (rgb() is linear, linear(#rrggbb) keeps the digits linear),
decompiled sources write colours back exactly, colour maps are sRGB in integer
files and linear in float files, data maps linear everywhere, and every file
says so in the attributes OpenImageIO and engines read."""
from __future__ import annotations

import json
import os
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from cli_support import matc
from matc.backends.decompile import color_text, decompile
from matc.frontend.format import format_source
from matc.frontend.loader import load_source
from matc.ir import fragments as ir
from matc.ir.graph import same_graph
from matc.passes import run_pipeline
from matc.engines.bands import BakeSettings, bake_array
from matc.run.set_baker import bake_to_file
from matc.imageio.files import REC709_CHROMATICITIES
from matc.imageio.read import srgb_to_linear
from matc.run.preview import srgb_bytes
from matc.srgb import hex_levels, hex_to_linear, srgb_decode, srgb_decode_array, srgb_encode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MARBLE = os.path.join(ROOT, "matc", "data", "stdlib_materials", "marble.mat")


def colour_of(text: str, side: str = "front") -> tuple:
    loaded = load_source(f"material m {{ output color({side}: {text}) }}", "m.mat")
    assert not loaded.diagnostics, loaded.diagnostics
    m = loaded.materials[0]
    out = next(f for f in m.fragments.values() if isinstance(f, ir.Output))
    return m.fragments[getattr(out, side)].rgb


# --------------------------------------------------------------------------- the language


def test_hex_is_srgb_decoded_to_linear():
    r, g, b = colour_of("#6b3a1e")
    assert (r, g, b) == hex_to_linear("6b3a1e")
    assert abs(r - 0.147027) < 1e-6 and abs(g - 0.042311) < 1e-6 and abs(b - 0.012983) < 1e-6
    assert colour_of("#000000") == (0.0, 0.0, 0.0) and colour_of("#FFFFFF") == (1.0, 1.0, 1.0)
    assert colour_of("#0a0a0a")[0] == 10 / 255 / 12.92         # the linear toe of the curve


def test_every_hex_level_encodes_back_to_itself_and_the_table_rises():
    levels = hex_levels()
    assert all(a < b for a, b in zip(levels, levels[1:]))
    back = np.floor(srgb_encode(np.array(levels)) * 255 + 0.5)
    assert np.array_equal(back, np.arange(256))


def test_the_srgb_curve_is_written_once_and_its_forms_agree():
    # matc.srgb holds the curve's constants; no other module spells them out
    pattern = re.compile(r"0\.04045|0\.0031308|12\.92|1\.055")
    spelt = sorted(str(p.relative_to(ROOT)) for p in Path(ROOT, "matc").rglob("*.py")
                   if p.name != "srgb.py" and pattern.search(p.read_text(encoding="utf-8")))
    assert spelt == []
    levels = np.arange(256) / 255.0
    scalar = np.array([srgb_decode(c) for c in levels])
    array = srgb_decode_array(levels)
    exact = np.array(hex_levels())
    assert np.allclose(scalar, exact, rtol=1e-14, atol=0) and np.allclose(array, exact, rtol=1e-14, atol=0)
    assert np.allclose(srgb_to_linear(levels.astype(np.float32)), exact, rtol=2 ** -22, atol=1e-30)
    assert np.array_equal(srgb_bytes(exact), np.arange(256))


def test_rgb_and_numbers_stay_linear_and_linear_hex_keeps_the_digits():
    assert colour_of("rgb(0.5, 0.25, 1)") == (0.5, 0.25, 1.0)
    assert colour_of("0.5") == (0.5, 0.5, 0.5)
    assert colour_of("linear(#ff8000)") == (1.0, 128 / 255, 0.0)
    assert colour_of("linear(color: (#808080))") == (128 / 255,) * 3


def test_linear_takes_only_a_hex_literal():
    loaded = load_source("material m { output color(front: linear(rgb(1, 0, 0))) }", "m.mat")
    assert [d.code for d in loaded.diagnostics] == ["E107"]
    assert "#rrggbb" in loaded.diagnostics[0].message


def test_hex_colours_are_constants_where_constants_are_needed():
    loaded = load_source("material m { output color(front: clamp(geometry(\"u\"), #000000, linear(#808080))) }",
                         "m.mat")
    assert not loaded.diagnostics, loaded.diagnostics


def test_decompile_writes_each_colour_in_the_form_that_reads_back_exactly():
    assert color_text(hex_to_linear("6b3a1e"), True) == "#6b3a1e"
    assert color_text((1.0, 128 / 255, 0.0), True) == "linear(#ff8000)"
    assert color_text((0.1, 0.2, 0.3), True) == "rgb(0.1, 0.2, 0.3)"
    assert color_text((1.0, 0.0, 0.0), True) == "#ff0000"      # 0 and 1 are both


@pytest.mark.parametrize("literal", ["#6b3a1e", "linear(#6b3a1e)", "rgb(0.1, 0.2, 0.3)", "#ABCDEF",
                                     "linear(#00ff80)"])
def test_colours_round_trip_through_decompile(literal):
    text = (f"material m {{ c = {literal}\n output color(front: c * geometry(\"u\", \"v\", \"\"), "
            f"back: ramp(geometry(\"u\")) {{ 0: {literal}  1: #ffffff }}) }}\n")
    (m,) = load_source(text, "m.mat").materials
    m, _ = run_pipeline(m, optimise=False)
    d = decompile([m])
    assert d.diagnostics == []
    (back,) = load_source(d.text, "back.mat").materials
    back, _ = run_pipeline(back, optimise=False)
    assert same_graph(m, back), d.text


def test_fmt_keeps_hex_and_linear_hex_as_written():
    src = "material m {\n    output color(front: linear(#AbCdEf) * #6B3A1E)\n}\n"
    assert format_source(src, "m.mat") == src


def test_pygments_colours_linear_as_a_builtin_and_the_hex_as_a_number():
    from pygments.token import Name, Number
    from matc.editors.pygments_lexer import MatcLexer
    tokens = [(t, v) for t, v in MatcLexer().get_tokens("linear(#6b3a1e)") if v.strip()]
    assert tokens[0] == (Name.Builtin, "linear") and (Number.Hex, "#6b3a1e") in tokens


def test_the_issue_example_bakes_to_its_own_hex():
    """#6b3a1e used to bake to #ad8360 (rust as salmon pink)."""
    (m,) = load_source("material m { output color(#6b3a1e) }", "m.mat").materials
    for bits, top in ((8, 255), (16, 65535)):
        px = bake_to_png_values(m, bits)
        want = [int(x, 16) for x in ("6b", "3a", "1e")]
        got = px[0, 0].astype(np.float64) * 255 / top
        assert np.allclose(got, want, atol=0.01), (bits, got)


def bake_to_png_values(m, bits):
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "c.png")
        bake_to_file(m, BakeSettings(width=2, height=2, bits=bits), out)
        inp = oiio.ImageInput.open(out)
        px = inp.read_image(0, 0, 0, 3, f"uint{bits}")
        inp.close()
    return px


# --------------------------------------------------------------------------- files


def png_chunks(path) -> dict:
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, i = {}, 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kind, body = data[i + 4:i + 8].decode("ascii"), data[i + 8:i + 8 + n]
        (crc,) = struct.unpack(">I", data[i + 8 + n:i + 12 + n])
        assert crc == zlib.crc32(data[i + 4:i + 8 + n])
        chunks.setdefault(kind, []).append(body)
        i += 12 + n
    return chunks


def spec_of(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    inp.close()
    return spec


def resolved(name: str) -> str:
    return oiio.ColorConfig().resolve(name)


def bake(tmp_path, name, output="color", **kw):
    (m,) = load_source(open(MARBLE).read(), MARBLE).materials
    out = tmp_path / name
    bake_to_file(m, BakeSettings(label=output, width=16, height=16, **kw), str(out))
    return out


@pytest.mark.parametrize("bits", [8, 16])
def test_colour_png_has_an_srgb_chunk_and_reads_back_as_srgb(tmp_path, bits):
    out = bake(tmp_path, "c.png", bits=bits)
    chunks = png_chunks(out)
    assert "sRGB" in chunks and len(chunks["sRGB"][0]) == 1
    assert struct.unpack(">I", chunks["gAMA"][0]) == (45455,)   # 1/2.2, as the PNG spec pairs with sRGB
    assert chunks["IHDR"][0][8] == bits                          # bit depth
    spec = spec_of(out)
    assert resolved(spec.get_string_attribute("oiio:ColorSpace")) == "sRGB Encoded Rec.709 (sRGB)"
    assert spec.get_string_attribute("matc:role") == "color"


@pytest.mark.parametrize("bits", [8, 16])
def test_data_png_has_gamma_one_and_no_srgb_chunk(tmp_path, bits):
    out = bake(tmp_path, "h.png", output="displacement", bits=bits)
    chunks = png_chunks(out)
    assert "sRGB" not in chunks and "iCCP" not in chunks
    assert [struct.unpack(">I", g) for g in chunks["gAMA"]] == [(100000,)]   # gamma 1.0: linear
    spec = spec_of(out)
    assert resolved(spec.get_string_attribute("oiio:ColorSpace")) == "Linear Rec.709 (sRGB)"
    assert spec.get_string_attribute("matc:role") == "data"


def test_data_png_holds_the_linear_values(tmp_path):
    out = bake(tmp_path, "h.png", output="displacement", bits=16)
    inp = oiio.ImageInput.open(str(out))
    got = inp.read_image(0, 0, 0, 1, "uint16").astype(np.float64)
    inp.close()
    (m,) = load_source(open(MARBLE).read(), MARBLE).materials
    want = bake_array(m, BakeSettings(label="displacement", width=16, height=16)).astype(np.float64)
    assert np.array_equal(got, np.floor(np.clip(want, 0, 1) * 65535 + 0.5))


@pytest.mark.parametrize("name, kw", [("c.exr", {}), ("c.exr", {"pixel_type": "float"}), ("m.exr", {"mipmap": True})])
def test_colour_exr_is_linear_rec709_with_chromaticities(tmp_path, name, kw):
    spec = spec_of(bake(tmp_path, name, **kw))
    assert resolved(spec.get_string_attribute("oiio:ColorSpace")) == "Linear Rec.709 (sRGB)"
    assert np.allclose(spec.getattribute("chromaticities"), REC709_CHROMATICITIES)
    assert spec.get_string_attribute("matc:role") == "color"


def test_colour_exr_holds_linear_values(tmp_path):
    out = bake(tmp_path, "c.exr", pixel_type="float")
    inp = oiio.ImageInput.open(str(out))
    px = inp.read_image(0, 0, 0, 3, "float")
    inp.close()
    (m,) = load_source(open(MARBLE).read(), MARBLE).materials
    assert np.array_equal(px, bake_array(m, BakeSettings(width=16, height=16)))


@pytest.mark.parametrize("name, kw", [("h.exr", {}), ("h.tx", {}), ("h.exr", {"mipmap": True})])
def test_data_exr_and_texture_say_raw(tmp_path, name, kw):
    out = bake(tmp_path, name, output="displacement", **kw)
    spec = spec_of(out)
    if name.endswith(".exr"):
        assert resolved(spec.get_string_attribute("oiio:ColorSpace")) == "Raw"
        assert np.allclose(spec.getattribute("chromaticities"), REC709_CHROMATICITIES)
    else:
        said = json.loads(spec.get_string_attribute("ImageDescription"))
        assert said["oiio:ColorSpace"] == "Raw" and said["matc:role"] == "data"


def test_tiff_says_its_colour_space_and_keeps_the_bake_attributes(tmp_path):
    spec = spec_of(bake(tmp_path, "c.tif"))
    assert resolved(spec.get_string_attribute("oiio:ColorSpace")) == "sRGB Encoded Rec.709 (sRGB)"
    said = json.loads(spec.get_string_attribute("ImageDescription"))
    assert said["oiio:ColorSpace"] == "srgb_rec709_scene" and said["matc:material"] == "marble"
    assert json.loads(said["matc:settings"])["width"] == 16
    spec = spec_of(bake(tmp_path, "f.tif", pixel_type="float"))
    said = json.loads(spec.get_string_attribute("ImageDescription"))
    assert resolved(said["oiio:ColorSpace"]) == "Linear Rec.709 (sRGB)" and said["matc:role"] == "color"


def test_colour_tiff_16_bit_is_srgb_encoded(tmp_path):
    (m,) = load_source("material m { output color(#6b3a1e) }", "m.mat").materials
    out = tmp_path / "c.tif"
    bake_to_file(m, BakeSettings(width=1, height=1), str(out))
    inp = oiio.ImageInput.open(str(out))
    px = inp.read_image(0, 0, 0, 3, "uint16")
    inp.close()
    assert np.allclose(px[0, 0] / 65535 * 255, [0x6B, 0x3A, 0x1E], atol=0.01)


def test_cli_bake_writes_the_colour_space(tmp_path):
    out = tmp_path / "c.png"
    r = matc("bake", MARBLE, "-o", str(out), "--size", "4", text=True)
    assert r.returncode == 0, r.output
    assert "sRGB" in png_chunks(out)


# --------------------------------------------------------------------------- the language server

LSP_TEXT = ('material m { # #ffffff is a comment\n  c = "#00ff00"\n'
            '  output color(front: #6b3a1e * linear( #808080))\n}\n')


def test_lsp_swatches_are_the_literals_in_srgb():
    pytest.importorskip("pygls")
    from matc.lsp import features as F
    got = F.document_colors(LSP_TEXT)
    assert [(c.range.start.line, c.range.start.character, c.range.end.character) for c in got] == \
        [(2, 22, 29), (2, 40, 47)]                              # neither the comment nor the string
    assert (got[0].color.red, got[0].color.green, got[0].color.blue) == (0x6B / 255, 0x3A / 255, 0x1E / 255)
    # linear(#808080) is 128/255 linear, shown as the sRGB colour that is
    assert abs(got[1].color.red - srgb_encode(np.array(128 / 255))) < 1e-12


def test_lsp_colour_presentation_writes_the_literal_back():
    pytest.importorskip("pygls")
    from lsprotocol import types as T
    from matc.lsp import features as F
    hexes = F.document_colors(LSP_TEXT)
    for c in hexes:                                             # the swatch's own colour: the same text
        (p,) = F.color_presentations(LSP_TEXT, c.range, c.color)
        line = LSP_TEXT.split("\n")[c.range.start.line]
        assert p.text_edit.new_text == line[c.range.start.character:c.range.end.character]
    (p,) = F.color_presentations(LSP_TEXT, hexes[0].range, T.Color(0.5, 0.25, 1.0, 1.0))
    assert p.label == "#8040ff"
    (p,) = F.color_presentations(LSP_TEXT, hexes[1].range, T.Color(1.0, 0.5, 0.0, 1.0))
    assert p.label == "#ff3700"                                 # inside linear(): the linear digits


def test_lsp_server_offers_the_colour_features():
    pytest.importorskip("pygls")
    from matc.lsp.server import server
    assert {"textDocument/documentColor", "textDocument/colorPresentation"} <= set(server.protocol.fm.features)


# --------------------------------------------------------------------------- the stdlib


def test_lod_fallback_looks_like_its_texture_from_afar(tmp_path):
    """lod's #8a8278 was picked as linear values to match the stone bitmap; as
    sRGB it is #c2bdb6, and path B still looks like path A from afar."""
    from matc.compiler import compile_paths
    from matc.ir.context import BakeContext
    from matc.run.runs import source_bitmaps
    lod = os.path.join(ROOT, "matc", "data", "stdlib_materials", "lod.mat")
    (m,) = compile_paths([lod]).program.materials
    bitmaps = source_bitmaps(lod, None, [m])
    means = {}
    for path in ("a", "b"):
        ctx = BakeContext(bitmaps=bitmaps, alternative=path)
        means[path] = bake_array(m, BakeSettings(width=64, height=64, precision="float64"), ctx).mean(axis=(0, 1))
    assert np.all(np.abs(means["b"] / means["a"] - 1) < 0.15), means
