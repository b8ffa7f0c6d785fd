"""matc preview: animated GIFs, contact sheets, the command's option rules
and the README gallery."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from cli_support import matc

from matc.compiler import compile_paths
from matc.diagnostics import MatcError
from matc.run import preview as pv

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
GALLERY = ROOT / "docs" / "gallery"
PULSE = STDLIB / "animated_pulse.mat"


def frames_of(path):
    """(count, the first frame's spec, every frame's centre pixel): the frames
    read in order from one open file (an ImageBuf of frame n opened the file
    again and decoded frames 0..n to make it: 1,176 decodes for 48 frames)."""
    inp = oiio.ImageInput.open(str(path))
    spec0 = inp.spec()
    centres: list = []
    try:
        while len(centres) <= 1000 and inp.seek_subimage(len(centres), 0):
            px = inp.read_image(len(centres), 0, 0, inp.spec().nchannels, oiio.UINT8)
            if px is None or px.size == 0:
                break
            centres.append(tuple(px[px.shape[0] // 2, px.shape[1] // 2, :3].tolist()))
    finally:
        inp.close()
    return len(centres), spec0, centres


def read(path):
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    return spec, np.asarray(buf.get_pixels(oiio.UINT8)).reshape(spec.height, spec.width, -1)


# --------------------------------------------------------------------------- animation


@pytest.mark.slow
def test_animated_gif_has_the_frames_asked_for_and_they_differ(tmp_path):
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    for out in (a, b):
        r = matc("preview", str(PULSE), "-o", str(out), "--size", "24", "--samples", "1",
                 "--animate", "0:2", "--frames", "6", text=True)
        assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes()                 # deterministic
    n, spec, centres = frames_of(a)
    assert n == 6 and len(set(centres)) == 6                # the pulse changes every frame
    assert spec.get_float_attribute("FramesPerSecond") == pytest.approx(3.0, rel=0.05)   # 6 frames over 2 s


def test_time_range_times_exclude_the_end_for_a_seamless_loop():
    assert pv.TimeRange(0.0, 2.0, 4).times() == [0.0, 0.5, 1.0, 1.5]
    assert pv.TimeRange(1.0, 1.0, 4).problems() and pv.TimeRange(0.0, 1.0, 0).problems()


def test_animation_frames_are_the_still_at_each_time(tmp_path):
    m = compile_paths([str(PULSE)]).program.materials[0]
    assert pv.animated(m)
    s = pv.PreviewSettings(size=12, samples=1, animate=pv.TimeRange(0.0, 1.0, 3))
    frames = pv.render_frames(m, s)
    still = pv.render(m, pv.PreviewSettings(size=12, samples=1), pv.BakeContext(time=1 / 3))
    assert len(frames) == 3 and np.array_equal(frames[1], still)


PLAIN = """material plain {
    uv = geometry("map_u", "map_v", "")
    output color(front: uv * animation("t"))
}
"""


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and /proc/self/status are Linux's")
@pytest.mark.slow
def test_an_animation_is_written_frame_by_frame_in_the_memory_of_one(tmp_path):
    # every frame was held to the end (27 bytes a pixel a frame: 81 MiB more
    # for these 48 frames, past the 48 MiB allowed): each is now encoded and
    # let go before the next
    from robust_support import BOUNDED_ENV, run_subprocess, vm_peak
    src = tmp_path / "plain.mat"
    src.write_text(PLAIN)

    def argv(frames):
        return ["preview", str(src), "-o", str(tmp_path / f"{frames}.gif"), "--size", "256", "--samples", "1",
                "--animate", "0:1", "--frames", str(frames), "--view", "Raw"]     # Raw: OpenColorIO's cheapest view
    small = vm_peak(argv(2))
    r = run_subprocess(argv(48), memory_bytes=small + (48 << 20), env=BOUNDED_ENV, timeout=300)
    assert r.status == 0, r.err[-2000:]
    n, spec, centres = frames_of(tmp_path / "48.gif")
    assert n == 48 and (spec.width, spec.height) == (256, 256) and len(set(centres)) > 24


@pytest.mark.parametrize("args, words", [
    (("-o", "x.png", "--animate", "0:1"), "a .gif"),
    (("-o", "x.gif", "--animate", "1:0"), "START < END"),
    (("-o", "x.gif", "--animate", "soon"), "START:END"),
    (("-o", "x.gif", "--animate", "0:5e-324"), "a GIF shows a frame for 0.01 to 655.35 s"),
    (("-o", "x.gif", "--animate", "0:1e-300"), "a GIF shows a frame for 0.01 to 655.35 s"),
    (("-o", "x.gif", "--animate", "-1e308:1e308"), "shows each for inf s"),
])
def test_bad_animation_requests_are_usage_errors(tmp_path, args, words):
    args = tuple(str(tmp_path / a) if a.startswith("x.") else a for a in args)
    r = matc("preview", str(PULSE), "--size", "8", *args, text=True)
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- contact sheets


def test_sheet_layout_is_a_near_square_grid_in_reading_order():
    lay = pv.sheet_layout(10, (64, 48))
    assert (lay["columns"], lay["rows"]) == (4, 3)
    assert lay["width"] == 4 * 64 and lay["height"] == 3 * (48 + lay["label"])
    assert lay["origins"][:5] == [(0, 0), (64, 0), (128, 0), (192, 0), (0, 48 + lay["label"])]
    assert pv.sheet_layout(3, (10, 10), columns=1)["origins"] == [(0, 0), (0, 22), (0, 44)]


def test_sheet_of_a_directory_tiles_each_material_with_its_label(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "a.mat").write_text("material red_one { output color(front: #ff0000) }\n", encoding="utf-8")
    (lib / "b.mat").write_text("material blue_one { output color(front: #0000ff) }\n"
                               "material green_one { output color(front: #00ff00) }\n", encoding="utf-8")
    out = tmp_path / "sheet.png"
    r = matc("preview", "--sheet", str(out), str(lib), "--size", "40", "--samples", "1", "--light", "none",
             text=True)
    assert r.returncode == 0, r.stderr
    spec, px = read(out)
    lay = pv.sheet_layout(3, (40, 40))
    assert (spec.width, spec.height) == (lay["width"], lay["height"])
    assert spec.get_string_attribute("matc:sheet") == "red_one blue_one green_one"     # file order, then source order
    for (x, y), channel in zip(lay["origins"], (0, 2, 1)):
        centre = px[y + 20, x + 20]
        assert centre[channel] == centre.max() and centre[channel] > 100
        strip = px[y + 40:y + 40 + lay["label"], x:x + 40]
        assert strip.max() > 150                            # the label's text is drawn in the strip
    empty = px[lay["origins"][1][1] + 60:, 40:]           # the missing fourth tile stays background
    assert (empty == round(pv.SHEET_BACKGROUND * 255)).all()


def test_sheet_columns_are_never_more_than_its_tiles():
    # --columns 256 of one 4096² tile made a canvas of 256 tiles (13.2 GiB) up front
    lay = pv.sheet_layout(1, (4096, 4096), columns=256)
    assert (lay["columns"], lay["width"]) == (1, 4096) and not pv.sheet_problems(lay)
    assert pv.sheet_layout(5, (10, 10), columns=3)["columns"] == 3


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and /proc/self/status are Linux's")
@pytest.mark.slow
def test_a_sheet_is_written_a_row_of_tiles_at_a_time(tmp_path):
    # one 2048² tile on 256 columns allocated a 3.5 GiB canvas; the sheet was
    # also held whole, and again as float for its labels (15 bytes a pixel)
    from robust_support import BOUNDED_ENV, run_subprocess, vm_peak
    (tmp_path / "one.mat").write_text(PLAIN.replace("plain", "one"))

    def argv(n):
        return ["preview", "--sheet", str(tmp_path / f"{n}.png"), str(tmp_path / "one.mat"), "--size", str(n),
                "--samples", "1", "--columns", "256"]
    small = vm_peak(argv(64))
    r = run_subprocess(argv(2048), memory_bytes=small + (512 << 20), env=BOUNDED_ENV, timeout=300)
    assert r.status == 0, r.err[-2000:]
    spec, px = read(tmp_path / "2048.png")
    assert spec.width == 2048 and spec.height == 2048 + 204
    assert spec.get_string_attribute("matc:sheet") == "one"


def test_a_sheet_too_wide_is_refused_before_any_tile(tmp_path):
    from matc.limits import MAX_SHEET_WIDTH
    lib = tmp_path / "lib"
    lib.mkdir()
    for i in range(5):
        (lib / f"m{i}.mat").write_text(f"material m{i} {{ output color(front: #808080) }}\n", encoding="utf-8")
    r = matc("preview", "--sheet", str(tmp_path / "s.png"), str(lib), "--size", "4096", "--columns", "5",
             text=True)
    assert r.returncode == 2 and "20480 pixels wide" in r.stderr and str(MAX_SHEET_WIDTH) in r.stderr
    assert "[E901]" in r.stderr and not (tmp_path / "s.png").exists()


def test_sheet_with_a_broken_material_writes_nothing(tmp_path):
    (tmp_path / "ok.mat").write_text("material ok { output color(front: #808080) }\n", encoding="utf-8")
    (tmp_path / "tex.mat").write_text('material tex { output color(front: texture(9, geometry("map_u", "map_v", '
                                      '""))) }\n', encoding="utf-8")
    out = tmp_path / "sheet.png"
    r = matc("preview", "--sheet", str(out), str(tmp_path / "ok.mat"), str(tmp_path / "tex.mat"), "--size", "8",
             text=True)
    assert r.returncode == 1 and "[E700]" in r.stderr and not out.exists()
    with pytest.raises(MatcError):
        pv.render_sheet([], str(out))


@pytest.mark.parametrize("args, words", [
    ((), "either -o"),
    (("-o", "a.png", "--sheet", "b.png"), "either -o"),
    (("--columns", "2", "-o", "a.png"), "--columns is for --sheet"),
    (("--sheet", "a.gif"), "is a .png"),
])
def test_option_rules(tmp_path, args, words):
    args = tuple(str(tmp_path / a) if a.endswith((".png", ".gif")) else a for a in args)
    r = matc("preview", str(PULSE), "--size", "8", *args, text=True)
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr
    r = matc("preview", str(PULSE), str(PULSE), "-o", str(tmp_path / "a.png"), text=True)
    assert r.returncode == 2 and "--sheet" in r.stderr
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- the gallery


@pytest.mark.slow
def test_gallery_image_regenerates_byte_for_byte(tmp_path):
    written = pv.render_gallery(str(tmp_path), sources=[str(STDLIB / "glass.mat")])
    assert [Path(w).name for w in written] == ["glass.png"]
    assert (tmp_path / "glass.png").read_bytes() == (GALLERY / "glass.png").read_bytes()
    spec, _ = read(GALLERY / "glass.png")
    assert spec.width >= 384 and spec.height >= 384


def test_readme_gallery_is_what_the_script_writes():
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import make_gallery
    finally:
        sys.path.pop(0)
    names, written, captions = [], [], {}
    for src in make_gallery.sources():
        for m in compile_paths([src]).program.materials:
            names.append(m.name)
            captions[m.name] = make_gallery.summary(src)
            written.append(str(GALLERY / f"{m.name}.png"))
            if pv.animated(m):
                written.append(str(GALLERY / f"{m.name}.gif"))
    for w in written:
        assert Path(w).is_file(), f"{w} is missing: run python bench/make_gallery.py"
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text[text.index(make_gallery.START) + len(make_gallery.START) + 1:text.index(make_gallery.END)]
    assert block == make_gallery.table(written, GALLERY, captions)


def test_library_sheet_call(tmp_path):
    import matc
    out = tmp_path / "s.png"
    res = matc.render_sheet([str(STDLIB / "glass.mat"), str(STDLIB / "toon.mat")], str(out),
                            settings=pv.PreviewSettings(size=16, samples=1))
    assert res.ok and res.exit_status() == 0 and res.materials == ["glass", "toon"] and out.is_file()
