"""matc build on a library: 10 materials x 4 maps at 1024² (color and
displacement, EXR and PNG), made by one process, by every local core, and
by a Dask cluster of two local workers, in one run; then a no-change
rebuild, and a rebuild after touching one imported file.

    python bench/bench_build.py [--size 1024] [--materials 10]

Prints wall times, the per-task overhead (wall time of a build of 1x1
targets divided by their number), and peak memory (RSS) of the client and
the workers.  Needs matc[dask] for the cluster rows.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MATERIAL = """import "shared.mat"
material m{i} {{
    h = turbulence(geometry("map_u") * {k} + geometry("map_v") * {j})
    output color(front: warm(h))
    output displacement(front: h)
}}
"""
SHARED = 'import "common.mat"\nfn warm(x) = x * rgb(0.9, 0.6, 0.3)\n'


def library(where: Path, n: int, size: str) -> Path:
    (where / "materials").mkdir(parents=True)
    shutil.copy(ROOT / "matc" / "data" / "stdlib_materials" / "common.mat", where / "materials" / "common.mat")
    (where / "materials" / "shared.mat").write_text(SHARED)
    for i in range(n):
        (where / "materials" / f"m{i}.mat").write_text(MATERIAL.format(i=i, k=i + 2, j=(i % 3) + 1))
    (where / "matc.toml").write_text(
        '[build]\nout = "out/{material}_{map}.{ext}"\n\n[[build.target]]\nsources = ["materials/m*.mat"]\n'
        f'maps = ["color", "displacement"]\nsizes = ["{size}"]\nformats = ["exr", "png"]\n')
    return where


def run(argv, cwd) -> tuple[float, float]:
    """(wall seconds, peak RSS MiB of the matc process and its children)."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "matc", *argv], cwd=cwd, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"matc {' '.join(argv)} failed:\n{r.stderr}")
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return wall, peak


class Cluster:
    def __init__(self, where: Path, workers: int = 2):
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.file = where / "scheduler.json"
        self.procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                                        "127.0.0.1", "--port", "0", "--dashboard-address", "127.0.0.1:0",
                                        "--scheduler-file", str(self.file)], env=env, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)]
        while not self.file.exists():
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]
        self.procs += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", self.address,
                                         "--nworkers", "1", "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                                         "--dashboard-address", "127.0.0.1:0"], env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                       for _ in range(workers)]
        from distributed import Client
        with Client(self.address, timeout=30) as c:
            c.wait_for_workers(workers, timeout=60)

    def worker_peaks(self) -> list[float]:
        from distributed import Client
        with Client(self.address, timeout=30) as c:
            info = c.scheduler_info()["workers"]
            return [w["metrics"]["memory"] / (1 << 20) for w in info.values()]

    def close(self):
        for p in self.procs:
            p.kill()
            p.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="1024")
    ap.add_argument("--materials", type=int, default=10)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="matc-bench-build-"))
    try:
        targets = a.materials * 4
        print(f"library: {a.materials} materials x 4 maps at {a.size}² = {targets} targets "
              f"({os.cpu_count()} cores)")
        rows = []
        one, _ = run(["build", "-q", "-j", "1"], library(tmp / "one", a.materials, a.size))
        rows.append(("one process (-j 1)", one))
        allc, _ = run(["build", "-q"], library(tmp / "all", a.materials, a.size))
        rows.append((f"all local cores (-j {os.cpu_count()})", allc))
        try:
            cluster = Cluster(tmp)
        except ImportError:
            cluster = None
        if cluster is not None:
            try:
                dist, _ = run(["build", "-q", "--scheduler", cluster.address],
                              library(tmp / "dask", a.materials, a.size))
                rows.append(("Dask, 2 local workers", dist))
                peaks = cluster.worker_peaks()
                tiny, _ = run(["build", "-q", "--scheduler", cluster.address],
                              library(tmp / "tiny", a.materials, "1"))
            finally:
                cluster.close()
        for name, wall in rows:
            print(f"  {name:28s} {wall:7.2f} s   {wall / one:5.2f} x one process")
        if cluster is not None:
            print(f"  Dask per-target overhead (1x1 targets): {tiny / targets * 1e3:.0f} ms; "
                  f"worker memory after the build: {', '.join(f'{p:.0f}' for p in peaks)} MiB")
        same = all((tmp / "all" / "out" / f).read_bytes() == (tmp / "dask" / "out" / f).read_bytes()
                   for f in os.listdir(tmp / "all" / "out")) if cluster is not None else None
        print(f"  distributed outputs byte-identical to local: {same}")
        nochange, _ = run(["build", "-q"], tmp / "all")
        print(f"  no-change rebuild: {nochange:.2f} s")
        shared = tmp / "all" / "materials" / "shared.mat"
        shared.write_text(SHARED.replace("0.9", "0.8"))
        plan = subprocess.run([sys.executable, "-m", "matc", "build", "--dry-run"], cwd=tmp / "all",
                              capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
        touched, _ = run(["build", "-q"], tmp / "all")
        print(f"  after editing shared.mat: {len(plan.stdout.splitlines())} of {targets} remade in {touched:.2f} s")
        (tmp / "all" / "materials" / "m0.mat").write_text(
            MATERIAL.format(i=0, k=2, j=1).replace('import "shared.mat"', 'import "common.mat"\nfn warm(x) = x'))
        plan = subprocess.run([sys.executable, "-m", "matc", "build", "--dry-run"], cwd=tmp / "all",
                              capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
        print(f"  after editing m0.mat: {len(plan.stdout.splitlines())} of {targets} would be remade")
        print(f"  client peak RSS (largest matc process of this run): "
              f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024:.0f} MiB")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
