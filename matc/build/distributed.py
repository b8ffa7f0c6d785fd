"""matc build on a Dask cluster (``--scheduler tcp://HOST:PORT``; the optional
extra matc[dask]).

The client does everything but the pixels: it reads the manifest, compiles
each source, builds its bake context (bitmaps included) and writes every
output file, atomically, where the build runs.  Workers only evaluate row
bands: a task is (the bake job, the engine, a band of rows) -> pixels.  The
client keeps at most WINDOW_PER_WORKER bands per worker in flight, across
targets in manifest order, and writes each target's bands in order as they
arrive, so memory stays bounded on both sides and a slow band only delays
its own file.  A worker that dies loses nothing: the scheduler runs its
bands again elsewhere (every task is a pure function of its arguments).  A
band that raises fails its target only.

The file is written by the same code as a local bake (bake_to_file, given
the bands), so a distributed build is byte for byte a local one.

A texture set (and its packages) is one task instead: a worker bakes it
whole, as a local build would (matc.build.run.run_bake), into a scratch
folder of its own, and sends the files' bytes back; the client writes them,
every file of the set renamed into place only when all are complete.  Such a
worker reads the project's files at the paths the client names (a shared
file system, as a render farm has); a single map's worker needs none.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import threading
import time
from collections import deque
from typing import Callable, Optional

import numpy as np

from matc.build import WORKER_WAIT_S
from matc.build.local import Made, make_folders, target_inputs
from matc.build.manifest import Target, in_root
from matc.build.record import file_hash
from matc.build.run import run_bake, scratch_place
from matc.diagnostics import MatcError, diag
from matc.display import display

BAND_POINTS = 1 << 18           # points per task: 4 tasks for a 1024² bake; ~1 MiB of pixels each
WINDOW_PER_WORKER = 3           # bands in flight per worker: one running, two queued
CONNECT_TIMEOUT_S = 10
POLL_S = 1.0                    # how often a wait looks at the cluster's workers
#: tcp:// or tls://, a host name, IPv4 address or bracketed IPv6 address, a port.
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(\d{1,5})")

WHOLE = "whole"                 # in flight: a texture set's one task, not a band of rows
_started: dict = {}             # on a worker: the engines started for recent jobs (job key -> engine)


def _start(job, engine: str, key: str):
    """The engine for ``job`` on this worker, started once per job."""
    from matc.run.bands import start_engine
    eng = _started.get(key)
    if eng is None:
        while len(_started) >= 2:       # a worker serves a few jobs at a time: keep the newest
            _started.pop(next(iter(_started))).close()
        settings = dataclasses.replace(job.settings, engine=engine)
        eng = _started[key] = start_engine(job.material, settings, job.context)
    return eng


def _the_job(job):
    return job


def bake_band(job, engine: str, key: str, rows: tuple) -> tuple:
    """On a worker: (the engine's description, the pixels of ``rows``)."""
    from matc.run.bands import to_channels
    eng = _start(job, engine, key)
    return eng.description, to_channels(eng.band(rows), job.settings)


@dataclasses.dataclass
class _Target:
    target: Target
    made: Made | None = None        # set when it failed before any band ran
    job: object = None              # matc.run.runs.BakeJob
    job_ref: object = None          # the job, scattered to the cluster
    engine: str = ""
    key: str = ""
    bands: list = dataclasses.field(default_factory=list)
    inputs: dict = dataclasses.field(default_factory=dict)
    report: str = ""
    whole: object = None            # a texture set's one task: bake_whole's future


_IN_CWD = threading.Lock()      # on a worker: one whole target at a time in the client's folder


def bake_whole(target: Target, root: str, cwd: str) -> tuple:
    """On a worker: (Made, {path: bytes} of every file of ``target``), baked
    whole into a scratch folder.  Paths are named from the client's folder
    ``cwd`` where this worker has it (so what the files record of their
    inputs is what a local build's record), else from ``root`` made absolute."""
    import tempfile
    from pathlib import Path
    from matc.report import format_text
    with _IN_CWD:
        here = os.getcwd()
        moved = cwd != here and os.path.isdir(cwd)
        if not moved and cwd != here:
            root = os.path.join(cwd, root)
        try:
            if moved:
                os.chdir(cwd)
            with tempfile.TemporaryDirectory(prefix="matc-build-") as scratch:
                place = scratch_place(scratch)
                known = {p: file_hash(in_root(root, p)) for p in target.files()}
                make_folders(target, root, place)
                ran = run_bake(target, root, place=place)
                made = Made(target.out, ran.status, format_text(ran.diagnostics, sources=ran.sources),
                            target_inputs(target, root, known, ran.imports, ran.bitmaps))
                files = {p: Path(place(in_root(root, p))).read_bytes() for p in target.paths} if ran.status == 0 \
                    else {}
                return made, files
        except Exception as e:      # a target that breaks fails alone (and says how)
            return Made(target.out, 2, f"matc build: {target.out}: {type(e).__name__}: {e}\n"), {}
        finally:
            if moved:
                os.chdir(here)


def _prepare(t: Target, root: str, client) -> _Target:
    """Compile ``t`` here and send its job to the cluster (or say why it
    cannot bake); a texture set goes to the cluster whole."""
    from matc.report import format_text
    from matc.run.bands import band_rows, resolve_engine
    st = _Target(t)
    if t.is_set:
        st.whole = client.submit(bake_whole, t, root, os.getcwd(), pure=False)
        return st
    try:
        known = {p: file_hash(in_root(root, p)) for p in t.files()}
        ran = run_bake(t, root, prepare=True)
        st.report = format_text(ran.diagnostics, sources=ran.sources)
        st.inputs = target_inputs(t, root, known, ran.imports, ran.bitmaps)
        if ran.job is None:
            st.made = Made(t.out, ran.status, st.report)
            return st
        job = st.job = ran.job
        st.engine, _ = resolve_engine(job.settings, job.material)
        st.key = f"{t.out}:{job.source_sha256}"
        # A task that gives the job, not scattered data: when the worker that
        # holds it dies, the scheduler runs the task again elsewhere (scattered
        # data would be lost, and every band that needs it cancelled).
        st.job_ref = client.submit(_the_job, job, pure=False)
        step = band_rows(job.settings, BAND_POINTS)
        st.bands = [(y0, min(job.settings.height, y0 + step)) for y0 in range(0, job.settings.height, step)]
    except MatcError as e:
        st.made = Made(t.out, 2, format_text(e.diagnostics))
    return st


def check_address(scheduler: str) -> None:
    """MatcError E901 unless ``scheduler`` is tcp://HOST:PORT (or tls://): checked
    before Dask is asked to connect, which on a malformed address hangs and
    prints a traceback at exit."""
    m = _ADDRESS.fullmatch(scheduler)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise MatcError([diag("E901", f"--scheduler '{display(scheduler)}' is not an address like tcp://HOST:PORT "
                                      "(or tls://HOST:PORT; an IPv6 host in brackets, a port 1 to 65535)")])


def connect(scheduler: str):
    """A client of the scheduler at ``scheduler`` (MatcError E901 when there is none to reach)."""
    check_address(scheduler)
    try:
        from distributed import Client
    except ImportError:
        raise MatcError([diag("E901", "--scheduler needs Dask: pip install 'matc[dask]'")])
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise MatcError([diag("E901", f"cannot reach the Dask scheduler at {scheduler}: {e}")])


class _NoWorkers(Exception):
    """The cluster had no worker for longer than the build waits."""


class _Cluster:
    """The client, and the wait for workers: said once when it starts, given
    up (_NoWorkers) after ``wait_s`` seconds without any worker."""

    def __init__(self, client, scheduler: str, wait_s: float, on_note: Callable[[str], None]):
        self.client, self.scheduler, self.wait_s, self.on_note = client, scheduler, wait_s, on_note
        self.alone_since: Optional[float] = None

    def workers(self) -> int:
        try:
            return len(self.client.nthreads())
        except Exception:           # the scheduler itself went away: as good as no worker
            return 0

    def check(self) -> None:
        """Note how long the cluster has had no worker; _NoWorkers when too long."""
        if self.workers():
            self.alone_since = None
            return
        now = time.monotonic()
        if self.alone_since is None:
            self.alone_since = now
            self.on_note(f"waiting for a Dask worker at {self.scheduler} "
                         f"(giving up after {self.wait_s:g} s; --worker-wait)")
        elif now - self.alone_since >= self.wait_s:
            raise _NoWorkers()

    def result(self, fut):
        """``fut``'s result, however long it takes while the cluster has workers."""
        from distributed import TimeoutError as DaskTimeout
        while True:
            try:
                return fut.result(timeout=POLL_S)
            except (DaskTimeout, TimeoutError):
                self.check()


@contextlib.contextmanager
def _dask_logging(on_note: Callable[[str], None]):
    """While inside, Dask's log records of WARNING and above go to ``on_note``
    as one line each ("dask: ..."), not raw to standard error."""
    class Note(logging.Handler):
        def emit(self, record):
            with contextlib.suppress(Exception):
                on_note(f"dask: {display(record.getMessage())}")

    handler = Note(logging.WARNING)
    saved = []
    names = ["distributed", "tornado", "bokeh"]
    names += [n for n in logging.root.manager.loggerDict if n.split(".")[0] in names and n not in names]
    for name in names:
        log = logging.getLogger(name)
        saved.append((log, log.handlers[:], log.propagate))
        top = "." not in name
        log.handlers = [handler] if top else []
        log.propagate = not top
    try:
        yield
    finally:
        for log, handlers, propagate in saved:
            log.handlers, log.propagate = handlers, propagate


def run_distributed(targets: list[Target], root: str, scheduler: str, on_made: Callable[[Made], None],
                    on_note: Callable[[str], None] = lambda note: None, worker_wait: float = WORKER_WAIT_S) -> None:
    """Make ``targets`` on the cluster behind ``scheduler``; ``on_made`` as
    run_local; ``on_note(line)`` is told of waits and of Dask's warnings.
    MatcError E901 when no worker is there for ``worker_wait`` seconds."""
    with _dask_logging(on_note):
        client = connect(scheduler)
        try:
            cluster = _Cluster(client, scheduler, worker_wait, on_note)
            try:
                while not cluster.workers():
                    cluster.check()
                    time.sleep(POLL_S)
                _run(targets, root, cluster, WINDOW_PER_WORKER * max(1, cluster.workers()), on_made)
            except _NoWorkers:
                raise MatcError([diag("E901", f"no Dask worker at {scheduler} for {worker_wait:g} s; gave up "
                                              "(--worker-wait sets how long to wait)")]) from None
        finally:
            client.close()


def _run(targets, root, cluster: _Cluster, window: int, on_made) -> None:
    client = cluster.client
    todo = iter(targets)
    inflight: deque = deque()       # (_Target, rows, future) in file order; rows None: failed early

    def top_up():
        while len(inflight) < window:
            st = next(_pending, None)
            if st is None:
                return
            inflight.append(st)

    def pending():
        for t in todo:
            st = _prepare(t, root, client)
            if st.made is not None:
                yield (st, None, None)
                continue
            if st.whole is not None:
                yield (st, WHOLE, st.whole)
                continue
            for rows in st.bands:
                yield (st, rows, client.submit(bake_band, st.job_ref, st.engine, st.key, rows, pure=False))

    _pending = pending()
    top_up()
    while inflight:
        st, rows, fut = inflight[0]
        if rows is None or rows is WHOLE:
            inflight.popleft()
            on_made(st.made if rows is None else _write_whole(st, root, cluster))
            top_up()
            continue
        on_made(_write(st, inflight, top_up, root, cluster))


def _write_whole(st: _Target, root: str, cluster: _Cluster) -> Made:
    """Write the files a worker baked of a texture set: each to a temporary
    file, all renamed into place only when every one is complete."""
    from matc.system.atomic import atomic_path
    try:
        made, files = cluster.result(st.whole)
    except _NoWorkers:
        raise
    except Exception as e:          # the task raised on its worker: this target fails, the others go on
        return Made(st.target.out, 2, f"matc build: {st.target.out}: the set failed on the cluster: "
                                      f"{type(e).__name__}: {e}\n")
    finally:
        st.whole.release()
    if made.status != 0:
        return made
    from matc.report import format_text
    try:
        with contextlib.ExitStack() as stack:
            for rel, data in files.items():
                path = in_root(root, rel)
                os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
                # a name made of the manifest's patterns: a link there is replaced
                tmp = stack.enter_context(atomic_path(path, follow_links=False))
                with open(tmp, "wb") as f:
                    f.write(data)
    except MatcError as e:
        return Made(st.target.out, 2, made.report + format_text(e.diagnostics))
    except OSError as e:
        return Made(st.target.out, 2, made.report + f"matc build: {st.target.out}: {e}\n")
    return made


def _write(st: _Target, inflight: deque, top_up, root: str, cluster: _Cluster) -> Made:
    """Write ``st``'s file from its bands at the head of ``inflight``."""
    from matc.report import format_text
    from matc.run.bands import bake_to_file

    def bands():
        for _ in st.bands:
            _st, rows, fut = inflight.popleft()
            top_up()
            _desc, px = cluster.result(fut)
            fut.release()
            # A small array comes back from the cluster read-only (a view of the
            # message); OpenImageIO's binding refuses those.
            yield rows[0], rows[1], np.require(px, requirements=["C", "W", "O"])

    try:
        out = in_root(root, st.target.out)
        os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
        description, _ = cluster.result(inflight[0][2])
        bake_to_file(st.job.material, st.job.settings, out, st.job.context,
                     source_sha256=st.job.source_sha256, bands=(st.engine, description, bands()),
                     follow_links=False)        # a name made of the manifest's out: a link there is replaced
        return Made(st.target.out, 0, st.report, st.inputs)
    except _NoWorkers:
        raise
    except MatcError as e:
        return Made(st.target.out, 2, st.report + format_text(e.diagnostics))
    except Exception as e:          # a band raised on its worker: this target fails, the others go on
        return Made(st.target.out, 2, st.report + f"matc build: {st.target.out}: a band failed on the cluster: "
                                                  f"{type(e).__name__}: {e}\n")
    finally:
        while inflight and inflight[0][0] is st:      # what is left of a target that failed
            _st, _rows, fut = inflight.popleft()
            if fut is not None:
                fut.cancel()
        top_up()
        st.job_ref = None
