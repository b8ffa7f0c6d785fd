"""matc build --scheduler on a real Dask cluster: a scheduler and two workers
started here on 127.0.0.1 (matc-build(1), "Distributed")."""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_support import ROOT

# Found, not imported: distributed takes about a second to import, which every pytest-xdist worker would pay
# at collection, also in the -m "not slow" tier that runs none of the cluster tests.
if importlib.util.find_spec("distributed") is None:
    pytest.skip("matc[dask] is not installed", allow_module_level=True)

from matc.build.plan import build  # noqa: E402

PRELOAD = ROOT / "tests" / "build_support" / "explode_preload.py"

MANIFEST = """\
[build]
out = "out/{material}_{map}_{size}.{ext}"

[[build.target]]
sources = ["materials/*.mat"]
maps = ["color"]
sizes = ["160x96"]
formats = ["exr", "png"]
samples = 4
"""


def _library(tmp_path: Path, names) -> Path:
    lib = tmp_path / "lib"
    (lib / "materials").mkdir(parents=True)
    for i, name in enumerate(names):
        (lib / "materials" / f"{name}.mat").write_text(
            f'import "common.mat"\nmaterial {name} {{\n'
            f'    output color(front: turbulence(geometry("map_u") * {i + 2}) * rgb(0.9, 0.5, 0.2))\n}}\n')
    (lib / "matc.toml").write_text(MANIFEST)
    return lib


class Cluster:
    def __init__(self, tmp_path: Path, workers: int = 2):
        self.dir = tmp_path / "cluster"
        self.dir.mkdir()
        self.env = {**os.environ, "PYTHONPATH": str(ROOT), "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
        sched_file = self.dir / "scheduler.json"
        self.scheduler = self._start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                                     "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file))
        self.workers = []
        try:        # a cluster that never came up is stopped too, not left running past the suite
            self.address = self._address(sched_file, deadline=time.monotonic() + 60)
            assert self.address.startswith("tcp://127.0.0.1:")
            self.workers = [self._start("distributed.cli.dask_worker", self.address, "--nworkers", "1",
                                        "--nthreads", "1", "--host", "127.0.0.1", "--dashboard-address",
                                        "127.0.0.1:0", "--no-nanny", "--preload", str(PRELOAD))
                            for _ in range(workers)]
            if workers:
                import distributed
                with distributed.Client(self.address, timeout=30) as c:
                    c.wait_for_workers(workers, timeout=60)
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _address(sched_file: Path, deadline: float) -> str:
        """The scheduler's address from its file, once the file is whole: the
        scheduler writes it in place, so a read may find it made and still
        empty or cut short (a JSONDecodeError in a loaded suite)."""
        while True:
            try:
                return json.loads(sched_file.read_text())["address"]
            except (FileNotFoundError, ValueError, KeyError):
                if time.monotonic() > deadline:
                    raise
            time.sleep(0.1)

    def _start(self, module, *args):
        return subprocess.Popen([sys.executable, "-m", module, *args], env=self.env, cwd=self.dir,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def close(self):
        for p in [*self.workers, self.scheduler]:
            p.kill()
            p.wait(30)


@pytest.fixture
def cluster(tmp_path):
    """A cluster of the test's own, for a test that kills its workers."""
    c = Cluster(tmp_path)
    yield c
    c.close()


@pytest.fixture(scope="module")
def shared_cluster(tmp_path_factory):
    """One cluster for the tests that leave it as they found it (no worker
    killed, each build's files its own): a scheduler and two workers cost
    some 2.5 CPU s to start, a fifth of this file's time each."""
    c = Cluster(tmp_path_factory.mktemp("shared"))
    yield c
    c.close()


@pytest.fixture
def healthy_cluster(shared_cluster):
    """The shared cluster, with both of its workers still there."""
    assert all(w.poll() is None for w in shared_cluster.workers)
    return shared_cluster


def _files(lib: Path) -> dict:
    return {str(p.relative_to(lib)): p.read_bytes() for p in sorted((lib / "out").rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_distributed_build_is_byte_identical_to_a_local_one(tmp_path, healthy_cluster):
    names = [f"m{i}" for i in range(4)]
    local = _library(tmp_path / "local", names)
    remote = _library(tmp_path / "remote", names)
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", local / "materials" / "common.mat")
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", remote / "materials" / "common.mat")
    assert build(str(local / "matc.toml"), jobs=1).exit_status() == 0
    res = build(str(remote / "matc.toml"), scheduler=healthy_cluster.address)
    assert res.exit_status() == 0, [m.report for m in res.made]
    assert len(res.made) == 8
    assert _files(remote) == _files(local)          # the images and the record


@pytest.mark.slow
def test_a_band_that_raises_on_a_worker_fails_its_target_only(tmp_path, healthy_cluster):
    lib = _library(tmp_path, ["fine", "explode", "also_fine"])
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", lib / "materials" / "common.mat")
    res = build(str(lib / "matc.toml"), scheduler=healthy_cluster.address)
    assert res.exit_status() == 1
    assert sorted(m.out for m in res.failed) == ["out/explode_color_160x96.exr", "out/explode_color_160x96.png"]
    assert all("cannot bake 'explode'" in m.report for m in res.failed)
    assert sorted(p.name for p in (lib / "out").glob("*_*.*")) == sorted(
        f"{n}_color_160x96.{e}" for n in ("fine", "also_fine") for e in ("exr", "png"))
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    assert not any("explode" in k for k in rec["outputs"])


@pytest.mark.slow
def test_maps_sets_and_packages_build_on_the_cluster_as_locally(tmp_path, healthy_cluster):
    """Single set maps, a texture set, glTF and MaterialX packages: a worker
    bakes each whole and the client writes its files, byte for byte a local
    build (the record too); a second build makes nothing."""
    from test_build import SETS, _set_library
    # and one that fails (flat has no displacement to make a normal map of): alone, as locally
    manifest = SETS + '[[build.target]]\nsources = ["materials/flat.mat"]\nmaps = ["normal"]\nsizes = ["8"]\n'
    local = _set_library(tmp_path / "local", manifest)
    remote = _set_library(tmp_path / "remote", manifest)
    assert build(str(local / "matc.toml"), jobs=1).exit_status() == 1
    res = build(str(remote / "matc.toml"), scheduler=healthy_cluster.address)
    assert res.exit_status() == 1 and len(res.made) == 15
    assert [m.out for m in res.failed] == ["out/flat/flat_normal_8x8.exr"]
    assert "displacement" in res.failed[0].report, res.failed[0].report

    def files(lib):
        return {str(p.relative_to(lib)): p.read_bytes() for p in sorted(lib.rglob("*"))
                if p.is_file() and "materials" not in p.parts}
    assert files(remote) == files(local) and "pkg/bumpy.gltf" in files(remote)
    again = build(str(remote / "matc.toml"), scheduler=healthy_cluster.address)
    assert [m.out for m in again.made] == ["out/flat/flat_normal_8x8.exr"] and len(again.fresh) == 14
    # nothing of the workers' scratch folders is left beside the outputs
    assert not [p for p in remote.rglob("*") if "matc-tmp" in p.name or "matc-build-" in p.name]


@pytest.mark.slow
def test_killing_a_worker_mid_build_loses_nothing(tmp_path, cluster):
    names = [f"k{i}" for i in range(8)]
    lib = _library(tmp_path, names)
    ref = _library(tmp_path / "ref", names)
    for d in (lib, ref):
        shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", d / "materials" / "common.mat")
    assert build(str(ref / "matc.toml"), jobs=1).exit_status() == 0
    killed = []

    def on_made(made):
        if not killed:               # after the first target, one worker dies
            cluster.workers[0].kill()
            killed.append(made.out)

    res = build(str(lib / "matc.toml"), scheduler=cluster.address, on_made=on_made)
    assert killed and res.exit_status() == 0, [m.report for m in res.made]
    assert _files(lib) == _files(ref)
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    assert len(rec["outputs"]) == 16


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    # Dask's Client retries a refused connection until its timeout: the
    # product's 10 s, 1 s here (the same path, sooner)
    from matc.build import distributed
    monkeypatch.setattr(distributed, "CONNECT_TIMEOUT_S", 1)
    lib = _library(tmp_path, ["a"])
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", lib / "materials" / "common.mat")
    res = build(str(lib / "matc.toml"), scheduler="tcp://127.0.0.1:9")
    assert res.exit_status() == 2
    assert [d.code for d in res.diagnostics] == ["E901"] and "cannot reach" in res.diagnostics[0].message


@pytest.mark.parametrize("address", ["foo", "tcp://", "tcp://h:notaport", "http://127.0.0.1:8786", "inproc://x",
                                     "tcp://[::1:8786", "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536", ""])
def test_a_malformed_scheduler_address_is_a_usage_error_at_once(tmp_path, address):
    lib = _library(tmp_path, ["a"])
    start = time.monotonic()
    res = build(str(lib / "matc.toml"), scheduler=address)
    assert res.exit_status() == 2 and not res.made
    assert [d.code for d in res.diagnostics] == ["E901"] and "is not an address like tcp://HOST:PORT" in \
        res.diagnostics[0].message
    assert time.monotonic() - start < 5 and not (lib / "out").exists()


def test_an_empty_scheduler_on_the_command_line_builds_nothing(tmp_path):
    from cli_support import matc
    lib = _library(tmp_path, ["a"])
    r = matc("build", "--scheduler", "", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E901" in err and "Traceback" not in err, err
    assert not (lib / "out").exists()


@pytest.mark.slow
def test_no_worker_at_the_start_says_it_waits_and_gives_up(tmp_path):
    from cli_support import matc
    cluster = Cluster(tmp_path, workers=0)
    try:
        lib = _library(tmp_path, ["a"])
        shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", lib / "materials" / "common.mat")
        start = time.monotonic()
        r = matc("build", "--scheduler", cluster.address, "--worker-wait", "2", cwd=lib)
        err = r.stderr.decode()
        assert r.returncode == 2, err
        assert f"matc build: waiting for a Dask worker at {cluster.address}" in err
        assert "E901" in err and "no Dask worker" in err and "Traceback" not in err, err
        assert time.monotonic() - start < 40
    finally:
        cluster.close()


@pytest.mark.slow
def test_every_worker_killed_mid_build_gives_up_with_the_record_saved(tmp_path, cluster, capfd):
    lib = _library(tmp_path, [f"w{i}" for i in range(6)])
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", lib / "materials" / "common.mat")
    notes = []

    def on_made(made):
        for w in cluster.workers:
            if w.poll() is None:
                w.kill()
                w.wait(30)

    res = build(str(lib / "matc.toml"), scheduler=cluster.address, on_made=on_made, on_note=notes.append,
                worker_wait=2)
    assert res.exit_status() == 2 and [d.code for d in res.diagnostics] == ["E901"], [m.report for m in res.made]
    assert any(n.startswith("waiting for a Dask worker") for n in notes), notes
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    done = {m.out for m in res.made if m.status == 0}
    assert done and set(rec["outputs"]) == done
    # Dask's own log lines come through on_note, never raw on standard error
    assert " - distributed." not in capfd.readouterr().err
