"""Long fuzz run of the GLSL back-end against the evaluator: random graphs
(tests/strategies.py) with extreme constants, executed on the OpenGL driver
and compared at extreme and random points (the test suite runs 40).

    python bench/fuzz_glsl.py [--examples 2000] [--seed 0]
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
    ap.add_argument("--examples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from hypothesis import HealthCheck, given, seed, settings, strategies as st
    from matc.engines.gl_compute import gl_available
    import test_glsl_gl as t

    ok, why = gl_available()
    if not ok:
        print(f"fuzz_glsl: {why}")
        return 2

    @seed(args.seed)
    @given(t._graphs(), st.integers(0, 2 ** 16))
    @settings(max_examples=args.examples, deadline=None, suppress_health_check=list(HealthCheck),
              database=None)
    def fuzz(m, s):
        t.check_random_graph(m, s)

    t0 = time.perf_counter()
    fuzz()
    print(f"fuzz_glsl: {args.examples} graphs agree ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
