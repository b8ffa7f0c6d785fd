"""Run deep recursive work (lowering a 10,000-term sum) on a thread with a large
stack and a raised recursion limit, so depth is limited by matc's own
MAX_DEPTH check and never by Python's default of 1000 frames."""
from __future__ import annotations

import sys
import threading

STACK_BYTES = 512 * 1024 * 1024
RECURSION_LIMIT = 400_000


def run_deep(fn, *args, **kwargs):
    result, error = [], []

    def target():
        old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old, RECURSION_LIMIT))
        try:
            result.append(fn(*args, **kwargs))
        except BaseException as e:  # re-raised on the calling thread
            error.append(e)
        finally:
            sys.setrecursionlimit(old)

    old_size = threading.stack_size()
    try:
        threading.stack_size(STACK_BYTES)
    except (ValueError, RuntimeError):  # platform refuses: run on a normal stack
        return fn(*args, **kwargs)
    try:
        t = threading.Thread(target=target, name="matc-deep")
        t.start()
    finally:
        threading.stack_size(old_size)
    t.join()
    if error:
        raise error[0]
    return result[0]
