"""A bake's files are written on a thread of their own (one for a set, and one for its height
once the range is known) while the next bands are
evaluated: the bytes are those of a serial write, the writer's errors reach
the caller, and an interrupted bake leaves neither a file nor the thread."""
from __future__ import annotations

import os
import threading

import pytest

from matc.diagnostics import MatcError
from matc.engines import bands as bake
from matc.engines.bands import BakeSettings, bake_array
from matc.run.set_baker import bake_to_file, map_encoding
from matc.imageio.files import metadata
from matc.ir.context import BakeContext
from matc.imageio.files import ImageWriter

SOURCE = '''material m {
    n = noise(perlin, geometry("map_u", "map_v", "") * 8)
    c = ramp(n, channel: red, mode: smooth) { 0.0: rgb(0.1, 0.1, 0.12)  1.0: rgb(1, 0.5, 0.25) }
    output color(front: c * light(direct_and_ambient))
}
'''


def writer_threads():
    return [t for t in threading.enumerate() if t.name == "matc-write"]


def serial_file(path, m, settings, kind, engine):
    """The file as one thread writes it: all the pixels, then the write."""
    px = bake_array(m, settings)
    meta = metadata(m, settings, BakeContext(), None, engine)
    w = ImageWriter(str(path), str(path), map_encoding(f"x.{kind}", settings.role, settings), settings.channels, settings.width,
                    settings.height, meta)
    for y0 in range(0, settings.height, 3):
        w.write(y0, min(settings.height, y0 + 3), px[y0:y0 + 3])
    w.close()
    return path.read_bytes()


@pytest.mark.parametrize("ext", ["exr", "png"])
def test_the_file_holds_the_bytes_of_a_serial_write(tmp_path, ext, material):
    m = material(SOURCE)
    s = BakeSettings(width=40, height=30, engine="numpy")
    out = tmp_path / f"behind.{ext}"
    r = bake_to_file(m, s, str(out), band_points=40 * 2)        # 15 bands of 2 rows through the queue
    assert out.read_bytes() == serial_file(tmp_path / f"serial.{ext}", m, s, ext, r.engine)
    assert writer_threads() == []


def test_a_write_error_on_the_writer_thread_reaches_the_caller(tmp_path, monkeypatch, material):
    real = ImageWriter.write
    on = []

    def failing(self, y0, y1, px):
        on.append(threading.current_thread().name)
        if y0 >= 4:
            raise MatcError([bake.diag("E900", "no space left on the device")])
        real(self, y0, y1, px)

    monkeypatch.setattr(ImageWriter, "write", failing)
    with pytest.raises(MatcError) as e:
        bake_to_file(material(SOURCE), BakeSettings(width=8, height=16), str(tmp_path / "m.exr"), band_points=8)
    assert e.value.diagnostics[0].message == "no space left on the device"
    assert set(on) == {"matc-write"}
    assert os.listdir(tmp_path) == [] and writer_threads() == []


def test_an_interrupted_bake_stops_the_writer_and_leaves_no_file(tmp_path, material):
    calls = []

    def interrupted(m, settings, context, rows):
        calls.append(rows)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return bake.numpy_engine(m, settings, context, rows)

    bake.ENGINES["interrupted"] = interrupted
    try:
        with pytest.raises(KeyboardInterrupt):
            bake_to_file(material(SOURCE), BakeSettings(width=8, height=16, engine="interrupted"),
                         str(tmp_path / "m.png"), band_points=8)
    finally:
        del bake.ENGINES["interrupted"]
    assert os.listdir(tmp_path) == [] and writer_threads() == []


def test_progress_is_told_on_the_calling_thread_after_each_band(tmp_path, material):
    seen = []
    bake_to_file(material(SOURCE), BakeSettings(width=8, height=10), str(tmp_path / "m.exr"), band_points=8 * 4,
                 progress=lambda done, total: seen.append((done, total, threading.current_thread().name)))
    me = threading.current_thread().name
    assert seen == [(4, 10, me), (8, 10, me), (10, 10, me)]


def test_abandon_returns_when_the_writer_thread_missed_its_wakeup(tmp_path):
    """A signal's Interrupted, raised in the calling thread inside Queue.put after the
    item is queued but before the writer thread is woken, left abandon() joining a thread
    that never woke (a bake on band workers hung for good after SIGINT).  The thread now
    looks whether it was abandoned while it waits."""
    from matc.imageio.files import BehindWriter

    class Idle:
        def write(self, *band):
            pass
    w = BehindWriter(Idle())
    w.waiting.not_empty.notify = lambda n=1: None       # every wakeup from now on lost
    done = threading.Event()
    threading.Thread(target=lambda: (w.abandon(), done.set()), daemon=True).start()
    assert done.wait(60), "abandon() waits for a writer thread that is never woken"
    assert not w.thread.is_alive()


def test_a_sets_files_share_one_writer_thread_and_hold_a_serial_writes_bytes(tmp_path, material):
    """A thread a file spent a set's time passing the GIL between them: one writes every file's bands
    in turn, each file the bytes that writing it alone gives."""
    from matc.run.maps import MapOptions, plan_set
    from matc.run.set_baker import SetBake, bake_set_plan
    m = material(SOURCE)
    s = BakeSettings(width=40, height=30, engine="numpy")
    maps = ("albedo", "color", "roughness")
    seen = []
    paths = {n: str(tmp_path / f"{n}.png") for n in maps}
    plan = plan_set(m, maps, "front", BakeContext())
    bake_set_plan(SetBake(plan, s, MapOptions(), m.name), paths, band_points=40 * 2,
                  progress=lambda done, total: seen.append(len(writer_threads())))
    assert seen and set(seen) == {1} and writer_threads() == []
    for n in maps:      # each as a bake of that map alone writes it
        alone = tmp_path / "alone" / f"{n}.png"
        alone.parent.mkdir(exist_ok=True)
        bake_set_plan(SetBake(plan_set(m, (n,), "front", BakeContext()), s, MapOptions(), m.name),
                      {n: str(alone)}, band_points=40 * 2)
        assert alone.read_bytes() == (tmp_path / f"{n}.png").read_bytes(), n


def test_a_sets_height_is_encoded_on_a_writer_thread_of_its_own_with_a_serial_writes_bytes(tmp_path, monkeypatch,
                                                                                          material):
    """A height's range is known at the end: its PNG was then encoded on the calling thread, after the
    other files' thread had finished, one core idle.  Its rows are read back here and encoded on a thread
    of their own while the set's writer thread finishes; the file the bytes of the height baked alone."""
    from matc.run.maps import MapOptions, plan_set
    from matc.run.set_baker import SetBake, bake_set_plan
    m = material(SOURCE.replace("light(direct_and_ambient))\n}", "light(direct_and_ambient))\n"
                                "    output displacement(front: n * 0.02)\n}"))
    s = BakeSettings(width=40, height=30, engine="numpy")
    real, on = ImageWriter.write_values, {}

    def recorded(self, y0, y1, values):     # every file's encoding (a height's rows come converted)
        on.setdefault(os.path.basename(self.path), set()).add(threading.current_thread().name)
        real(self, y0, y1, values)
    monkeypatch.setattr(ImageWriter, "write_values", recorded)
    paths = {n: str(tmp_path / f"{n}.png") for n in ("albedo", "height", "normal")}
    bake_set_plan(SetBake(plan_set(m, tuple(paths), "front", BakeContext()), s, MapOptions(), m.name), paths,
                  band_points=40 * 2)
    assert on == {f"{n}.png": {"matc-write"} for n in paths} and writer_threads() == []
    alone = tmp_path / "alone" / "height.png"
    alone.parent.mkdir()
    bake_set_plan(SetBake(plan_set(m, ("height",), "front", BakeContext()), s, MapOptions(), m.name),
                  {"height": str(alone)}, band_points=40 * 2)
    assert alone.read_bytes() == (tmp_path / "height.png").read_bytes()


def test_a_sets_derived_and_normal_maps_are_made_on_the_writer_thread_and_are_what_arrays_hold(tmp_path,
                                                                                              monkeypatch, material):
    """The thread that walks the graph only walks it: a file's derived maps (their formulas) and its
    normal's slopes are made on the writer thread that encodes them, which sees whether they are
    constant too; baked to arrays they are made on the calling thread, the same pixels."""
    import OpenImageIO as oiio
    import numpy as np
    from matc.imageio.files import to_file_values
    from matc.run import map_bands, pbr
    from matc.run.maps import MapOptions, plan_set
    from matc.run.set_baker import SetBake, bake_set_plan, map_encoding
    m = material(SOURCE.replace("output color(front: c * light(direct_and_ambient))",
                                "output color(front: mix(c * light(direct_and_ambient), reflection(falloff: 0.3), 0.5))\n"
                                "    output displacement(front: n * 0.02)"))
    s = BakeSettings(width=40, height=30, engine="numpy")
    made = []
    real_pixels, real_normal = pbr.Derived.pixels, map_bands.normal_from_samples

    def derived(self, values, shared=None):
        made.append((self.name, threading.current_thread().name))
        return real_pixels(self, values, shared)

    def normal(*args):
        made.append(("normal", threading.current_thread().name))
        return real_normal(*args)
    monkeypatch.setattr(pbr.Derived, "pixels", derived)
    monkeypatch.setattr(map_bands, "normal_from_samples", normal)
    maps = ("albedo", "normal", "roughness", "metallic", "orm")
    plan = plan_set(m, maps, "front", BakeContext())
    paths = {n: str(tmp_path / f"{n}.png") for n in maps}
    files = bake_set_plan(SetBake(plan, s, MapOptions(), m.name), paths, band_points=40 * 2)
    assert made and {t for _, t in made} == {"matc-write"} and {n for n, _ in made} == set(maps) - {"albedo"}
    made.clear()
    arrays = bake_set_plan(SetBake(plan, s, MapOptions(), m.name), band_points=40 * 2)
    assert made and {t for _, t in made} == {threading.current_thread().name}
    for n in maps:
        assert files.results[n].constant == arrays.results[n].constant, n
        got = oiio.ImageInput.open(paths[n])
        px = got.read_image(got.spec().format)
        got.close()
        role = next(x.role for x in plan.maps if x.name == n)
        assert np.array_equal(px, to_file_values(arrays.pixels[n], map_encoding(paths[n], role, s))), n


def test_a_sets_band_pickles_as_every_map_made():
    """A band that goes to or from a band worker (or a cluster) is pickled as a plain dict of every
    map, the deferred ones made first."""
    import pickle
    import numpy as np
    from matc.run.map_bands import Band
    calls = []
    band = Band(["a", "b"], {"a": np.zeros(2)}, {"b": lambda: calls.append(1) or np.ones(2)})
    assert list(band) == ["a", "b"] and calls == []
    back = pickle.loads(pickle.dumps(band))
    assert type(back) is dict and list(back) == ["a", "b"] and back["b"].tolist() == [1, 1] and calls == [1]
    assert band["b"] is band["b"] and calls == [1]      # made once
    with pytest.raises(KeyError):
        band["c"]
