"""Run deep recursive work (lowering a 10,000-term sum) on a thread with a large
stack and a raised recursion limit, so depth is limited by matc's own
MAX_DEPTH check and never by Python's default of 1000 frames."""
from __future__ import annotations

import sys
import threading

STACK_BYTES = 512 * 1024 * 1024
RECURSION_LIMIT = 400_000
#: Stacks tried in turn: under an address-space limit (ulimit -v, a CI job's
#: memory cap) 512 MiB may not be mapped, and one eighth of it, with one
#: eighth of the frames, still serves all but the deepest inputs.
_STACKS = (STACK_BYTES, STACK_BYTES // 8)


def run_deep(fn, *args, **kwargs):
    for size in _STACKS:
        started = _start(size, RECURSION_LIMIT * size // STACK_BYTES, fn, args, kwargs)
        if started is not None:
            thread, result, error = started
            thread.join()
            if error:
                raise error[0]
            return result[0]
    return fn(*args, **kwargs)        # no thread to be had: the caller's stack and limit


def _start(size: int, limit: int, fn, args, kwargs):
    """(thread, result, error) of ``fn`` started on a thread with a ``size``
    stack, or None where that stack cannot be had."""
    result, error = [], []

    def target():
        old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old, limit))
        try:
            result.append(fn(*args, **kwargs))
        except BaseException as e:  # re-raised on the calling thread
            error.append(e)
        finally:
            sys.setrecursionlimit(old)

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
