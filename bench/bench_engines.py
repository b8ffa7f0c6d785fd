"""The bake engines against each other and against the bare GL dispatch, in
one run on one machine (numbers only; nothing here is a test).

    python bench/bench_engines.py [--size 2048] [--repeat 3] [--material bench/materials/noise_ramp_light.mat]

Prints, best of --repeat runs each, the runs of different kinds interleaved
so that load from other processes falls on all of them alike:

* bare GL: the compute form's dispatch over the whole plane plus its
  read-back (gl_engine.bake_image_gl's run time; shader compiled before);
* gl engine: bake.bake_array with engine gl (compute form, band by band);
* numpy, band workers: bake.bake_array with the numpy evaluator, its bands
  in band worker processes already started (matc.engines.workers: one per
  CPU, as a process that has baked before has them), their CPU time counted;
* numpy, one process: the same with $MATC_BAKE_PROCESSES=1;
* matc bake: the whole command with its default engine (auto), a half EXR,
  in a fresh interpreter (python start, imports, compile, GLSL, shader
  compile, bake, write) and in-process (cli main, the interpreter warm).
  The fresh interpreter runs twice: as the environment says (where
  $PYTHONDONTWRITEBYTECODE is set, it compiles matc's sources every time) and
  with its bytecode cached (in a temporary $PYTHONPYCACHEPREFIX, warmed
  before the runs), as an installed matc runs;
* the same two bakes (bake_to_file, auto and numpy) at twice the side, to
  show how the time scales with the pixels (4x), and the fresh command and
  the bare dispatch at twice the side (the command's fixed cost, interpreter
  start and imports, shared by 4x the pixels);
* the EXR write alone (the bake's pixels, half, zip).

And the ratios the issue sets targets for: matc bake / bare GL (<= 1.5), numpy
/ gl (<= 1.5), and time(2 x side) / time(side) / 4 (1 is linear).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--material", default=str(ROOT / "bench" / "materials" / "noise_ramp_light.mat"),
                    help="default: the noise+ramp+light material the targets were set on (marble before its veins)")
    args = ap.parse_args()

    import numpy as np
    from matc.engines.bands import BakeSettings, bake_array
    from matc.run.set_baker import bake_to_file, map_encoding
    from matc.imageio.files import ImageWriter
    from matc.cli import main as cli_main
    from matc.compiler import compile_paths
    from matc.ir.context import BakeContext
    from matc.engines.gl_compute import Timings, bake_image_gl, gl_refusal, gl_context
    from matc.engines import workers

    why = gl_refusal()
    if why is not None:
        print(f"bench_engines: no GL here ({why}); only numpy would run")
        return 2
    (m,) = compile_paths([args.material]).program.materials
    n, ctx = args.size, BakeContext()
    print(f"material {Path(args.material).name}, {n}x{n}, float32, 1 sample; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    print(f"driver: {gl_context().info['GL_RENDERER']}")
    s = BakeSettings(width=n, height=n)
    pool = workers.pool()
    if pool is None or not pool.wait_ready(120):
        print("bench_engines: no band worker could start here")
        return 2
    bake_image_gl(m, width=64, height=64, context=ctx)                       # compile, warm
    bake_array(m, BakeSettings(width=64, height=64, engine="gl"), ctx)
    bake_array(m, BakeSettings(width=64, height=64), ctx)

    times: dict[str, list[float]] = {}
    cpus: dict[str, list[float]] = {}       # CPU seconds of each run, this process's and its children's

    def timed(label, fn):
        t, c = time.perf_counter(), _cpu()
        out = fn()
        times.setdefault(label, []).append(time.perf_counter() - t)
        cpus.setdefault(label, []).append(_cpu() - c)
        return out

    def bare(side=n, label="bare GL dispatch + read-back"):
        tm = Timings()
        c = _cpu()
        img = bake_image_gl(m, width=side, height=side, context=ctx, timings=tm)
        times.setdefault(label, []).append(tm.run_s)
        cpus.setdefault(label, []).append(_cpu() - c)
        return img

    def one_process(fn):
        os.environ["MATC_BAKE_PROCESSES"] = "1"
        try:
            return fn()
        finally:
            del os.environ["MATC_BAKE_PROCESSES"]

    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "m.exr")
        # one sample, as the bare dispatch (the default, --samples auto, may take more for a sharp material)
        cmd = ["bake", args.material, "--size", str(n), "--samples", "1", "-q", "-o", out]
        cmd2 = ["bake", args.material, "--size", str(2 * n), "--samples", "1", "-q", "-o", out]
        cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        cached["PYTHONPYCACHEPREFIX"] = os.path.join(d, "pycache")
        subprocess.run([sys.executable, "-m", "matc", *cmd], check=True, cwd=str(ROOT), env=cached)
        for _ in range(args.repeat):
            ref = bare()
            gl = timed("gl engine (compute, bands)", lambda: bake_array(m, s.__class__(**{**s.to_json(),
                                                                                          "engine": "gl"}), ctx))
            num = timed("numpy, band workers", lambda: bake_array(m, s, ctx))
            one = timed("numpy, one process", lambda: one_process(lambda: bake_array(m, s, ctx)))
            timed("matc bake, fresh python", lambda: subprocess.run([sys.executable, "-m", "matc", *cmd],
                                                                    check=True, cwd=str(ROOT)))
            timed("matc bake, fresh, bytecode cached", lambda: subprocess.run(
                [sys.executable, "-m", "matc", *cmd], check=True, cwd=str(ROOT), env=cached))
            timed("matc bake, in-process", lambda: _quietly(cli_main, cmd))
            bare(2 * n, f"bare GL {2 * n}")
            timed(f"matc bake {2 * n}, fresh, cached", lambda: subprocess.run(
                [sys.executable, "-m", "matc", *cmd2], check=True, cwd=str(ROOT), env=cached))
            for side in (n, 2 * n):
                for eng in ("auto", "numpy"):
                    timed(f"bake_to_file {eng} {side}", lambda: bake_to_file(
                        m, BakeSettings(width=side, height=side, engine=eng), out, ctx))

            def write_only():
                w = ImageWriter(out, out, map_encoding(out, s.role, s), s.channels, n, n, {})
                w.write(0, n, num)
                w.close()
            timed("EXR write alone (half, zip)", write_only)
    best = {k: min(v) for k, v in times.items()}
    cpu = {k: cpus[k][times[k].index(v)] for k, v in best.items()}     # of the best run
    for k, v in best.items():
        print(f"{k:34s} {v:8.3f} s  cpu {cpu[k]:7.3f} s   (runs: {', '.join(f'{x:.3f}' for x in times[k])})")
    with np.errstate(all="ignore"):
        same = all(np.array_equal(ref.view(np.uint32), a.view(np.uint32)) for a in (gl, num, one))
    bare_s = best["bare GL dispatch + read-back"]
    print(f"pixels of bare GL, gl engine and numpy bit for bit equal: {same}")
    gl_s = best["gl engine (compute, bands)"]
    fresh = best["matc bake, fresh, bytecode cached"]
    print(f"ratio matc bake (in-process) / bare GL     {best['matc bake, in-process'] / bare_s:6.2f}   (target <= 1.5)")
    print(f"ratio matc bake (fresh, bytecode cached) / bare GL  {fresh / bare_s:6.2f}   "
          f"(its fixed cost, fresh - in-process: {fresh - best['matc bake, in-process']:.3f} s)")
    print(f"ratio matc bake (fresh python) / bare GL   {best['matc bake, fresh python'] / bare_s:6.2f}")
    print(f"ratio at {2 * n}^2, matc bake (fresh, cached) / bare GL   "
          f"{best[f'matc bake {2 * n}, fresh, cached'] / best[f'bare GL {2 * n}']:6.2f}")
    print(f"ratio numpy (band workers) / gl engine     {best['numpy, band workers'] / gl_s:6.2f}   (target <= 1.5)")
    print(f"ratio numpy (one process) / gl engine      {best['numpy, one process'] / gl_s:6.2f}")
    print(f"cpu ratio numpy (band workers) / gl engine {cpu['numpy, band workers'] / cpu['gl engine (compute, bands)']:6.2f}"
          f"   (the CPU time each takes)")
    print(f"cpu ratio numpy (one process) / gl engine  {cpu['numpy, one process'] / cpu['gl engine (compute, bands)']:6.2f}")
    for eng in ("auto", "numpy"):
        r = best[f"bake_to_file {eng} {2 * n}"] / best[f"bake_to_file {eng} {n}"] / 4
        print(f"scaling {eng:5s} {2 * n}^2 / {n}^2 / 4            {r:6.2f}   (1 is linear)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


def _cpu() -> float:
    """CPU seconds so far of this process (GL driver threads included), of
    its waited-for children (the fresh `matc bake` runs; not counted where
    there is no ``resource`` module) and of its band workers (read from
    /proc; not counted where there is none)."""
    try:
        import resource
    except ImportError:
        return time.process_time() + _workers_cpu()
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime + _workers_cpu()


def _workers_cpu() -> float:
    from matc.engines import workers
    pool, total = workers.running(), 0.0
    for w in (pool.workers.values() if pool else ()):
        try:
            fields = Path(f"/proc/{w.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")    # utime, stime
        except (OSError, ValueError, IndexError, AttributeError):
            continue
    return total


def _quietly(fn, argv):
    try:
        fn(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            raise


if __name__ == "__main__":
    raise SystemExit(main())
