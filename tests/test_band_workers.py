"""Band workers (matc.engines.workers): a numpy bake's bands in other
processes give the same pixels bit for bit; a worker that dies has its bands
baked by the caller; a worker's error is raised in the caller with its
diagnostics; a script without a ``__main__`` guard is not run again; a
signal leaves no worker behind; small bakes start none."""
from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

import cli_support

from matc.diagnostics import MatcError
from matc.engines import workers
from matc.engines.bands import BakeSettings, bake_array, band_rows, numpy_engine
from matc.ir.context import BakeContext
from matc.engines.evaluate import load_image

ROOT = Path(__file__).resolve().parent.parent
MATERIAL = ROOT / "bench" / "materials" / "noise_ramp_light.mat"
LINUX_PROC = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="reads /proc")
HANG = 120      # seconds: only a hang takes this long


@pytest.fixture(scope="module")
def bench_material(compiled_file):
    """bench_engines' material, compiled once for the module (conftest's compiled_file)."""
    return compiled_file(MATERIAL)


@pytest.fixture
def pool(monkeypatch):
    if workers.process_count() < 2:
        pytest.skip("one CPU: no band workers")
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "2")
    workers.discard()
    p = workers.pool()
    assert p is not None and p.wait_ready(HANG)
    yield p
    workers.discard()


@pytest.mark.slow
def test_a_bake_through_workers_is_bit_identical_to_one_in_process(bench_material, pool, monkeypatch):
    s = BakeSettings(width=1024, height=1024)           # workers.MIN_POINTS
    assert s.width * s.height >= workers.MIN_POINTS
    handed = pool.handed
    pooled = bake_array(bench_material, s, BakeContext())
    assert pool.handed - handed >= len(range(0, s.height, band_rows(s))) - 4   # the workers baked the bands
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "1")
    alone = bake_array(bench_material, s, BakeContext())
    assert np.array_equal(pooled.view(np.uint32), alone.view(np.uint32))


@pytest.mark.parametrize("dying", [(0,), (0, 1)])
@pytest.mark.slow
def test_a_worker_that_dies_has_its_bands_baked_elsewhere(bench_material, pool, dying):
    s = BakeSettings(width=256, height=256)
    band = functools.partial(numpy_engine, bench_material, s, BakeContext())
    bands = [(y, y + 8) for y in range(0, 256, 8)]
    local: list = []

    def here(rows):
        local.append(rows)
        return band(rows)
    got = []
    for i, px in enumerate(pool.bands(band, bands, here)):
        got.append(px)
        if i == 1:
            for w in dying:
                pool.workers[w].proc.kill()
    expected = [band(rows) for rows in bands]
    assert len(got) == len(bands)
    assert all(np.array_equal(a.view(np.uint32), b.view(np.uint32)) for a, b in zip(got, expected))
    assert all(not pool.workers[w].alive for w in dying)
    if len(dying) == len(pool.workers):
        assert local, "with every worker dead, this process bakes the rest"


@pytest.mark.slow
def test_a_workers_error_is_raised_here_with_its_diagnostics(pool, tmp_path):
    missing = [str(tmp_path / f"missing-{i}.png") for i in range(4)]

    def here(rows):
        raise AssertionError("a ready pool bakes these bands itself")
    with pytest.raises(MatcError) as e:
        list(pool.bands(load_image, missing, here))
    (d,) = e.value.diagnostics
    assert d.code == "E703" and "missing-" in d.message


def test_matc_error_survives_pickling():
    import pickle
    from matc.diagnostics import diag
    err = MatcError([diag("E703", "cannot read image x.png: gone")])
    back = pickle.loads(pickle.dumps(err))
    assert back.diagnostics == err.diagnostics and str(back) == str(err)


@pytest.mark.slow
def test_small_bakes_start_no_workers(tmp_path):
    code = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(ROOT)!r})
        import matc
        from matc.engines import workers
        matc.bake_texture({str(MATERIAL)!r}, {str(tmp_path / 'small.png')!r},
                          settings=matc.BakeSettings(width=256, height=256, engine="numpy"))
        print(workers._POOL is None)
    """)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG,
                         env={**os.environ, "MATC_BAKE_PROCESSES": "2"})
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["True"]


@pytest.mark.slow
def test_a_script_without_a_main_guard_is_not_run_again(tmp_path):
    log = tmp_path / "runs.log"
    script = tmp_path / "bake_it.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(ROOT)!r})
        with open({str(log)!r}, "a") as f:
            f.write(f"{{os.getpid()}}\\n")
        import matc
        from matc.engines import workers
        workers.pool().wait_ready(120)
        matc.bake_texture({str(MATERIAL)!r}, {str(tmp_path / 'out.exr')!r},
                          settings=matc.BakeSettings(width=1024, height=1024, engine="numpy"))
        print(workers.running().handed)
    """))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=HANG,
                         cwd=tmp_path, env={**os.environ, "MATC_BAKE_PROCESSES": "2"})
    assert run.returncode == 0, run.stderr
    assert int(run.stdout.split()[-1]) > 0          # the workers baked bands
    assert len(log.read_text().splitlines()) == 1   # and the script ran once
    assert (tmp_path / "out.exr").stat().st_size > 0


def test_a_worker_does_not_import_from_the_current_directory(tmp_path, monkeypatch):
    (tmp_path / "numpy.py").write_text("raise SystemExit('the current directory was imported from')\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "1")
    workers.discard()
    p = workers.Pool(1)
    try:
        assert p.wait_ready(HANG) and not p.failed
    finally:
        p.close(kill=True)


def _band_workers_marked(mark: str) -> list[int]:
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if mark.encode() in (d / "environ").read_bytes() and \
                    b"band_worker" in (d / "cmdline").read_bytes():
                found.append(int(d.name))
        except OSError:
            continue
    return found


@LINUX_PROC
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
@pytest.mark.slow
def test_a_signal_to_a_bake_on_workers_leaves_no_worker_behind(tmp_path, name):
    signum = getattr(signal, name)
    mark = f"matc-test-{uuid.uuid4().hex}"
    env = {"MATC_BAKE_PROCESSES": "2", "MATC_TEST_MARK": mark}
    proc = cli_support.start("bake", MATERIAL, "-o", "out.exr", "--size", "8192", "--samples", "1", "--engine",
                             "numpy", "-q", cwd=tmp_path, env=env)
    deadline = time.monotonic() + HANG
    while len(_band_workers_marked(mark)) < 2:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the workers never started"
        time.sleep(0.05)
    if signum == signal.SIGINT:
        os.killpg(os.getpgid(proc.pid), 0)      # the group exists; Ctrl-C would reach every member
        for pid in [proc.pid, *_band_workers_marked(mark)]:
            os.kill(pid, signum)
    else:
        proc.send_signal(signum)
    out, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + signum, err
    assert not any(".matc-tmp-" in p.name for p in tmp_path.iterdir())
    assert not (tmp_path / "out.exr").exists()
    while _band_workers_marked(mark):
        assert time.monotonic() < deadline, "a band worker outlived its bake"
        time.sleep(0.05)


def test_how_many_workers_the_environment_asks_for(monkeypatch):
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "2")
    assert workers.process_count() == min(2, cpus)
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "99999")
    assert workers.process_count() == cpus          # never more workers than CPUs
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "many")
    assert workers.process_count() >= 1
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "1")
    assert not workers.worth_it(1 << 24, 1024)          # one process: no workers, however big
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "2")
    assert workers.worth_it(1 << 24, 1024) == (cpus > 1) and not workers.worth_it(workers.MIN_POINTS - 1, 1024)


@pytest.mark.slow
def test_two_threads_baking_at_once_share_the_workers_without_mixing_bands(bench_material, pool):
    import threading
    s = BakeSettings(width=1024, height=1024)
    outs: dict = {}

    def bake(key, ctx):
        outs[key] = bake_array(bench_material, s, ctx)
    lit = BakeContext()
    dim = lit.replace(lights=())
    threads = [threading.Thread(target=bake, args=(k, c)) for k, c in (("lit", lit), ("dim", dim))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(HANG)
    for key, ctx in (("lit", lit), ("dim", dim)):
        alone = bake_array(bench_material, s, ctx)
        assert np.array_equal(outs[key].view(np.uint32), alone.view(np.uint32)), key
    assert not np.array_equal(outs["lit"], outs["dim"])


def test_a_builds_target_processes_start_no_band_workers(monkeypatch):
    from matc.build import local
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "4")
    monkeypatch.setattr("signal.signal", lambda *a: None)
    local._worker_start(dict(os.environ))
    assert os.environ["MATC_BAKE_PROCESSES"] == "1" and workers.process_count() == 1


@pytest.mark.slow
def test_a_texture_set_through_workers_is_bit_identical_to_one_in_process(pool, monkeypatch):
    import matc
    source = matc.Source(MATERIAL.read_text(), str(MATERIAL))
    s = BakeSettings(width=1024, height=1024)

    def maps():
        res = matc.bake_set(source, None, maps=["albedo", "normal", "height", "color"], settings=s)
        assert res.ok, res.diagnostics
        return res.pixels["marble"]
    handed = pool.handed
    pooled = maps()
    assert pool.handed > handed                     # the set's bands went to the workers
    monkeypatch.setenv("MATC_BAKE_PROCESSES", "1")
    alone = maps()
    assert pooled.keys() == alone.keys() == {"albedo", "normal", "height", "color"}
    for name in alone:
        assert np.array_equal(pooled[name].view(np.uint32), alone[name].view(np.uint32)), name
