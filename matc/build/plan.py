"""A build, start to end: read the manifest, find what is stale, make it
(locally or on a cluster), keep the record consistent after every target."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from matc.build.local import Made, run_local
from matc.build.manifest import Target, in_root, read_manifest, resolve_materials
from matc.build.run import set_maps
from matc.build.record import Record
from matc.diagnostics import MatcError, Outcome
from matc.system.run_state import in_run

SAVE_EVERY_S = 1.0      # the record is rewritten at most this often during a build (and at its end)


@dataclass
class Built(Outcome):
    diagnostics: list = field(default_factory=list)
    planned: list = field(default_factory=list)     # (target, why) of every stale target
    fresh: list = field(default_factory=list)       # up-to-date targets
    made: list = field(default_factory=list)        # Made, in the order they finished
    record: Optional[str] = None

    @property
    def failed(self) -> list:
        return [m for m in self.made if m.status != 0]

    def exit_status(self) -> int:
        base = super().exit_status()
        if base:
            return base
        return 1 if self.failed else 0


@in_run
def build(manifest_path: str, *, force: bool = False, dry_run: bool = False, jobs: Optional[int] = None,
          scheduler: Optional[str] = None, on_made: Optional[Callable[[Made], None]] = None,
          on_plan: Optional[Callable[[list], None]] = None, allow_output_dirs: tuple = (),
          on_note: Optional[Callable[[str], None]] = None, worker_wait: Optional[float] = None) -> Built:
    """Make the stale targets of the manifest at ``manifest_path`` (every one
    with ``force``; none with ``dry_run``, which only plans).  ``jobs``: worker
    processes (default: every core); ``scheduler``: a Dask scheduler address
    (tcp://HOST:PORT) to run on instead.  ``on_plan(planned)`` is told what
    will be made, ``on_made(made)`` each result as it comes, ``on_note(line)``
    what a distributed build waits for and Dask's warnings.  Outputs and the
    record must lie inside the manifest's folder or ``allow_output_dirs``.
    ``worker_wait``: how long a distributed build waits with no worker
    (default WORKER_WAIT_S) before it gives up (E901)."""
    got = Built()
    try:
        if scheduler is not None:       # a usage error before anything is read
            from matc.build.distributed import check_address
            check_address(scheduler)
        manifest = read_manifest(manifest_path)
        targets, problems = resolve_materials(manifest, set_maps, allow=tuple(allow_output_dirs))
        if problems:
            raise MatcError(problems)
        guard_run(targets, manifest.root)
        record = Record.load(in_root(manifest.root, manifest.record))
        got.record = record.path
        hashes: dict = {}
        for t in targets:
            why = "--force" if force else record.stale(t, manifest.root, hashes)
            (got.planned.append((t, why)) if why else got.fresh.append(t))
        if on_plan:
            on_plan(got.planned)
        if dry_run or not got.planned:
            return got
        run = _runner(jobs, scheduler, on_note, worker_wait)
        _make(got, [t for t, _ in got.planned], manifest.root, record, run, on_made)
    except MatcError as e:
        got.diagnostics.extend(e.diagnostics)
    return got


def guard_run(targets: list[Target], root: str) -> None:
    """Every file the build may write, checked together against each other and
    every input named in the manifest (matc.system.atomic.guard_outputs: links
    followed, hard links found), before anything is written: E900 otherwise."""
    from matc.system.atomic import guard_outputs
    guard_outputs([in_root(root, p) for t in targets for p in t.paths],
                  dict.fromkeys(in_root(root, f) for t in targets for f in t.files()))


def _runner(jobs, scheduler, on_note, worker_wait) -> Callable:
    """run(targets, root, made): on this machine's processes or on the cluster."""
    if scheduler is None:
        return lambda targets, root, made: run_local(targets, root, jobs or os.cpu_count() or 1, made)
    from matc.build import WORKER_WAIT_S
    from matc.build.distributed import run_distributed
    wait = WORKER_WAIT_S if worker_wait is None else worker_wait
    return lambda targets, root, made: run_distributed(targets, root, scheduler, made, on_note or (lambda n: None),
                                                       wait)


def _make(got: Built, targets: list[Target], root: str, record: Record, run: Callable, on_made) -> None:
    by_out = {t.out: t for t in targets}
    # Before any output is replaced, the record stops vouching for it: a build
    # killed outright (SIGKILL, power) leaves those targets stale, never a file
    # the record calls fresh but that was baked from other inputs.
    for t in targets:
        record.forget(t)
    record.save()
    last_save = [time.monotonic()]

    def made(m: Made) -> None:
        got.made.append(m)
        t = by_out[m.out]
        if m.status == 0:
            record.update(t, m.inputs, root)
        else:
            record.forget(t)        # remade next time, whatever changed
        if time.monotonic() - last_save[0] >= SAVE_EVERY_S:
            record.save()
            last_save[0] = time.monotonic()
        if on_made:
            on_made(m)

    from matc.system.atomic import signals_raise
    # SIGTERM and SIGHUP stop a build as Ctrl-C does (Interrupted): the workers
    # end, the record is saved (the signals ignored meanwhile), matc says so
    # and exits 128 + the signal.
    with signals_raise():
        try:
            run(targets, root, made)
        finally:
            record.save()       # also when interrupted: what finished is recorded, nothing else
