#!/usr/bin/env python3
"""Lint throughput and start-up, as the issue asks: prints numbers, asserts nothing.

  python bench/bench_lint.py [--files 1000]

1. Generates a corpus of N stdlib-size material files (each a variation of the
   bundled materials) and times one `matc lint` process over all of them.
2. Times `matc lint` on one file, as a whole process (best of 7), and the
   bare interpreter start-up for comparison.
"""
from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TEMPLATE = '''# generated material {i}
fn tint(x, c) = x * c

material gen{i} {{
    uv    = geometry("map_u", "map_v", "")
    n     = noise({noise}, uv * {scale})
    veins = ramp(n, channel: red, mode: {mode}) {{
        0.0: rgb({a}, {a}, 0.12)
        0.5: #d9d9cc
        1.0: rgb(1, 1, 1)
    }}
    lit   = tint(veins, light(direct_and_ambient, falloff: {f}))
    gloss = reflection(falloff: 0.2) * {g}
    output color(front: lit + gloss, back: lit)
    output displacement(front: n * 0.02)
}}
'''


def run(cmd):
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    return time.perf_counter() - t, p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=1000)
    args = ap.parse_args()
    rnd = random.Random(1)
    with tempfile.TemporaryDirectory() as d:
        paths = []
        for i in range(args.files):
            p = Path(d) / f"gen{i}.mat"
            p.write_text(TEMPLATE.format(i=i, noise=rnd.choice(["perlin", "point", "perlin_signed"]),
                                         scale=rnd.randint(2, 16), mode=rnd.choice(["linear", "smooth", "square"]),
                                         a=round(rnd.random(), 3), f=round(rnd.random(), 3),
                                         g=round(rnd.random(), 3)))
            paths.append(str(p))
        # Byte-compile matc first, as an installed package is: with
        # PYTHONDONTWRITEBYTECODE set (it is on these machines) every run would
        # otherwise recompile the modules it imports.
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "matc")], env=env,
                       capture_output=True)
        matc = [sys.executable, "-m", "matc"]
        run(matc + ["lint", paths[0]])  # warm the grammar cache and the page cache
        wall, p = run(matc + ["lint", *paths])
        print(f"lint corpus: {args.files} files in {wall:.2f} s wall "
              f"({wall / args.files * 1000:.2f} ms/file), exit {p.returncode}; target <= 3 s")
        one = [run(matc + ["lint", paths[0]])[0] for _ in range(7)]
        bare = [run([sys.executable, "-c", "pass"])[0] for _ in range(7)]
        print(f"lint one file: best {min(one) * 1000:.0f} ms, median {statistics.median(one) * 1000:.0f} ms "
              f"(python -c pass: best {min(bare) * 1000:.0f} ms); target <= 150 ms")
        imp = subprocess.run([sys.executable, "-c",
                              "import sys, matc.commands.lint_cmd, matc.compiler;"
                              "print(int('numpy' in sys.modules), int('OpenImageIO' in sys.modules))"],
                             capture_output=True, text=True).stdout.split()
        print(f"numpy imported on the lint path: {'yes' if imp[:1] == ['1'] else 'no'}; "
              f"OpenImageIO: {'yes' if imp[1:2] == ['1'] else 'no'}")


if __name__ == "__main__":
    main()
