"""Image formats of a bake: PNG 8/16-bit, EXR half/float with its compressions,
TIFF 8/16-bit and float, tiled mip-mapped EXR and .tx; combinations that make
no sense are usage errors (exit 2), never ignored."""
from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest

from cli_support import matc
from matc.diagnostics import MatcError
from matc.frontend.loader import load_source
from matc.engines.bands import BakeSettings, bake_array
from matc.run.set_baker import bake_to_file
from matc.imageio.files import choose_encoding, file_kind

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MARBLE = os.path.join(ROOT, "matc", "data", "stdlib_materials", "marble.mat")


def marble():
    with open(MARBLE) as f:
        return load_source(f.read(), MARBLE).materials[0]


def read(path, subimage=0, miplevel=0):
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    assert inp.seek_subimage(subimage, miplevel)
    spec = inp.spec()
    px = inp.read_image(subimage, miplevel, 0, spec.nchannels, "float")
    fmt = inp.format_name()
    levels = 0
    while inp.seek_subimage(0, levels):
        levels += 1
    inp.close()
    return spec, px, fmt, levels


@pytest.mark.parametrize("name, settings, want_format, want_type", [
    ("a.png", {}, "png", "uint8"),
    ("a.png", {"bits": 16}, "png", "uint16"),
    ("a.tif", {}, "tiff", "uint16"),
    ("a.tiff", {"bits": 8}, "tiff", "uint8"),
    ("a.tif", {"pixel_type": "float"}, "tiff", "float"),
    ("a.exr", {}, "openexr", "half"),
    ("a.exr", {"pixel_type": "float"}, "openexr", "float"),
])
def test_each_format_writes_its_pixel_type(tmp_path, name, settings, want_format, want_type):
    out = tmp_path / name
    bake_to_file(marble(), BakeSettings(width=24, height=16, **settings), str(out))
    spec, px, fmt, levels = read(out)
    assert (fmt, str(spec.format), spec.width, spec.height, levels) == (want_format, want_type, 24, 16, 1)
    assert spec.tile_width == 0                                 # scanlines


@pytest.mark.parametrize("compression", ["zip", "piz", "dwaa", "none"])
def test_exr_compression_is_what_was_asked(tmp_path, compression):
    out = tmp_path / "c.exr"
    s = BakeSettings(width=32, height=32, compression=compression)
    bake_to_file(marble(), s, str(out))
    spec, px, _, _ = read(out)
    assert spec.get_string_attribute("compression") == compression
    want = bake_array(marble(), s).astype(np.float16).astype(np.float32)
    if compression == "dwaa":                                   # lossy, but close
        assert np.abs(px - want).max() < 0.05
    else:
        assert np.array_equal(px, want)


def test_exr_default_is_zip_and_the_compressions_make_different_files(tmp_path):
    files = {}
    for c in (None, "zip", "piz", "none"):
        out = tmp_path / f"{c}.exr"
        bake_to_file(marble(), BakeSettings(width=32, height=32, compression=c), str(out))
        files[c] = out.read_bytes()
    assert read(tmp_path / "None.exr")[0].get_string_attribute("compression") == "zip"
    assert len({len(files["zip"]), len(files["piz"]), len(files["none"])}) == 3


def test_sixteen_bit_png_height_has_many_levels_where_eight_bit_has_four(tmp_path):
    """The issue's finding: marble's height (0 to 0.02) in an 8-bit PNG has 4
    grey levels; 16-bit keeps hundreds."""
    counts = {}
    for bits in (8, 16):
        out = tmp_path / f"h{bits}.png"
        bake_to_file(marble(), BakeSettings(label="displacement", width=128, height=128, bits=bits), str(out))
        spec, px, _, _ = read(out)
        assert str(spec.format) == f"uint{bits}" and spec.nchannels == 1
        counts[bits] = len(np.unique(px))
    assert counts[8] <= 6 and counts[16] > 50 * counts[8]


def test_sixteen_bit_values_are_the_rounded_linear_height(tmp_path):
    out = tmp_path / "h.tif"
    s = BakeSettings(label="displacement", width=16, height=16)
    bake_to_file(marble(), s, str(out))
    inp = oiio.ImageInput.open(str(out))
    got = inp.read_image(0, 0, 0, 1, "uint16")
    inp.close()
    want = np.floor(np.clip(bake_array(marble(), s).astype(np.float64), 0, 1) * 65535 + 0.5)
    assert np.array_equal(got.astype(np.float64), want)


@pytest.mark.parametrize("name, settings, want_format, want_type", [
    ("t.exr", {"mipmap": True}, "openexr", "half"),
    ("t.exr", {"mipmap": True, "pixel_type": "float", "compression": "piz"}, "openexr", "float"),
    ("t.tx", {}, "tiff", "half"),
    ("t.tx", {"pixel_type": "float"}, "tiff", "float"),
])
def test_textures_are_tiled_and_mip_mapped(tmp_path, name, settings, want_format, want_type):
    out = tmp_path / name
    s = BakeSettings(width=64, height=32, **settings)
    bake_to_file(marble(), s, str(out), source_sha256="cd" * 32)
    spec, px, fmt, levels = read(out)
    assert (fmt, str(spec.format)) == (want_format, want_type)
    assert spec.tile_width > 0 and spec.tile_height > 0
    assert levels == 7                                          # 64x32 down to 1x1
    top = bake_array(marble(), s)
    assert np.allclose(px, top, atol=1e-3)                      # level 0 is the bake
    small, px1, _, _ = read(out, miplevel=1)
    assert (small.width, small.height) == (32, 16)
    box = top.reshape(16, 2, 32, 2, 3).mean(axis=(1, 3))
    assert np.allclose(px1, box, atol=2e-3)                     # a box filter
    assert os.listdir(tmp_path) == [name]                       # written through a temporary file


def test_a_texture_is_deterministic_and_keeps_the_bake_metadata(tmp_path):
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    for out in (a, b):
        bake_to_file(marble(), BakeSettings(width=32, height=32, mipmap=True), str(out), source_sha256="ab" * 32)
    assert a.read_bytes() == b.read_bytes()
    spec = read(a)[0]
    assert spec.get_string_attribute("matc:source_sha256") == "ab" * 32
    assert spec.get_string_attribute("matc:material") == "marble"


@pytest.mark.parametrize("kind, asked, words", [
    ("png", {"pixel_type": "float"}, "--pixel-type float does not apply to .png"),
    ("png", {"pixel_type": "half"}, "--pixel-type half does not apply to .png"),
    ("png", {"compression": "zip"}, "--compression zip does not apply to .png"),
    ("png", {"bits": 12}, "--bits 12 is not one a .png file takes (8, 16)"),
    ("png", {"mipmap": True}, "--mipmap does not apply to .png"),
    ("exr", {"bits": 16}, "--bits 16 does not apply to .exr"),
    ("tiff", {"pixel_type": "half"}, "--pixel-type half is not one a .tiff file takes (float)"),
    ("tiff", {"compression": "dwaa"}, "--compression dwaa is not one a .tiff file takes (zip, none)"),
    ("tiff", {"bits": 16, "pixel_type": "float"}, "contradict"),
    ("tiff", {"mipmap": True}, "--mipmap does not apply to .tiff"),
    ("tx", {"bits": 8}, "--bits 8 does not apply to .tx"),
    ("tx", {"compression": "piz"}, "--compression piz is not one a .tx file takes"),
])
def test_combinations_that_make_no_sense_are_usage_errors(kind, asked, words):
    with pytest.raises(MatcError) as e:
        choose_encoding(kind, "color", **asked)
    d = e.value.diagnostics
    assert [x.code for x in d] == ["E901"] and words in d[0].message


def test_every_problem_of_one_request_is_reported():
    with pytest.raises(MatcError) as e:
        choose_encoding("png", "data", pixel_type="float", compression="piz")
    assert len(e.value.diagnostics) == 2


def test_defaults_of_each_kind():
    got = {k: choose_encoding(k, "color") for k in ("png", "tiff", "exr", "tx")}
    assert {k: (e.pixel_type, e.compression, e.mipmap) for k, e in got.items()} == {
        "png": ("uint8", None, False), "tiff": ("uint16", "zip", False),
        "exr": ("half", "zip", False), "tx": ("half", "zip", True)}


def test_file_kinds_by_extension():
    assert [file_kind(p) for p in ("a.EXR", "b.png", "c.tif", "d.TIFF", "e.tx", "f.KTX2")] == \
        ["exr", "png", "tiff", "tiff", "tx", "ktx2"]
    with pytest.raises(MatcError) as e:
        file_kind("x.jpg")
    assert ".tx" in e.value.diagnostics[0].message


# --------------------------------------------------------------------------- CLI


def run(*args):
    return matc(*args, text=True)


@pytest.mark.parametrize("out, options", [
    ("a.png", ["--pixel-type", "float"]),
    ("a.png", ["--compression", "zip"]),
    ("a.exr", ["--bits", "16"]),
    ("a.jpg", []),
    ("a.png", ["--format", "half"]),            # the old spelling of --pixel-type is checked alike
    ("a.tif", ["--compression", "piz"]),
    ("a.png", ["--mipmap"]),
])
def test_cli_refuses_nonsense_with_exit_2_and_writes_nothing(tmp_path, out, options):
    r = run("bake", MARBLE, "-o", str(tmp_path / out), "--size", "8", *options)
    assert r.returncode == 2 and "E901" in r.output
    assert "Traceback" not in r.output and os.listdir(tmp_path) == []


def test_cli_writes_what_the_options_ask(tmp_path):
    out = tmp_path / "h.tif"
    r = run("bake", MARBLE, "-o", str(out), "--size", "8", "--label", "displacement", "--bits", "8")
    assert r.returncode == 0, r.output
    assert str(read(out)[0].format) == "uint8"
    out = tmp_path / "m.exr"
    r = run("bake", MARBLE, "-o", str(out), "--size", "16", "--mipmap", "--compression", "piz",
            "--format", "float")
    assert r.returncode == 0, r.output
    spec, _, _, levels = read(out)
    assert (str(spec.format), spec.get_string_attribute("compression"), levels) == ("float", "piz", 5)


def test_cli_help_names_the_format_options():
    r = run("bake", "--help")
    for word in ("--bits", "--compression", "--pixel-type", "--mipmap", ".tif", ".tx", "dwaa"):
        assert word in r.output


def test_a_manifest_format_applies_to_the_files_that_have_one():
    """matc build's one `format` key (the EXR pixel type) is not a PNG's."""
    from matc.build.local import bake_request
    from matc.build.manifest import Target
    from matc.build.record import bake_command
    for out, want in (("a.png", None), ("a.exr", "float"), ("a.tif", "float"), ("a.jpg", None)):
        t = Target(out, "m.mat", None, "color", 8, 8, (("format", "float"),))
        settings, _ = bake_request(t, ROOT)
        assert settings.pixel_type == want
        assert ("--pixel-type float" in bake_command(t)) == (want is not None)


def box_levels(px):
    """Every level below ``px`` as the streamed writer makes it: each the 2 x 2
    mean of the one above, rounded down in size, the last row and column of
    an odd size the mean of three."""
    def halve(a, axis):
        n = a.shape[axis]
        m = max(1, n // 2)
        cuts = [2 * i for i in range(m)] + [n]
        return np.stack([np.take(a, range(cuts[i], cuts[i + 1]), axis=axis).mean(axis=axis)
                         for i in range(m)], axis=axis)
    levels = []
    while px.shape[:2] != (1, 1):
        px = halve(halve(px, 0), 1)
        levels.append(px)
    return levels


@pytest.mark.parametrize("name, size", [("o.tx", (37, 21)), ("o.exr", (20, 9)), ("p.tx", (130, 70))])
def test_a_texture_is_written_in_bands_with_box_filtered_levels(tmp_path, name, size):
    out = tmp_path / name
    s = BakeSettings(width=size[0], height=size[1], pixel_type="float", mipmap=True)
    bake_to_file(marble(), s, str(out), band_points=size[0] * 3)        # bands of 3 rows: no strip is whole
    top = bake_array(marble(), s)
    want = box_levels(top.astype(np.float64))
    spec, px, _, levels = read(out)
    assert levels == len(want) + 1 and np.array_equal(px, top)
    assert (spec.tile_width, spec.tile_height) == (64, 64)
    assert spec.get_string_attribute("textureformat") == "Plain Texture"
    assert spec.get_string_attribute("wrapmodes") == "black,black"
    for k, level in enumerate(want, start=1):
        got_spec, got, _, _ = read(out, miplevel=k)
        assert got.shape == level.shape and np.allclose(got, level, rtol=1e-5, atol=1e-6), k


@pytest.mark.slow
def test_a_texture_is_made_in_bands_not_whole(tmp_path):
    """OpenImageIO's make_texture held about 30 bytes a pixel (120 MiB above
    the start at 2048², 2 GiB at 8192²): the levels are made as bands come."""
    import sys
    sys.path.insert(0, os.path.join(ROOT, "bench"))
    from bench_memory import child
    src = tmp_path / "u.mat"
    src.write_text('material u { output color(geometry("map_u", "map_v", "")) }')
    peaks = {}
    for n in (16, 2048):
        rc, peaks[n], last = child(["bake", str(src), "-o", str(tmp_path / f"{n}.tx"), "--size", str(n),
                                    "--samples", "1", "--engine", "numpy"])
        assert rc == 0, last
    assert read(tmp_path / "2048.tx")[3] == 12
    assert peaks[2048] - peaks[16] < 40 << 20, peaks


@pytest.mark.parametrize("name", ["x.tx", "x.exr"])
def test_a_texture_whose_bake_fails_leaves_no_file(tmp_path, name):
    s = BakeSettings(width=32, height=32, mipmap=True)

    def bands():
        yield 0, 8, bake_array(marble(), BakeSettings(width=32, height=8))
        raise MatcError([])
    with pytest.raises(MatcError):
        bake_to_file(marble(), s, str(tmp_path / name), bands=("numpy", "numpy", bands()))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("name", ["r.tx", "r.exr"])
def test_openimageio_texture_system_reads_the_levels(tmp_path, name):
    """A renderer's texture lookup (OpenImageIO's TextureSystem, as maketx's
    consumers use it): a footprint of the whole image reads the 1 x 1 level,
    the image's mean; a tiny one reads level 0."""
    out = tmp_path / name
    s = BakeSettings(width=64, height=64, pixel_type="float", mipmap=True)
    bake_to_file(marble(), s, str(out))
    top = bake_array(marble(), s)
    ts = oiio.TextureSystem(shared=False)
    try:
        opt = oiio.TextureOpt()
        opt.interpmode = oiio.InterpMode.Closest
        blurry = ts.texture(str(out), opt, 0.5, 0.5, 1.0, 0, 0, 1.0, 3)
        sharp = ts.texture(str(out), opt, 10.5 / 64, 20.5 / 64, 1e-4, 0, 0, 1e-4, 3)      # s across, t down
    finally:
        ts.close_all()
    assert np.allclose(blurry, top.mean(axis=(0, 1)), atol=1e-4)
    assert np.allclose(sharp, top[20, 10], atol=1e-4)


def test_a_set_of_textures_is_written_in_bands(tmp_path):
    # a set's mip-mapped maps were held whole until the set was complete (refused above 8192² together)
    r = run("bake", MARBLE, "--map", "color", "--map", "height", "-o", str(tmp_path / "{map}.tx"), "--size", "16")
    assert r.returncode == 0, r.output
    for name in ("color", "height"):
        spec, px, fmt, levels = read(tmp_path / f"{name}.tx")
        assert (fmt, spec.tile_width, levels, spec.nchannels) == ("tiff", 64, 5, 3 if name == "color" else 1)
    assert sorted(os.listdir(tmp_path)) == ["color.tx", "height.tx"]


def _png_chunks(data: bytes) -> list:
    """(type, payload) of each chunk of a PNG file."""
    import struct
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, at = [], 8
    while at < len(data):
        (n,) = struct.unpack(">I", data[at:at + 4])
        chunks.append((data[at + 4:at + 8], data[at + 8:at + 8 + n]))
        at += 12 + n
    return chunks


def _row_filters(data: bytes) -> set:
    """The filter type byte of every row of a PNG (2 is Up)."""
    import struct
    import zlib
    chunks = _png_chunks(data)
    width, height, depth, colour = struct.unpack(">IIBB", chunks[0][1][:10])
    raw = zlib.decompress(b"".join(c for t, c in chunks if t == b"IDAT"))
    stride = 1 + width * {0: 1, 2: 3, 4: 2, 6: 4}[colour] * depth // 8
    assert len(raw) == stride * height
    return {raw[y * stride] for y in range(height)}


@pytest.mark.parametrize("label, bits", [("color", 8), ("displacement", 16)])
def test_png_rows_are_filtered_up_at_zlib_level_4_and_the_file_records_no_hint(tmp_path, label, bits):
    # filter and level are the encoder's choice (matc.imageio.files.PNG_FILTER_UP, PNG_ZLIB_LEVEL): the pixels a TIFF of the same
    # bake holds, nothing in the file that names it, the same bytes bake after bake
    s = BakeSettings(width=48, height=40, label=label, bits=bits)
    a, b, tif = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.tif"
    for out in (a, b, tif):
        bake_to_file(marble(), s, str(out))
    data = a.read_bytes()
    assert data == b.read_bytes()
    assert _row_filters(data) == {2}
    idat = next(c for t, c in _png_chunks(data) if t == b"IDAT")
    assert idat[1] >> 6 == 1        # zlib's FLEVEL: levels 2 to 5 (PNG_ZLIB_LEVEL 4; libpng's 6 is 2)
    assert b"filter" not in data
    kinds = [t for t, _ in _png_chunks(data)]
    assert set(kinds) <= {b"IHDR", b"sRGB", b"gAMA", b"cHRM", b"eXIf", b"oFFs", b"tEXt", b"zTXt", b"iTXt",
                          b"IDAT", b"IEND"}, kinds
    spec, px, _, _ = read(a)
    assert not [x.name for x in spec.extra_attribs if x.name.startswith("png:")]
    assert len(np.unique(px)) > 10 and np.array_equal(px, read(tif)[1])


@pytest.mark.parametrize("srgb, channels", [(True, 3), (True, 4), (False, 1)])
def test_bytes_by_table_are_the_float64_arithmetics(srgb, channels):
    # float32 colour to 8 bits goes by table (matc.imageio.files._bytes_of_float32): the same bytes as
    # _file_values's float64 arithmetic where a level begins (300 floats either side), at the buckets' edges,
    # at random bit patterns (negative, NaN, inf, above 1) and at the special values
    from matc.imageio.files import Encoding, _byte_tables, _file_values, to_file_values
    _, _, cut = _byte_tables(srgb)
    starts = cut[np.isfinite(cut)].view(np.uint32).astype(np.int64)
    assert len(starts) >= 250                       # (a level may begin at a bucket's first value)
    buckets = np.arange(0, 0x3F81) << 16
    bits = np.concatenate([(starts[:, None] + np.arange(-300, 300)).ravel(),
                           (buckets[:, None] + np.arange(-3, 3)).ravel() % (1 << 32),
                           np.random.default_rng(5).integers(0, 1 << 32, 300_000),
                           np.random.default_rng(6).integers(0, 0x3F810000, 300_000),
                           [0, 1, 0x80000000, 0x7F800000, 0xFF800000, 0x7F800001, 0x7F80FFFF, 0x7FC00000,
                            0xFFC00000, 0x3F800000, 0x3F7FFFFF, 0x7F7FFFFF]])
    bits = np.resize(bits.astype(np.uint32), (len(bits) // channels + 1) * channels)
    px = bits.view(np.float32).reshape(-1, 1, channels)
    enc = Encoding("png", "color" if srgb else "data", "uint8", None)
    got, want = to_file_values(px, enc), _file_values(px, enc)
    assert got.dtype == want.dtype == np.uint8 and np.array_equal(got, want)


@pytest.mark.parametrize("pixel_type", ["uint8", "uint16"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_linear_data_values_are_the_float64_arithmetics(pixel_type, dtype):
    # linear data to integers in fewer passes (matc.imageio.files._linear_values): the same values as
    # _file_values's at every level's first float32 and 50 floats either side, at random bit patterns
    # (negative, NaN, inf, above 1) and at the special values
    from matc.imageio.files import Encoding, _file_values, to_file_values
    top = 255 if pixel_type == "uint8" else 65535
    enc = Encoding("png", "data", pixel_type, None)
    lo, hi = np.zeros(top, np.int64), np.full(top, 0x3F800000, np.int64)
    ks = np.arange(1, top + 1)
    while (lo < hi).any():              # each level's first float32, by its bits
        mid = (lo + hi) // 2
        ok = np.floor(mid.astype(np.uint32).view(np.float32).astype(np.float64) * top + 0.5) >= ks
        lo, hi = np.where(ok, lo, mid + 1), np.where(ok, mid, hi)
    bits = np.concatenate([(hi[:, None] + np.arange(-50, 50)).ravel(),
                           np.random.default_rng(7).integers(0, 1 << 32, 300_000),
                           [0, 1, 0x80000000, 0x7F800000, 0xFF800000, 0x7FC00000, 0xFFC00000, 0x3F800000,
                            0x3F7FFFFF, 0x3F800001, 0x7F7FFFFF, 0xFF7FFFFF]])
    with np.errstate(invalid="ignore"):         # signalling NaNs' bits, widened
        values = bits.astype(np.uint32).view(np.float32).astype(dtype)
    px = np.resize(values, (len(values) // 3 + 1) * 3).reshape(-1, 1, 3)
    got, want = to_file_values(px, enc), _file_values(px, enc)
    assert got.dtype == want.dtype == np.dtype(pixel_type) and np.array_equal(got, want)
    assert np.array_equal(to_file_values(px[..., :1], enc), want[..., :1])     # one channel, a strided view
