"""A band worker: the process at the other end of matc.engines.workers.

Started by workers._Worker (which puts this matc on the path and
calls :func:`main`).  It reads requests from its
standard input and answers on a copy of its standard output, each message a
pickle behind an 8-byte length (matc.engines.workers.send / receive):

* ``("job", job, band)``: ``band``, a picklable function of pixel rows, is the
  job's (only the newest job is kept);
* ``("band", job, index, rows)``: answered ``("band", job, index, pixels)``,
  or ``("error", job, index, exception)`` where the band raised.

It says ``("ready",)`` once its imports are done and ends at end of input
(its parent closed the pipe, or ended).  Its own standard output is pointed
at standard error first, so that a stray print cannot break the messages.
Ctrl-C reaches the whole process group: the parent decides what it means, so
a worker ignores SIGINT.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys


def main() -> int:
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    if hasattr(signal, "SIGINT"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from matc.engines import bands as bake  # noqa: F401  (the evaluator's imports, before saying ready)
    from matc.engines.workers import receive, send

    requests = sys.stdin.buffer
    send(answers, ("ready",))
    jobs: dict = {}
    while True:
        msg = receive(requests)
        if msg is None:
            return 0
        if msg[0] == "job":
            jobs = {msg[1]: pickle.loads(msg[2])}
            continue
        _, job, index, rows = msg
        try:
            answer = ("band", job, index, jobs[job](rows))
        except BaseException as e:      # handed to the parent, which raises it
            answer = ("error", job, index, _portable(e))
        try:
            send(answers, answer)
        except (BrokenPipeError, OSError):      # the parent is gone
            return 0


def _portable(e: BaseException) -> BaseException:
    """``e`` where it survives pickling, else a RuntimeError that names it."""
    try:
        pickle.loads(pickle.dumps(e))
        return e
    except Exception:
        return RuntimeError(f"{type(e).__name__}: {e}")
