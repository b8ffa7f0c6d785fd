"""Make targets: one target is one ``matc bake`` (through matc.build.run.run_bake),
run in a pool of processes on this machine, or on a Dask cluster
(matc.build.distributed).  A failing target never stops the others."""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from matc.build.manifest import Target, in_root
from matc.build.record import file_hash
from matc.build.run import bake_request, run_bake  # noqa: F401  (bake_request: matc.build.local's, before)


@dataclass(frozen=True)
class Made:
    """What making one target gave (sent back from a worker: plain data only)."""
    out: str
    status: int                     # matc bake's exit status; 0 made
    report: str = ""                # its diagnostics, rendered as matc bake prints them
    inputs: dict = field(default_factory=dict)   # relative path -> sha256 of what it read


def _relative(root: str, path: str) -> str:
    """A path for the record: relative to the manifest's folder when inside it."""
    real_root = os.path.realpath(root)
    real = os.path.realpath(path)
    try:
        if os.path.commonpath([real, real_root]) == real_root:
            return os.path.relpath(real, real_root).replace(os.sep, "/")
    except ValueError:
        pass
    return real


def target_inputs(target: Target, root: str, known: dict, imports, bitmaps) -> dict:
    """What the record keeps of a bake's inputs (relative path -> sha256 or
    MISSING): ``known`` (target.files(), hashed before the bake), the files its
    imports read, bitmaps, and where a file would shadow an import (record.shadows)."""
    from matc.build.record import MISSING, resolution, shadows
    inputs = {_relative(root, in_root(root, p)): h for p, h in known.items()}
    inputs.update({_relative(root, p): file_hash(p) for p in (*imports, *bitmaps)})
    search = resolution(in_root(root, target.source)).get("search", [])
    inputs.update({_relative(root, p): MISSING for p in shadows([in_root(root, target.source)], imports, search)})
    return inputs


def make_target(target: Target, root: str) -> Made:
    """Bake ``target`` (in whatever process this runs); never raises."""
    from matc.report import format_text
    try:
        known = {p: file_hash(in_root(root, p)) for p in target.files()}
        make_folders(target, root)
        ran = run_bake(target, root)
        inputs = target_inputs(target, root, known, ran.imports, ran.bitmaps)
        return Made(target.out, ran.status, format_text(ran.diagnostics, sources=ran.sources), inputs)
    except Exception as e:          # a target that breaks fails alone (and says how)
        return Made(target.out, 2, f"matc build: {target.out}: {type(e).__name__}: {e}\n")


def make_folders(target: Target, root: str, place=lambda p: p) -> None:
    """The folders of every file ``target`` writes (put where ``place`` says)."""
    for path in target.paths:
        os.makedirs(os.path.dirname(place(in_root(root, path))) or ".", exist_ok=True)


class Progress:
    """One line on a terminal's stderr for the whole build: done/total,
    failures and the time left; nothing when stderr is not a terminal."""

    def __init__(self, total: int, enabled: Optional[bool] = None):
        self.total, self.done, self.failed = total, 0, 0
        self.start = time.monotonic()
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def __call__(self, made: Made) -> None:
        self.done += 1
        self.failed += made.status != 0
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.start
        left = elapsed / self.done * (self.total - self.done)
        n = 30 * self.done // max(1, self.total)
        fail = f", {self.failed} failed" if self.failed else ""
        sys.stderr.write(f"\rbuilding [{'#' * n}{'.' * (30 - n)}] {self.done}/{self.total}{fail}, "
                         f"ETA {int(left) // 60}:{int(left) % 60:02d}\033[K")
        sys.stderr.flush()

    def end(self) -> None:
        if self.done:
            self.clear()

    def clear(self) -> None:
        """Take the line off the terminal (before another line is written; the next target redraws it)."""
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def _pool_context():
    import multiprocessing
    # Not fork: forking a process that has run threads (OpenEXR's pool, GL)
    # can deadlock the child on an inherited lock.
    for method in ("forkserver", "spawn"):
        try:
            return multiprocessing.get_context(method)
        except ValueError:
            continue
    return None


def _worker_start(environment: dict) -> None:
    """In each worker: the build's environment as it is now (a forkserver
    started by an earlier build of this process hands its children the
    environment of that time: a library caller's or a test's later settings,
    MATC_BASIS_DIR say, were missing); SIGINT is the parent's to handle (it stops the build);
    SIGTERM, the parent's way to stop a worker, still cleans up a file being written.
    The build already runs a target per core: a target's bake starts no band
    workers of its own (matc.engines.workers), which would put cores x cores
    processes on the cores."""
    import signal
    os.environ.clear()
    os.environ.update(environment)
    os.environ["MATC_BAKE_PROCESSES"] = "1"
    if hasattr(signal, "SIGINT"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _watch_parent()


def _watch_parent() -> None:
    """A worker whose build is gone (killed outright, SIGKILL) stops baking and
    ends, as on SIGTERM: nothing outlives the build.  (The parent's sentinel is
    the build's own process also under forkserver.)"""
    import multiprocessing
    import threading
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch():
        from multiprocessing.connection import wait
        try:
            wait([parent.sentinel])
        except (OSError, ValueError):
            return
        import signal
        if hasattr(signal, "SIGTERM"):
            os.kill(os.getpid(), signal.SIGTERM)    # a bake under way removes its temporary file
        time.sleep(10)
        os._exit(1)

    threading.Thread(target=watch, name="matc-build-parent", daemon=True).start()


def _make_in_worker(target: Target, root: str) -> Made:
    """make_target in a pool worker: a signal that stopped its bake (the file
    being written already removed) ends the worker, which would otherwise
    take the next target."""
    from matc.system.atomic import Interrupted
    try:
        return make_target(target, root)
    except Interrupted as e:
        os._exit(e.exit_status)


def run_local(targets: list[Target], root: str, jobs: int, on_made: Callable[[Made], None]) -> None:
    """Make ``targets`` on ``jobs`` processes (in this one when jobs is 1),
    calling ``on_made`` in this process as each one finishes, in the order
    they finish.  Ctrl-C, SIGTERM or SIGHUP (KeyboardInterrupt, Interrupted: see
    matc.build.plan) stop the workers and propagate; what finished before was
    passed to ``on_made``."""
    if jobs <= 1 or len(targets) <= 1:
        for t in targets:
            on_made(make_target(t, root))
        return
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(targets)), mp_context=_pool_context(),
                               initializer=_worker_start, initargs=(dict(os.environ),))
    try:
        pending = {pool.submit(_make_in_worker, t, root): t for t in targets}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                t = pending.pop(f)
                try:
                    made = f.result()
                except Exception as e:      # the worker process died (killed, out of memory)
                    made = Made(t.out, 2, f"matc build: {t.out}: the worker stopped: {type(e).__name__}: {e}\n")
                on_made(made)
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _stop(pool) -> None:
    """End a pool now: pending targets are dropped, running ones are sent
    SIGTERM (their half-written output is removed by matc.system.atomic)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        try:
            p.terminate()
        except (OSError, AttributeError):
            pass
    for p in processes:
        try:
            p.join(10)
        except (OSError, AttributeError, AssertionError):
            pass
