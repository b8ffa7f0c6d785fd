"""The numpy evaluator against the GLSL back-end on the OpenGL driver (Mesa
llvmpipe on the CPU here, a GPU where there is one), in one run on one
machine: a 2048 x 2048 bake of a noise + ramp + light material.

    python bench/bench_gl.py [--size 2048] [--material matc/data/stdlib_materials/marble.mat]

Prints, for the same material, context and pixels:

* numpy: ``bake.bake_array`` with the numpy engine (float32, 1 sample);
* gl compute: the compute form as shipped, one dispatch into an rgba32f image
  (``gl_engine.bake_image_gl``), shader compile excluded, read-back included;
* gl engine: ``matc bake --engine gl`` (the compute form, band by band),
  compile excluded;
* the driver's compile time for the compute shader (first compile, no cache),
  and matc's GLSL emission time;
* the ratio numpy / gl compute, and the largest difference between them.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--material", default=str(ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"))
    args = ap.parse_args()
    # The compile time asked for is a first compile: no Mesa shader disk cache.
    os.environ.setdefault("MESA_SHADER_CACHE_DISABLE", "true")

    import numpy as np
    from matc.engines.bands import BakeSettings, bake_array
    from matc.backends.glsl import emit_glsl
    from matc.compiler import compile_paths
    from matc.ir.context import BakeContext
    from matc.engines.gl_compute import GlUnavailable, _compile, bake_image_gl, gl_context
    from matc.ir.fragments import Program

    try:
        ctx = gl_context()
    except GlUnavailable as e:
        print(f"bench_gl: {e}")
        return 2
    res = compile_paths([args.material])
    (m,) = res.program.materials
    n = args.size
    context = BakeContext()
    kinds = sorted({type(f).__name__ for f in m.fragments.values()})
    print(f"material {m.name} ({', '.join(kinds)}), {n}x{n}, float32, 1 sample")
    print(f"driver: {ctx.info['GL_RENDERER']}  ({ctx.info['GL_VERSION']})")

    t = time.perf_counter()
    src = emit_glsl(Program((m,)), form="compute", material=m.name, context=context).source
    emit_s = time.perf_counter() - t
    t = time.perf_counter()
    _, sh = _compile(src, None)
    compile_s = time.perf_counter() - t
    sh.release()

    bake_image_gl(m, width=64, height=64, context=context)         # compiles and caches the shader
    t = time.perf_counter()
    gl_img = bake_image_gl(m, width=n, height=n, context=context)
    gl_s = time.perf_counter() - t

    s = BakeSettings(width=n, height=n)
    t = time.perf_counter()
    ref = bake_array(m, s, context)
    numpy_s = time.perf_counter() - t

    import dataclasses
    bake_array(m, dataclasses.replace(s, width=64, height=64, engine="gl"), context)   # compile
    t = time.perf_counter()
    eng = bake_array(m, dataclasses.replace(s, engine="gl"), context)
    engine_s = time.perf_counter() - t

    with np.errstate(all="ignore"):
        d_img = float(np.nanmax(np.abs(gl_img - ref) / np.maximum(1.0, np.abs(ref))))
        d_eng = float(np.nanmax(np.abs(eng - ref) / np.maximum(1.0, np.abs(ref))))
    print(f"numpy evaluator      {numpy_s:8.3f} s")
    print(f"gl compute (image)   {gl_s:8.3f} s   ratio numpy/gl {numpy_s / gl_s:6.2f}   max rel diff {d_img:.2e}")
    print(f"gl engine (bands)    {engine_s:8.3f} s   ratio numpy/gl {numpy_s / engine_s:6.2f}   max rel diff {d_eng:.2e}")
    print(f"shader compile       {compile_s * 1000:8.1f} ms  (driver, compute form, {len(src)} bytes of GLSL)")
    print(f"GLSL emission        {emit_s * 1000:8.1f} ms  (matc)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
