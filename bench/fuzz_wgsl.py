"""Long fuzz run of the WGSL back-end: random graphs (tests/strategies.py)
with extreme constants, each validated by naga in every form and executed on
the WebGPU device (Mesa's lavapipe here), compared with the float32
evaluator at extreme and random points and, where GL runs, with the GL
engine's exact values (the test suite runs a dozen).

    python bench/fuzz_wgsl.py [--examples 500] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from hypothesis import HealthCheck, given, seed, settings, strategies as st
    from matc.diagnostics import MatcError
    from matc.engines.wgpu_device import wgpu_refusal
    from matc.ir.fragments import Program
    import test_glsl_gl as glsl
    import test_wgpu_engine as engine
    import test_wgsl as backend
    from wgsl_support import assert_naga_ok

    why = wgpu_refusal()
    if why is not None:
        print(f"fuzz_wgsl: {why}")
        return 2

    @seed(args.seed)
    @given(glsl._graphs(), st.integers(0, 2 ** 16))
    @settings(max_examples=args.examples, deadline=None, suppress_health_check=list(HealthCheck),
              database=None)
    def fuzz(m, s):
        try:
            sources = backend.wgsl_sources(Program((m,)))
        except MatcError:
            sources = []
        for src in sources:
            assert_naga_ok(src)
        engine.check_random_graph(m, s)

    t0 = time.perf_counter()
    fuzz()
    print(f"fuzz_wgsl: {args.examples} graphs pass naga and agree ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
