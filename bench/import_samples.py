"""What matc import does with each sample VML file (and, with --fuzz N, with N
random mutations of them): materials and fragments read, diagnostics by code,
whether the decompiled source compiles back to the same graphs, and time.

    python bench/import_samples.py [VML...] [--fuzz N] [--seed S]
"""
from __future__ import annotations

import argparse
import random
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from matc.backends.decompile import decompile          # noqa: E402
from matc.ir.graph import same_graph          # noqa: E402
from matc.frontend.loader import load_source              # noqa: E402
from matc.readers.vml import load_vml_scene              # noqa: E402
from matc.passes import run_pipeline                      # noqa: E402


def one(path: Path) -> dict:
    data = path.read_bytes()
    t0 = time.perf_counter()
    res = load_vml_scene(data, str(path))
    t1 = time.perf_counter()
    out = decompile(res.materials)
    back = load_source(out.text, "<imported>").materials
    t2 = time.perf_counter()
    checks = Counter(d.code for m in res.materials for d in run_pipeline(m, optimise=False)[1])
    same = sum(same_graph(a, b) for a, b in zip(res.materials, back))
    return {"file": path.name, "bytes": len(data), "materials": len(res.materials),
            "fragments": sum(len(m.fragments) for m in res.materials), "bitmaps": len(res.bitmaps),
            "read": Counter(d.code for d in res.diagnostics), "checks": checks,
            "approximated": len(out.diagnostics), "same_graph": f"{same}/{len(res.materials)}",
            "ms_read": (t1 - t0) * 1e3, "ms_decompile_recompile": (t2 - t1) * 1e3, "source_lines": out.text.count("\n")}


_VALUES = ["", " ", "1.0f", "1,5", ".5", "1e400", "-0.0", "nan", "1.#INF", "0x1p3", "abc", "f0", "f1", "f99",
           "n4", "n999", "VN_M_BLEND_DOT", "VN_M_LIGHT_BACK", "3", "-1", "65535", "map_uu", "1 2", "1 2 3 4",
           "\u00e9\u00e9", "x" * 40, "true", "2"]


def structured(rnd: random.Random, doc: bytes) -> bytes:
    """Well-formed mutations: replace element text, drop, duplicate or rename lines."""
    lines = doc.decode("latin-1").split("\n")
    for _ in range(rnd.randint(1, 6)):
        i = rnd.randrange(len(lines))
        k = rnd.randrange(4)
        line = lines[i]
        if k == 0 and ">" in line and "</" in line:
            a, b = line.index(">") + 1, line.index("</")
            if a <= b:
                lines[i] = line[:a] + rnd.choice(_VALUES) + line[b:]
        elif k == 1 and line.strip().startswith("<") and line.strip().endswith("/>"):
            del lines[i]
        elif k == 1 and "</" in line and line.strip().startswith("<") and line.count("<") == 2:
            del lines[i]
        elif k == 2:
            lines.insert(i, line)
        elif k == 3 and 'id="' in line:
            lines[i] = line.replace('id="', 'id="' + rnd.choice(["f", "n", "x", ""]) + str(rnd.randrange(12)) + '" x="', 1)
    return "\n".join(lines).encode("latin-1")


def fuzz(paths, n: int, seed: int) -> None:
    rnd = random.Random(seed)
    docs = [p.read_bytes() for p in paths]
    crashes, codes, converted, t0 = 0, Counter(), 0, time.perf_counter()
    checked = mismatches = 0
    for it in range(n):
        if it % 2:      # half structured: XML stays well formed, values and elements go wrong
            b = bytearray(structured(rnd, rnd.choice(docs)))
            mutations = 0
        else:
            b = bytearray(rnd.choice(docs))
            mutations = rnd.randint(1, 8)
        for _ in range(mutations):
            p = rnd.randrange(len(b)) if b else 0
            k = rnd.randrange(3)
            if k == 0 and b:
                b[p] = rnd.randrange(256)
            elif k == 1:
                del b[p:p + rnd.randrange(1, 32)]
            else:
                b[p:p] = bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 8)))
        try:
            res = load_vml_scene(bytes(b), "fuzz.vml")
            out = decompile(res.materials)
            back = load_source(out.text, "<imported>").materials
            converted += len(res.materials)
            if not out.diagnostics:
                for a, b2 in zip(res.materials, back):
                    checked += 1
                    if not same_graph(a, b2):
                        mismatches += 1
                        print(f"  round trip differs for material {a.name!r}")
            codes.update(d.code for d in res.diagnostics)
        except Exception as e:     # the promise is that this never happens
            crashes += 1
            print(f"  crash: {type(e).__name__}: {e}")
    dt = time.perf_counter() - t0
    print(f"fuzz: {n} mutated inputs (seed {seed}), {crashes} exceptions, {converted} materials converted, "
          f"{checked} exact round trips checked ({mismatches} differ), {dt:.1f} s; "
          f"diagnostics: {dict(codes.most_common())}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--fuzz", type=int, default=0)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    files = a.files or sorted((ROOT.parent / "shared" / "vml").glob("*.vml"))
    for p in files:
        r = one(p)
        print(f"{r['file']}: {r['bytes']} bytes, {r['materials']} materials, {r['fragments']} fragments, "
              f"{r['bitmaps']} bitmaps; reading: {dict(r['read']) or 'clean'}; checks: {dict(r['checks']) or 'clean'}; "
              f"{r['source_lines']} source lines, {r['approximated']} approximations, same graph {r['same_graph']}; "
              f"read {r['ms_read']:.1f} ms, decompile+recompile {r['ms_decompile_recompile']:.1f} ms")
    if a.fuzz:
        fuzz(files, a.fuzz, a.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
