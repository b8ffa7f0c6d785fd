"""One job's parts on several cores: this process and processes forked from
it, each taking the next part as it is free (a process on a core that
another keeps busy does fewer), the results in the parts' order.

The children inherit everything loaded and the parts themselves, so nothing
is pickled on the way in; each sends its results back pickled, once, at the
end.  This process works on parts too instead of waiting: on two cores, one
child and this process keep both busy.  multiprocessing.Pool, which lint used
before, left this process idle beside two workers, pickled every part to
them through a thread of its own, ran two more threads beside them, and
cost ~10 ms of start-up to import.

Only where os.fork is (not on Windows): run_parts says None elsewhere, and
the caller runs the parts itself.  A part that fails in a child (a child
that dies, or raises) is run again here, where it raises as it would
without children.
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
    """``[fn(p) for p in parts]``, computed by this process and up to
    ``processes - 1`` forked ones (fn and its results must pickle); None
    where there is no fork, or nothing to share."""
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
    try:
        for _ in range(processes - 1):
            child = _fork(fn, parts, tokens)
            if child is None:
                break
            children.append(child)
        got = _take(fn, parts, tokens)
    except BaseException:
        _stop(children)
        raise
    finally:
        os.close(tokens)
    try:
        while children:
            got.update(_collect(*children[0]))
            children.pop(0)
    except BaseException:   # an interrupt while waiting: the others are stopped, not left behind
        _stop(children[1:])
        raise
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
