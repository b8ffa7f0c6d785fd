"""One job's parts on several cores: processes forked from this one, each
taking the next part as it is free (a process on a core that another keeps
busy does fewer), the results in the parts' order.

The children inherit everything loaded and the parts themselves, so nothing
is pickled on the way in; each sends its results back pickled, once, at the
end, and ends with os._exit (what it made is never freed piece by piece).
This process waits meanwhile.  Its taking a share, one child fewer, was
measured slower (lint of the 1,000-file corpus on two cores, medians of
eight in three interleaved runs on a loaded machine: 0.84, 1.14 and 1.82 s
wall against 0.75, 1.08 and 1.62 s with two children): at its exit it
freed what its share of the lint had made (its exit took 50-120 ms, not
12-40), and its post-processing waited for its last part.  multiprocessing.Pool, which
lint used before, pickled every part to its workers through a thread of
its own, ran two more threads beside them, and cost ~10 ms of start-up to
import.

Only where os.fork is (not on Windows): run_parts says None elsewhere, and
the caller runs the parts itself.  A part that fails in a child (a child
that dies, or raises), or that no child took, is run here, where it raises
as it would without children.
"""
from __future__ import annotations

import os
import pickle
import signal
from typing import Callable, Optional, Sequence

#: Parts at most: each is handed out as one byte of a pipe.
MOST_PARTS = 256


def can_fork() -> bool:
    return hasattr(os, "fork")


def run_parts(fn: Callable, parts: Sequence, processes: int) -> Optional[list]:
    """``[fn(p) for p in parts]``, computed by up to ``processes`` forked
    processes (fn's results must pickle); None where there is no fork, or
    nothing to share."""
    if not can_fork() or processes < 2 or not 1 < len(parts) <= MOST_PARTS:
        return None
    # The parts' numbers, one byte each: a read of one byte from a pipe takes
    # it from every other reader, so each part is taken once.
    try:
        tokens, w = os.pipe()
    except OSError:         # no file descriptor to be had
        return None
    try:
        os.write(w, bytes(range(len(parts))))
    finally:
        os.close(w)         # once the bytes are taken, every reader sees the end
    children: list = []
    got: dict = {}
    try:
        for _ in range(processes):
            child = _fork(fn, parts, tokens)
            if child is None:
                break
            children.append(child)
        while children:
            pid, r = children.pop(0)
            got.update(_collect(pid, r))            # (which closes r and reaps pid, whatever happens)
        got.update(_take(fn, parts, tokens))      # what no child took (none could be forked)
    except BaseException:   # an interrupt while waiting: the children are stopped, not left behind
        _stop(children)
        raise
    finally:
        os.close(tokens)
    return [got[i] if i in got else fn(parts[i]) for i in range(len(parts))]


def _take(fn: Callable, parts: Sequence, tokens: int) -> dict:
    """{part number: fn(part)} of each part this process takes until none is left."""
    got = {}
    while True:
        b = os.read(tokens, 1)
        if not b:
            return got
        got[b[0]] = fn(parts[b[0]])


def _fork(fn: Callable, parts: Sequence, tokens: int) -> Optional[tuple[int, int]]:
    """(pid, the read end of its results) of a child taking parts, or None
    where no process can be forked now."""
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        return None
    if pid == 0:            # the child: never returns (os._exit runs no atexit handler, flushes no stream)
        code = 1
        try:
            os.close(r)
            data = memoryview(pickle.dumps(_take(fn, parts, tokens), pickle.HIGHEST_PROTOCOL))
            while data:
                data = data[os.write(w, data):]
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _collect(pid: int, r: int) -> dict:
    """What the child ``pid`` sent: {} where it sent nothing whole (it died, or
    raised: its parts are run again here)."""
    chunks = []
    try:
        while True:
            b = os.read(r, 1 << 20)
            if not b:
                break
            chunks.append(b)
    finally:
        os.close(r)
        _reap(pid)
    try:
        return pickle.loads(b"".join(chunks))
    except Exception:       # empty or cut short: a pickle ends with its own STOP
        return {}


def _stop(children: list) -> None:
    for pid, r in children:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
        os.close(r)
        _reap(pid)


def _reap(pid: int) -> None:
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:       # reaped already
        pass
