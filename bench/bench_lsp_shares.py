"""matc lsp: the CPU time of each share of the 5,000-line file's open (the
file bench_lsp.py opens), linted in-process as a lint process lints it
(matc.lsp.lint_worker: warmed up, the collector tuned and making no pass
in a job), split into parse, lowering, findings and the rest; min and median
of ROUNDS rounds each.

    python bench/bench_lsp_shares.py [--rounds N] [ROOT ...]

The open's first diagnostics wait for the slower share, so that one is
what a change to the front end must make faster.  Each ROOT (a matc source
tree; default: this one) runs in a process of its own, all of them at the
same time: on a loaded 2-core machine a change of load then falls on each
alike, where runs one after the other can differ by 1.5x in CPU time alone
(caches and cores shared with other work).  With several ROOTs, each one's
figures are printed with their ratio to the first's.  Prints numbers,
asserts nothing."""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROUNDS = 9
PHASES = ("parse", "lower", "findings", "rest", "total")


def _timed(acc: dict, key: str, fn):
    def run(*args, **kwargs):
        t = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[key] = acc.get(key, 0.0) + time.process_time() - t
    return run


def _measure(rounds: int) -> dict:
    """{share: {phase: [CPU s of each round]}} in this process (the matc on its path)."""
    import gc
    from bench_lsp import big_mat
    from matc.frontend import incremental
    from matc.lsp import lint_worker
    from matc.system import collector
    text, path = big_mat(5000), str(Path(os.environ.get("TMPDIR", "/tmp")) / "bench-lsp-shares.mat")
    lint_worker._warm_up()
    collector.tune()
    collector.Deferred().start()        # a lint process's: no pass in a job
    acc: dict = {}
    incremental.parse_chunked = _timed(acc, "parse", incremental.parse_chunked)
    lower, findings = incremental.Session.lower, incremental.Session.findings
    incremental.Session.lower = lambda s, item, p, key, diags, scope, run: lower(
        s, item, p, key, diags, scope, _timed(acc, "lower", run))
    incremental.Session.findings = lambda s, material, compute: findings(s, material, _timed(acc, "findings", compute))
    out: dict = {k: {p: [] for p in PHASES} for k in (0, 1)}
    for _ in range(rounds):
        for k in (0, 1):
            gc.collect()                # what a lint process does while it waits
            acc.clear()
            session = incremental.Session()
            with session.active():
                session.share = (path, k, 2)
                t = time.process_time()
                lint_worker.lint_parts(text, path)
                acc["total"] = time.process_time() - t
            acc["rest"] = acc["total"] - sum(acc.get(p, 0.0) for p in PHASES[:3])
            for p in PHASES:
                out[k][p].append(acc.get(p, 0.0))
    return out


def _summary(got: dict) -> dict:
    """min and median (ms) of each share's phases, and of the slower share of each round."""
    slower = [max(a, b) for a, b in zip(got["0"]["total"], got["1"]["total"])]
    out = {f"share {k} {p}": (min(v) * 1e3, statistics.median(v) * 1e3) for k in ("0", "1") for p, v in got[k].items()}
    out["slower share"] = (min(slower) * 1e3, statistics.median(slower) * 1e3)
    return out


def main(roots: list[Path], rounds: int) -> None:
    procs = [subprocess.Popen([sys.executable, __file__, "--child", str(rounds)], stdout=subprocess.PIPE,
                              env={**os.environ, "PYTHONPATH": str(root)}) for root in roots]
    results = [_summary(json.loads(p.communicate()[0])) for p in procs]
    for root, r in zip(roots, results):
        print(f"{root}: CPU ms of the open's shares, min/median of {rounds}: "
              + ", ".join(f"{k} {a:.0f}/{b:.0f}" for k, (a, b) in r.items()))
    for root, r in zip(roots[1:], results[1:]):
        print(f"{root} / {roots[0]}: " + ", ".join(
            f"{k} {a / max(results[0][k][0], 1e-9):.2f}/{b / max(results[0][k][1], 1e-9):.2f}"
            for k, (a, b) in r.items()))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=ROUNDS, help=f"rounds of both shares (default {ROUNDS})")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)     # a ROOT's process: its figures as JSON
    ap.add_argument("roots", nargs="*", type=Path, metavar="ROOT",
                    help="matc source trees to measure (default: this one)")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_measure(args.child)))
    else:
        main([r.resolve() for r in args.roots] or [ROOT], args.rounds)
