"""Run deep recursive work (lowering a 10,000-term sum) on a thread with a large
stack and a raised recursion limit, so depth is limited by matc's own
MAX_DEPTH check and never by Python's default of 1000 frames.

The recursion limit is one number for the whole interpreter, not a thread's.
It is raised while deep work runs and put back when the last deep run ends,
under one lock, by the thread that starts the work (never by the deep
threads themselves, which used to save and restore it each on its own: one
finishing lowered it under another still running, which then failed with a
RecursionError half-way).  It is not raised once for good at start-up,
because what recurses in C on the other threads' ordinary 8 MiB stacks is
only safe at the default: json.loads of 100,000 nested brackets raises
RecursionError at the default limit and kills the process with SIGSEGV at
400,000 (measured, CPython 3.11), and the language server's framing and the
lint cache count on the RecursionError.

The work runs in a copy of the caller's context, so it belongs to the
caller's run (matc.system.run_state), and without the cyclic collector's
passes where matc tuned it (matc.system.collector.paused).
"""
from __future__ import annotations

import contextvars
import sys
import threading
from contextlib import contextmanager

STACK_BYTES = 512 * 1024 * 1024
RECURSION_LIMIT = 400_000
#: Stacks tried in turn: under an address-space limit (ulimit -v, a CI job's
#: memory cap) 512 MiB may not be mapped, and one eighth of it, with one
#: eighth of the frames, still serves all but the deepest inputs.
_STACKS = (STACK_BYTES, STACK_BYTES // 8)

_LIMIT_LOCK = threading.Lock()
_deep_runs = 0              # deep runs in progress, on any thread
_default_limit = 0          # the limit before the first of them raised it


@contextmanager
def _raised_limit(limit: int):
    """The interpreter's recursion limit at least ``limit`` while deep runs last."""
    global _deep_runs, _default_limit
    with _LIMIT_LOCK:
        if _deep_runs == 0:
            _default_limit = sys.getrecursionlimit()
        _deep_runs += 1
        if sys.getrecursionlimit() < limit:
            sys.setrecursionlimit(limit)
    try:
        yield
    finally:
        with _LIMIT_LOCK:
            _deep_runs -= 1
            if _deep_runs == 0:
                sys.setrecursionlimit(_default_limit)


def run_deep(fn, *args, **kwargs):
    from matc.system.collector import paused
    context = contextvars.copy_context()
    for size in _STACKS:
        limit = RECURSION_LIMIT * size // STACK_BYTES
        with _raised_limit(limit), paused():
            started = _start(size, context, fn, args, kwargs)
            if started is not None:
                thread, result, error = started
                thread.join()
                if error:
                    raise error[0]
                return result[0]
    return fn(*args, **kwargs)        # no thread to be had: the caller's stack and limit


#: Brackets and minus signs a text may hold in all and be worked on by
#: run_deep_for on the caller's own stack: its nesting is at most that many
#: levels (each level opens a bracket or is a minus sign).
SHALLOW_NESTING = 40
#: Frames left under the limit that such work needs: the formatter takes ~2
#: a level and ~10 besides (measured; tests/test_robust_deep holds it to
#: this), and a first call's lazy imports some tens more.
SHALLOW_FRAMES = 4 * SHALLOW_NESTING + 60
_NESTING_CHARS = "([{-"


def run_deep_for(text: str, fn, *args, **kwargs):
    """:func:`run_deep` of work on ``text`` (a parse or a layout of it), or
    ``fn(*args, **kwargs)`` on the caller's own stack and in its context
    where the text cannot nest deep enough to need more: at most
    SHALLOW_NESTING brackets and minus signs in all, with SHALLOW_FRAMES
    frames left under the recursion limit.  A thread with its own stack
    costs ~0.1 ms to start, half the formatting of a short text (an imported
    fragment, a declaration the language server lays out)."""
    if sum(map(text.count, _NESTING_CHARS)) <= SHALLOW_NESTING and _frames_left() >= SHALLOW_FRAMES:
        from matc.system.collector import paused
        with paused():
            return fn(*args, **kwargs)
    return run_deep(fn, *args, **kwargs)


def _frames_left() -> int:
    """Frames this thread may still add under the recursion limit."""
    n, f = 0, sys._getframe()
    while f is not None:
        n += 1
        f = f.f_back
    return sys.getrecursionlimit() - n


def _start(size: int, context: contextvars.Context, fn, args, kwargs):
    """(thread, result, error) of ``fn`` started in ``context`` on a thread
    with a ``size`` stack, or None where that stack cannot be had."""
    result, error = [], []

    def target():
        try:
            result.append(context.run(fn, *args, **kwargs))
        except BaseException as e:  # re-raised on the calling thread
            error.append(e)

    old_size = threading.stack_size()
    try:
        threading.stack_size(size)
    except (ValueError, RuntimeError):  # platform refuses the size
        return None
    try:
        t = threading.Thread(target=target, name="matc-deep")
        t.start()
    except RuntimeError:                # "can't start new thread": the stack cannot be mapped
        return None
    finally:
        threading.stack_size(old_size)
    return t, result, error
