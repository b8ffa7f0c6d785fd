"""The wgpu engine against the GL engine and numpy, in one run on one
machine, and the WGSL back-end's shader generation time per stdlib material
(numbers only; nothing here is a test).

    python bench/bench_wgpu.py [--size 2048] [--repeat 3] [--material bench/materials/noise_ramp_light.mat]

Prints the WebGPU adapter and the GL renderer, then, best of --repeat runs
each, the runs of different engines interleaved so that load from other
processes falls on all of them alike: bake_array of the material at
size x size with engine wgpu (WGSL compute form, tile by tile; lavapipe on a
CPU), gl (GLSL compute form; llvmpipe) and numpy (one process), each after
one warm-up bake (shader compiled, device made), and the ratios wgpu / gl
(the issue's target: <= 1.0) and wgpu / numpy, of wall and of CPU time
(this process's, the drivers' threads included: on a loaded machine the
CPU ratio says more).  Then emit_wgsl's time for
every stdlib material (the functions form, the literal memo emptied
first, as in a fresh ``matc compile``; CPU time, so that other processes'
load does not count; target <= 20 ms each), best of --repeat.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _engines(material, size: int) -> dict:
    """name -> a function baking the material once, for the engines present here."""
    from matc.engines.bands import BakeSettings, bake_array
    from matc.engines.gl_compute import gl_refusal
    from matc.engines.wgpu_device import wgpu_refusal

    out = {}
    for name, why in (("wgpu", wgpu_refusal()), ("gl", gl_refusal()), ("numpy", None)):
        if why is not None:
            print(f"{name}: not measured ({why})")
            continue
        settings = BakeSettings(width=size, height=size, engine=name)
        out[name] = (lambda s=settings: bake_array(material, s))
    return out


def _bake_times(material, size: int, repeat: int) -> tuple[dict, dict]:
    """(best wall seconds, best CPU seconds) by engine; CPU time is this
    process's, the drivers' threads (lavapipe, llvmpipe) and numpy's included."""
    engines = _engines(material, size)
    for fn in engines.values():         # warm-up: device, context, shader
        fn()
    best = {name: float("inf") for name in engines}
    cpu = dict(best)
    for _ in range(repeat):
        for name, fn in engines.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
            cpu[name] = min(cpu[name], time.process_time() - c0)
    return best, cpu


def _generation_times(repeat: int) -> list[tuple[str, float]]:
    from matc.backends.glsl import literals
    from matc.backends.wgsl import emit_wgsl
    from matc.compiler import compile_paths
    out = []
    for path in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")):
        if path.name == "common.mat":
            continue
        program = compile_paths([str(path)]).program
        emit_wgsl(program)
        best = float("inf")
        for _ in range(repeat):
            literals._LITERALS.clear()      # cold, as in a fresh `matc compile`
            t0 = time.process_time()        # CPU time: the machine's load does not count
            emit_wgsl(program)
            best = min(best, time.process_time() - t0)
        out.append((path.stem, best))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--material", default=str(ROOT / "bench" / "materials" / "noise_ramp_light.mat"))
    args = ap.parse_args()
    os.environ.setdefault("MATC_BAKE_PROCESSES", "1")       # numpy in this process: one engine, one process
    from matc.compiler import compile_paths
    from matc.engines.gl_compute import gl_available
    from matc.engines.wgpu_device import adapter_description, wgpu_refusal

    (material,) = compile_paths([args.material]).program.materials
    print(f"wgpu adapter: {adapter_description() if wgpu_refusal() is None else wgpu_refusal()}")
    print(f"GL renderer:  {gl_available()[1]}")
    print(f"{Path(args.material).name} at {args.size}x{args.size}, best of {args.repeat}:")
    best, cpu = _bake_times(material, args.size, args.repeat)
    for name, t in best.items():
        print(f"  {name:6} {t:8.3f} s   cpu {cpu[name]:8.3f} s")
    for other, target in (("gl", " (target <= 1.0)"), ("numpy", "")):
        if "wgpu" in best and other in best:
            print(f"  wgpu / {other:5} = {best['wgpu'] / best[other]:.2f} wall, {cpu['wgpu'] / cpu[other]:.2f} CPU"
                  f"{target}")
    gen = _generation_times(args.repeat)
    print("WGSL generation (functions form), CPU time, best of", args.repeat)
    for name, t in gen:
        print(f"  {name:16} {t * 1000:7.2f} ms")
    worst = max(gen, key=lambda g: g[1])
    print(f"  slowest: {worst[0]} {worst[1] * 1000:.2f} ms (target <= 20 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
