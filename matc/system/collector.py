"""The cyclic garbage collector tuned for a process that is matc itself (the
command line, the language server and its lint processes); a program that
imports matc as a library keeps its own settings.

The front end makes a few hundred thousand small objects for a big file
(tokens, syntax nodes, spans, fragments), nearly all of them kept until the
file is done or freed by reference counting.  At CPython's default
thresholds a pass of the youngest generation starts every 700 of them and
the older generations' passes walk all that is kept: a quarter to a half of
the CPU time of the language server's lint of a 5,000-line file went to
collections (0.3-0.8 s of 1.5-2.0 s, growing with each open document the
lint process keeps; measured with gc.callbacks), and 0.03-0.07 s with the
settings here.  What the front end makes is freed without the collector (it
builds no reference cycles: tests/test_collector.py), so the rarer passes
leave little garbage waiting.
"""
from __future__ import annotations

import gc
import threading
from contextlib import contextmanager

#: Allocations between passes of the youngest generation (CPython's: 700),
#: passes of the youngest per pass of the middle one (CPython's: 10), and of
#: the middle per pass of the oldest (CPython's: 10, and then only once what
#: the oldest holds has grown by a quarter).
YOUNG = 50_000
MIDDLE = 20
OLD = 10


def tune() -> None:
    """Rarer collections from now on, and what is loaded so far (modules,
    functions, classes: never garbage) left out of every later pass."""
    gc.freeze()
    gc.set_threshold(YOUNG, MIDDLE, OLD)


def freeze_loaded() -> None:
    """In a process tune() tuned, leave what was loaded since out of every
    later pass too: before a fork, so that the workers' passes neither walk
    nor (touching each object's header) copy the pages they share."""
    if gc.get_freeze_count():
        gc.freeze()


_PAUSE_LOCK = threading.Lock()
_pauses = 0                 # paused() blocks in progress, on any thread
_was_enabled = False        # whether the collector ran before the first of them


@contextmanager
def paused():
    """No pass of the collector while the block runs (on any thread), in a
    process tune() tuned; a program using matc as a library keeps its
    collector as it is.  For the deep runs (matc.system.deep): a parse, a
    lowering, a layout build what they keep until they end, and what they
    drop is freed by reference counting (they make no reference cycles:
    tests/test_collector.py), so a pass in one walks only what is still to be
    used: 0.4-0.8 of the 2-3 CPU s of a lint, compile or import of a 20,000-
    to 80,000-level file (in-process, interleaved).  The collector runs again
    as it did once the last block ends; what the blocks left is walked once then."""
    global _pauses, _was_enabled
    if gc.get_threshold() != (YOUNG, MIDDLE, OLD):      # not tune()'s (gc.get_freeze_count walks all it froze)
        yield
        return
    with _PAUSE_LOCK:
        if _pauses == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        _pauses += 1
    try:
        yield
    finally:
        with _PAUSE_LOCK:
            _pauses -= 1
            if _pauses == 0 and _was_enabled:
                gc.enable()


class Deferred:
    """A process's passes made while it waits for work, not in a job (the
    language server's lint processes: a pass in a job is on the way to its
    reply, and one of the oldest generation walks every document kept, ~1 s
    for three 5,000-line ones), nor right after one (a hover or a format
    comes right after an edit's lint, and would wait for it).  From start()
    no pass is made but those idle() makes, once IDLE_S passed without a job:
    the youngest generation, the middle one every MIDDLE times and the oldest
    every MIDDLE * OLD, as tune()'s thresholds would; and after a job once
    FORCE_AT objects were made since the last pass, waiting or not.  The
    front end makes no cyclic garbage (tests/test_collector.py): a
    5,000-line file's lint takes 0.03 s less."""

    def __init__(self):
        self.passes = 0
        self.due = False        # a job ran since the last pass

    def start(self) -> "Deferred":
        gc.disable()
        return self

    def done(self) -> None:
        """A job was answered."""
        self.due = True
        if gc.get_count()[0] >= FORCE_AT:
            self.idle()

    def idle(self) -> None:
        """The pass due (the process has nothing to do)."""
        self.passes += 1
        self.due = False
        gc.collect(2 if self.passes % (MIDDLE * OLD) == 0 else 1 if self.passes % MIDDLE == 0 else 0)


#: Seconds without a job before a Deferred process makes its pass.
IDLE_S = 1.0
#: Objects made since the last pass past which a Deferred process makes one anyway.
FORCE_AT = 2_000_000
