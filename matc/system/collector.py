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


class Deferred:
    """A process's passes made between its jobs, not in them (the language
    server's lint processes: a pass in a job is on the way to its reply,
    and a pass of the oldest generation walks every document kept, ~1 s for
    three 5,000-line ones).  From start() no pass is made but those idle()
    makes: the youngest generation after each job, the middle one every
    MIDDLE jobs and the oldest every MIDDLE * OLD, as the thresholds tune()
    sets would.  The front end makes no cyclic garbage (tests/test_collector.py):
    what a job leaves waits one job at most, and a 5,000-line file's lint
    takes 0.03 s less."""

    def __init__(self):
        self.jobs = 0

    def start(self) -> "Deferred":
        gc.disable()
        return self

    def idle(self) -> None:
        """The pass due after a job, when the process has nothing to do."""
        self.jobs += 1
        gc.collect(2 if self.jobs % (MIDDLE * OLD) == 0 else 1 if self.jobs % MIDDLE == 0 else 0)
