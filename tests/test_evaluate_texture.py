"""Texture look-ups: u right, v up, repeat wrap, nearest and bilinear, image channels."""
import math

import numpy as np
import OpenImageIO as oiio
import pytest

from matc.ir.context import BakeContext, Environment
from matc.diagnostics import MatcError
from matc.engines.evaluate import check_context, evaluate, load_image, plane_points
from matc.frontend.loader import load_source

F64 = np.float64


def write(path, px, fmt=oiio.FLOAT, names=None):
    px = np.ascontiguousarray(px, dtype=np.float32)
    spec = oiio.ImageSpec(px.shape[1], px.shape[0], px.shape[2], fmt)
    if names:
        spec.channelnames = names
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    out.write_image(px if fmt == oiio.FLOAT else px)
    out.close()
    return str(path)


def mat(src):
    r = load_source(src, "t.mat")
    assert not r.diagnostics, r.diagnostics
    return r.materials[0]


@pytest.fixture
def image(tmp_path):
    rng = np.random.default_rng(0)
    px = rng.uniform(0, 1, (6, 8, 3)).astype(np.float32)
    return write(tmp_path / "t.exr", px), px


TEX = 'material m {{ output color(texture(4, geometry("map_u", "map_v"){extra})) }}'


@pytest.mark.parametrize("filtered", [False, True])
def test_bake_at_the_image_size_reproduces_it(image, filtered):
    path, px = image
    m = mat(TEX.format(extra=f", filtered: {'true' if filtered else 'false'}"))
    ctx = BakeContext(bitmaps={4: path})
    pts = plane_points(8, 6, context=ctx, dtype=F64)
    got = evaluate(m, points=pts, context=ctx, dtype=F64).reshape(6, 8, 3)
    if filtered:   # bilinear at texel centres: weights 1 and 0, up to the rounding of (y + 0.5) / 6 * 6
        assert np.allclose(got, px, rtol=0, atol=1e-12)
    else:
        assert np.array_equal(got, px.astype(F64))


def test_nearest_picks_the_texel_and_v_points_up(image):
    path, px = image
    m = mat('material m { output color(texture(4, geometry("a", "b"), filtered: false)) }')
    ctx = BakeContext(bitmaps={4: path}, layers={"a": (0.0,), "b": (0.99,)})
    v = evaluate(m, points=plane_points(1, 1), context=ctx, dtype=F64)[0]
    assert np.array_equal(v, px[0, 0])          # v near 1 is the top row
    ctx = ctx.replace(layers={"a": (0.99,), "b": (0.0,)})
    v = evaluate(m, points=plane_points(1, 1), context=ctx, dtype=F64)[0]
    assert np.array_equal(v, px[5, 7])          # u near 1, v = 0: bottom right


def test_repeat_wrap_and_huge_coordinates(image):
    path, px = image
    src = 'material m { output color(texture(4, geometry("a", "b"), filtered: false)) }'
    m = mat(src)
    base = BakeContext(bitmaps={4: path}, layers={"a": (0.3,), "b": (0.6,)})
    want = evaluate(m, points=plane_points(1, 1), context=base, dtype=F64)[0]
    for a, b in ((1.3, 0.6), (-0.7, -0.4), (5.3, 3.6)):
        got = evaluate(m, points=plane_points(1, 1), context=base.replace(layers={"a": (a,), "b": (b,)}),
                       dtype=F64)[0]
        assert np.array_equal(got, want), (a, b)
    for a in (1e7, 1e30, -3e38):   # float32: finite, and the fraction is 0
        got = evaluate(m, points=plane_points(1, 1), context=base.replace(layers={"a": (a,), "b": (0.5,)}),
                       dtype=np.float32)[0]
        assert np.isfinite(got).all()
    nan = evaluate(m, points=plane_points(1, 1), context=base.replace(layers={"a": (math.nan,), "b": (0.5,)}),
                   dtype=F64)[0]
    assert np.isnan(nan).all()


def test_bilinear_blends_neighbours_and_wraps_across_the_edge(tmp_path):
    px = np.zeros((1, 2, 3), np.float32)
    px[0, 1] = 1.0
    path = write(tmp_path / "two.exr", px)
    m = mat('material m { output color(texture(4, geometry("a", "b"))) }')
    for u, want in ((0.25, 0.0), (0.5, 0.5), (0.75, 1.0), (0.0, 0.5), (0.125, 0.25)):
        ctx = BakeContext(bitmaps={4: path}, layers={"a": (u,), "b": (0.5,)})
        v = evaluate(m, points=plane_points(1, 1), context=ctx, dtype=F64)[0, 0]
        assert math.isclose(v, want, abs_tol=1e-12), u


def test_bitmap_layers_pick_channels(tmp_path):
    px = np.zeros((1, 1, 4), np.float32)
    px[0, 0] = (0.1, 0.2, 0.3, 0.4)
    path = write(tmp_path / "rgba.exr", px, names=("R", "G", "B", "A"))
    m = mat('material m { output color(texture(4, geometry("map_u"), r: "color_a", g: "B", b: "")) }')
    ctx = BakeContext(bitmaps={4: path})
    v = evaluate(m, points=plane_points(1, 1), context=ctx, dtype=F64)[0]
    assert np.allclose(v, [0.4, 0.3, 0.0])
    bad = mat('material m { output color(texture(4, geometry("map_u"), r: "height")) }')
    diags = check_context(bad, "color", "front", ctx)
    assert [d.code for d in diags] == ["E700"] and "R, G, B, A" in diags[0].message


def test_grey_image_serves_all_colours(tmp_path):
    path = write(tmp_path / "g.exr", np.full((2, 2, 1), 0.25, np.float32), names=("Y",))
    v = evaluate(mat(TEX.format(extra="")), points=plane_points(1, 1), context=BakeContext(bitmaps={4: path}),
                 dtype=F64)[0]
    assert v.tolist() == [0.25] * 3


def test_srgb_png_is_decoded_to_linear(tmp_path):
    px = np.full((1, 1, 3), 188 / 255, np.float32)
    path = write(tmp_path / "s.png", px, fmt=oiio.UINT8)
    img = load_image(path)
    assert math.isclose(float(img.pixels[0, 0, 0]), ((188 / 255 + 0.055) / 1.055) ** 2.4, rel_tol=1e-5)


def test_missing_bitmap_and_unreadable_image(tmp_path):
    m = mat(TEX.format(extra=""))
    diags = check_context(m, "color", "front", BakeContext())
    assert [d.code for d in diags] == ["E700"] and "--bitmap 4=FILE" in diags[0].message
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    diags = check_context(m, "color", "front", BakeContext(bitmaps={4: str(junk)}))
    assert [d.code for d in diags] == ["E703"]
    with pytest.raises(MatcError):
        evaluate(m, points=plane_points(1, 1), context=BakeContext())


def test_image_environment_is_looked_up_by_direction(tmp_path):
    env = np.zeros((4, 8, 3), np.float32)
    env[:2] = 1.0              # upper half (z > 0) white
    path = write(tmp_path / "env.exr", env)
    ctx = BakeContext(environment=Environment("image", file=path))
    m = mat("material m { output color(front: reflection(), back: transparency()) }")
    assert evaluate(m, points=plane_points(1, 1), context=ctx, dtype=F64)[0].tolist() == [1, 1, 1]
    assert evaluate(m, "color", "back", points=plane_points(1, 1, side="back"), context=ctx,
                    dtype=F64)[0].tolist() == [1, 1, 1]
    front_t = mat("material m { output color(transparency()) }")
    assert evaluate(front_t, points=plane_points(1, 1), context=ctx, dtype=F64)[0].tolist() == [0, 0, 0]


def huge_png(path, width=16385, height=16384):
    """A 65-byte PNG whose header claims ``width`` x ``height`` (no pixel data):
    read whole as float it would take 3.2 GB."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b""))
    return str(path)


def test_a_bitmap_above_the_limit_is_refused_from_its_header(tmp_path, monkeypatch):
    import matc.imageio.read as read_mod
    path = write(tmp_path / "b.exr", np.zeros((4, 5, 3)))
    cached = write(tmp_path / "c.exr", np.zeros((4, 5, 3)))
    assert load_image(cached).pixels.shape == (4, 5, 3)
    monkeypatch.setattr(read_mod, "MAX_BITMAP_TEXELS", 16)     # 20 texels: over a lowered limit
    monkeypatch.setattr(read_mod, "_read_pixels", lambda *a: pytest.fail("pixels read"))
    diags = check_context(mat(TEX.format(extra="")), "color", "front", BakeContext(bitmaps={4: path}))
    assert [d.code for d in diags] == ["E703"]
    assert "5x4, 20 texels: at most 16 (4x4)" in diags[0].message and "b.exr" in diags[0].message
    with pytest.raises(MatcError) as e:       # an image already read is checked as well
        load_image(cached)
    assert "at most 16" in e.value.diagnostics[0].message
    monkeypatch.undo()
    assert load_image(path).pixels.shape == (4, 5, 3)


BIG_BITMAP_MAT = 'material t { output color(texture(4, geometry("map_u"), r: "color_r", g: "color_g", b: "")) }'


@pytest.mark.parametrize("how", ["option", "scene", "shipped"])
def test_every_bitmap_source_refuses_a_huge_header_before_reading_it(tmp_path, how):
    """--bitmap, a scene file's bitmaps and a material's bitmaps/ folder: a PNG
    that claims 16385 x 16384 is E703, exit 2, under 2 GiB of address space."""
    from matc.limits import MAX_BITMAP_TEXELS
    from robust_support import run_subprocess
    src = tmp_path / "t.mat"
    src.write_text(BIG_BITMAP_MAT)
    extra = []
    if how == "shipped":
        (tmp_path / "bitmaps").mkdir()
        huge_png(tmp_path / "bitmaps" / "4.png")
    else:
        png = huge_png(tmp_path / "big.png")
        if how == "option":
            extra = ["--bitmap", f"4={png}"]
        else:
            (tmp_path / "scene.json").write_text('{"bitmaps": {"4": "big.png"}}')
            extra = ["--scene", str(tmp_path / "scene.json")]
    out = tmp_path / "o.png"
    r = run_subprocess(["bake", str(src), "-o", str(out), "--size", "8", *extra], memory_bytes=2 << 30,
                       timeout=120)
    err = r.err.decode()
    assert r.status == 2 and "[E703]" in err and "16385x16384" in err and str(MAX_BITMAP_TEXELS) in err, err
    assert "Traceback" not in err and not out.exists()
