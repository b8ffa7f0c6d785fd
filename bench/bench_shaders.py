"""Shader generation time per stdlib material, for each shader target: what
matc itself spends (the graph already compiled; the GLSL printed in the
Vulkan dialect, as every target starts from), against the 20 ms budget, and
with --tools the whole target, glslang, spirv-val and SPIRV-Cross included.

    python bench/bench_shaders.py [--repeat 5] [--tools] [--material NAME]

Prints one line per material: the best of --repeat runs of each, in ms of
CPU time (the tools: wall time), and the largest; exit status 1 when a material's generation is over budget.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
BUDGET_MS = 20.0


def _best_ms(fn, repeat: int, clock=time.process_time) -> float:
    """The best of ``repeat`` runs of ``fn``, in ms of ``clock``: this process's
    CPU time by default (the 2-core machine is shared; its wall clock is not
    matc's), each run with the literal cache empty, as a fresh process has it."""
    from matc.backends.glsl import literals
    best = float("inf")
    for _ in range(repeat):
        literals._LITERALS.clear()
        t = clock()
        fn()
        best = min(best, clock() - t)
    return best * 1000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tools", action="store_true", help="also time spirv, hlsl and msl with their tools")
    ap.add_argument("--material", action="append", help="only this stdlib material (repeatable)")
    args = ap.parse_args(argv)
    from matc.backends.glsl import emit_glsl
    from matc.backends.shaders import emit_shader
    from matc.compiler import compile_paths

    paths = sorted(p for p in (ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")
                   if p.name != "common.mat" and (not args.material or p.stem in args.material))
    forms = ("function", "fragment", "compute")
    print(f"{'material':16s} " + " ".join(f"{f:>9s}" for f in forms)
          + ("   spirv    hlsl     msl  (ms, with tools)" if args.tools else "  (ms, generation)"))
    worst = 0.0
    for p in paths:
        program = compile_paths([str(p)]).program
        gen = [_best_ms(lambda f=f: emit_glsl(program, form=f, dialect="vulkan"), args.repeat) for f in forms]
        worst = max(worst, *gen)
        line = f"{p.stem:16s} " + " ".join(f"{t:9.2f}" for t in gen)
        if args.tools:
            line += " " + " ".join(f"{_best_ms(lambda t=t: emit_shader(program, t), 1, time.perf_counter):7.0f}"
                                   for t in ("spirv", "hlsl", "msl"))
        print(line, flush=True)
    print(f"largest generation time {worst:.2f} ms (budget {BUDGET_MS:.0f} ms)")
    return 0 if worst <= BUDGET_MS else 1


if __name__ == "__main__":
    sys.exit(main())
