"""Bands baked in other processes, so that a numpy bake uses every core.

numpy lets go of the GIL only inside each operation, which on a cache-sized
band lasts microseconds (see bake._threads): threads do not make the
evaluator faster, processes do.  A worker is a fresh interpreter running
matc.engines.band_worker, started with subprocess rather than
multiprocessing: multiprocessing's spawn and forkserver methods run the
caller's ``__main__`` again in every worker (a script that calls
``matc.bake`` without an ``if __name__ == "__main__"`` guard would start
itself over), and fork is unsafe once threads exist (the writer thread, a GL
driver's) and missing on Windows.

The pool is started on the first bake that is worth it and kept for the
process's later bakes; its workers end when the process does (atexit), or,
where it ends without clean-up (a signal, os._exit), when they read end of
input.  While the workers start, the calling process bakes the bands itself,
so starting them never delays a bake; a worker that dies has its bands baked
by the caller.  Each band is computed on its own, so the pixels do not depend
on which process computed them.

``$MATC_BAKE_PROCESSES``: how many workers (default and most: the CPUs this
process may run on; 1: none, every band in the calling process).
"""
from __future__ import annotations

import atexit
import heapq
import itertools
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterator, Optional

#: Bakes of fewer surface points (width x height x samples) stay in the calling
#: process (a 1024² bake of the benchmark material takes about 0.15 s).
MIN_POINTS = 1 << 20

#: Workers are started for a bake whose bands, at the first band's pace, would
#: take this long in one process.  Starting one is an interpreter and numpy's
#: import, about 0.2 s of a core each; while they start the cores are shared.
#: Measured on 2 cores (fresh `matc bake --engine numpy`, noise + ramp + light,
#: an EXR): starting workers at 2048² (0.55 s of bands) made the command 1.15x
#: slower; at 4096² (2.2 s) it came out even, at 8192² 0.84x.
START_AFTER_S = 1.0

#: Bands handed to one worker at a time (one computing, one waiting in its pipe).
IN_FLIGHT = 2

# --------------------------------------------------------------------------- messages
#
# A message is a pickle (protocol 5) whose arrays travel out of band: an
# 8-byte count of buffers, the pickle's length and each buffer's, the pickle,
# then each buffer's bytes.  A band's pixels are written from the array's own
# memory and read straight into the memory of the array that receives them:
# no copy on either side beyond the pipe's.

_COUNT = struct.Struct("<Q")


def send(stream, msg) -> None:
    buffers: list = []
    data = pickle.dumps(msg, protocol=5, buffer_callback=buffers.append)
    views = [b.raw() for b in buffers]
    sizes = [len(data)] + [v.nbytes for v in views]
    stream.write(_COUNT.pack(len(views)) + struct.pack(f"<{len(sizes)}Q", *sizes))
    stream.write(data)
    for v in views:
        stream.write(v)
    stream.flush()


def receive(stream):
    """The next message, or None at end of input."""
    head = _read_exactly(stream, _COUNT.size)
    if head is None:
        return None
    n = _COUNT.unpack(head)[0]
    sizes = _read_exactly(stream, 8 * (n + 1))
    if sizes is None:
        return None
    size, *buffer_sizes = struct.unpack(f"<{n + 1}Q", sizes)
    data = _read_exactly(stream, size)
    buffers = [_read_exactly(stream, k) for k in buffer_sizes]
    if data is None or any(b is None for b in buffers):
        return None
    return pickle.loads(data, buffers=buffers)


def _read_exactly(stream, n: int) -> Optional[bytearray]:
    got = bytearray(n)
    view, at = memoryview(got), 0
    while at < n:
        k = stream.readinto(view[at:])
        if not k:
            return None
        at += k
    return got


# --------------------------------------------------------------------------- how many


def process_count() -> int:
    """$MATC_BAKE_PROCESSES, else the CPUs this process may run on, and never
    more than those (a worker per CPU is all that bands on the CPU can use)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):       # not on Windows or macOS
        cpus = os.cpu_count() or 1
    env = os.environ.get("MATC_BAKE_PROCESSES", "")
    if env.isdigit() and int(env) > 0:
        return min(int(env), cpus)
    return cpus


def worth_it(points: int, bands: int) -> bool:
    """Whether a bake of ``points`` surface points in ``bands`` bands goes to workers."""
    return points >= MIN_POINTS and bands >= 2 * IN_FLIGHT and process_count() > 1 and _can_start()


def worth_starting(seconds: float) -> bool:
    """Whether ``seconds`` of bands in this process are worth starting workers for."""
    return seconds >= START_AFTER_S


def _can_start() -> bool:
    return bool(sys.executable) and not getattr(sys, "frozen", False)


# --------------------------------------------------------------------------- one worker

#: The directory this matc is imported from: a worker imports the same one.
_ROOT = str(Path(__file__).resolve().parent.parent.parent)

#: glibc's allocator (other C libraries ignore these): a band's arrays (some
#: 200 KB each) stay in the heap and the heap keeps what it frees, so that each
#: band reuses the last one's memory instead of taking fresh pages from the
#: system (a page fault for every 4 KB, the costliest part of a worker's band
#: where faults are slow).  The defaults hand anything over 128 KB back at once.
_MALLOC = {"MALLOC_MMAP_THRESHOLD_": str(32 << 20), "MALLOC_TRIM_THRESHOLD_": str(128 << 20)}

#: A worker's first lines: the current directory off its path (a numpy.py
#: there must not be imported), this matc's directory on it.
_BOOT = ("import sys; sys.path[:] = [p for p in sys.path if p not in ('', '.')]; "
         "sys.argv[1] in sys.path or sys.path.insert(0, sys.argv[1]); "
         "from matc.engines.band_worker import main; raise SystemExit(main())")


class _Worker:
    def __init__(self, wid: int, inbox: queue.Queue):
        env = dict(os.environ)
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")        # one core each: the pool is the parallelism
        env.update(_MALLOC)
        self.wid = wid
        self.proc = subprocess.Popen([sys.executable, "-c", _BOOT, _ROOT], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
        self.ready = False
        self.alive = True
        self.job: Optional[int] = None      # the job it holds
        self.bands: set = set()             # indices it was handed and has not answered
        self.reader = threading.Thread(target=self._read, args=(inbox,), name=f"matc-band-worker-{wid}",
                                       daemon=True)
        self.reader.start()

    def _read(self, inbox: queue.Queue):
        try:
            while True:
                msg = receive(self.proc.stdout)
                if msg is None:
                    break
                inbox.put((self.wid, msg))
        except Exception:       # a garbled answer: the worker is treated as gone
            pass
        inbox.put((self.wid, ("gone",)))

    def tell(self, msg) -> bool:
        try:
            send(self.proc.stdin, msg)
            return True
        except (BrokenPipeError, OSError, ValueError):
            self.alive = False
            return False

    def stop(self, kill: bool = False):
        self.alive = False
        try:
            if kill:
                self.proc.kill()
            else:
                self.proc.stdin.close()
        except OSError:
            pass

    def wait(self, seconds: float):
        try:
            self.proc.wait(seconds)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


# --------------------------------------------------------------------------- the pool


class Pool:
    def __init__(self, size: int):
        self.pid = os.getpid()
        self.inbox: queue.Queue = queue.Queue()
        self.workers: dict = {}
        try:
            for i in range(size):
                self.workers[i] = _Worker(i, self.inbox)
        except OSError:         # no more processes: none of this pool's
            self.close(kill=True)
            raise
        self.jobs = itertools.count(1)
        self.handed = 0         # bands handed to workers, all bakes together
        self.taken = threading.Lock()   # held by the bake using the pool: one at a time (one inbox)

    def wait_ready(self, seconds: float) -> bool:
        """Wait until every worker has started or ended (a benchmark times a
        warm pool); whether any is ready."""
        deadline = time.monotonic() + seconds
        while not all(w.ready or not w.alive for w in self.workers.values()):
            try:
                self._take(0, self.inbox.get(timeout=max(0.0, deadline - time.monotonic())), {}, [])
            except queue.Empty:
                break
        return any(w.ready and w.alive for w in self.workers.values())

    @property
    def failed(self) -> bool:
        """Every worker ended before it was ready (an interpreter that cannot import matc)."""
        return all(not w.alive and not w.ready for w in self.workers.values())

    def close(self, kill: bool = False):
        for w in self.workers.values():
            w.stop(kill)
        for w in self.workers.values():
            w.wait(0 if kill else 2.0)

    def bands(self, band: Callable, bands: list, local: Callable) -> Iterator:
        """``band(rows)`` of each of ``bands``, in order; ``local(rows)`` (the
        same function) computes a band in this process: one that nobody else
        is ready to take, or one whose worker died."""
        job = next(self.jobs)
        payload = pickle.dumps(band, protocol=pickle.HIGHEST_PROTOCOL)
        todo = list(range(len(bands)))      # a heap of the indices nobody holds
        done: dict = {}
        for w in self.workers.values():
            w.bands.clear()
        for i in range(len(bands)):
            while True:
                self._drain(job, done, todo)
                if i in done:
                    break
                self._hand_out(job, payload, bands, todo)
                if todo and todo[0] == i:       # nobody ready holds it: bake it here
                    heapq.heappop(todo)
                    done[i] = local(bands[i])
                    continue
                self._take(job, self._next_message(), done, todo)
            yield done.pop(i)

    def _hand_out(self, job: int, payload: bytes, bands: list, todo: list):
        for w in self.workers.values():
            while w.alive and w.ready and todo and len(w.bands) < IN_FLIGHT:
                if w.job != job:
                    if not w.tell(("job", job, payload)):
                        break
                    w.job = job
                index = heapq.heappop(todo)
                if not w.tell(("band", job, index, bands[index])):
                    heapq.heappush(todo, index)
                    break
                w.bands.add(index)
                self.handed += 1
            if not w.alive:
                self._lost(w, todo)

    def _drain(self, job: int, done: dict, todo: list):
        """Take every answer already in (workers saying they are ready, above all)."""
        while True:
            try:
                got = self.inbox.get_nowait()
            except queue.Empty:
                return
            self._take(job, got, done, todo)

    def _next_message(self):
        while True:     # a timeout, so that a signal is handled on every platform
            try:
                return self.inbox.get(timeout=0.2)
            except queue.Empty:
                continue

    def _take(self, job: int, got, done: dict, todo: list):
        wid, msg = got
        w = self.workers[wid]
        kind = msg[0]
        if kind == "ready":
            w.ready = True
        elif kind == "gone":
            w.alive = False
            self._lost(w, todo)
        elif msg[1] == job:
            w.bands.discard(msg[2])
            if kind == "error":
                raise msg[3]
            done[msg[2]] = msg[3]

    @staticmethod
    def _lost(w: _Worker, todo: list):
        for index in w.bands:
            heapq.heappush(todo, index)
        w.bands.clear()


_POOL: Optional[Pool] = None


def running() -> Optional[Pool]:
    """The process's pool where its workers are running (None: not started)."""
    if _POOL is not None and _POOL.pid == os.getpid() and not _POOL.failed and \
            any(w.alive for w in _POOL.workers.values()):
        return _POOL
    return None


def pool() -> Optional[Pool]:
    """The process's pool, started on first use (and again in a forked child,
    or where every worker ended); None where workers cannot start here."""
    global _POOL
    if running() is not None:
        return _POOL
    if _POOL is not None and _POOL.pid == os.getpid() and _POOL.failed:
        return None
    try:
        _POOL = Pool(process_count())
    except OSError:         # no interpreter to start
        return None
    return _POOL


def discard() -> None:
    """End the pool's workers now (a bake stopped half-way: their bands are
    not wanted); the next bake starts new ones."""
    global _POOL
    if _POOL is not None and _POOL.pid == os.getpid():
        _POOL.close(kill=True)
    _POOL = None


@atexit.register
def _shut_down() -> None:
    global _POOL
    if _POOL is not None and _POOL.pid == os.getpid():
        _POOL.close()
    _POOL = None
