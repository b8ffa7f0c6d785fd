"""matc.system.collector: a process that is matc runs the cyclic collector
rarely, which is sound only while the front end's work is freed by reference
counting alone.  So: linting and formatting a file whose materials fail
leaves (next to) nothing for the collector, whatever the file's size."""
from __future__ import annotations

import gc
import subprocess
import sys
import weakref

import pytest

import matc
from matc.frontend.format_pieces import format_pieces
from matc.frontend.incremental import Session
from matc.lsp.lint_worker import lint as lsp_lint


def failing_materials(n: int) -> str:
    """Materials that each fail (an undefined name: lowering raises and recovers) and are formatted already."""
    return "".join(f"material m{i} {{\n    base = rgb(0.5, 0.25, 0.125)\n    output color(front: base * nope{i})\n}}\n\n"
                   for i in range(n)).rstrip("\n") + "\n"


def cyclic_garbage(work) -> int:
    """How many objects ``work()`` left that only the cyclic collector frees."""
    work()                  # warm: what is made once per process (the parser, caches) is not counted
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        work()
        return gc.collect()
    finally:
        if was:
            gc.enable()


@pytest.mark.parametrize("what", ["lint", "session lint", "format"])
def test_the_front_end_makes_no_reference_cycles(tmp_path, what):
    text = failing_materials(300)
    path = str(tmp_path / "m.mat")
    session = Session()         # kept, as the lint process keeps its own

    def work():
        if what == "lint":
            got = matc.lint(matc.Source(text, path)).diagnostics
        elif what == "session lint":
            session.forget(path)
            with session.active():
                got = lsp_lint(text, path)
        else:
            got = format_pieces(text, path)
        assert len(got) >= 300          # the work was done: a finding (or a piece) per material
    # before: ~30 objects a failed material (its traceback's frames, the lowering's state)
    assert cyclic_garbage(work) < 50


def test_a_matc_process_collects_rarely():
    """`python -m matc` tunes the collector (an in-process run leaves it alone)."""
    probe = ("import gc, sys, matc.cli\n"
             "before = gc.get_threshold()\n"
             "sys.argv = ['matc', '--version']\n"
             "try:\n    matc.cli.main()\n"
             "except SystemExit:\n    pass\n"
             "print(before[0], gc.get_threshold()[0], gc.get_freeze_count() > 0, file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    before, after, frozen = got.stderr.split()[-3:]
    from matc.system.collector import YOUNG
    assert (int(before), int(after), frozen) == (700, YOUNG, "True")
    from matc.cli import main
    gc_before = gc.get_threshold()
    with pytest.raises(SystemExit):
        main(["--version"])
    assert gc.get_threshold() == gc_before


def test_a_lint_process_collects_rarely():
    """The language server's lint process tunes the collector; importing matc leaves it alone."""
    probe = ("import gc, sys\n"
             "before = gc.get_threshold()[0]\n"
             "from matc.lsp import lint_worker\n"
             "imported = gc.get_threshold()[0]\n"
             "lint_worker.main()\n"         # standard input is empty: it ends at once
             "print(before, imported, gc.get_threshold()[0], gc.get_freeze_count() > 0, file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                         stdin=subprocess.DEVNULL)
    from matc.system.collector import YOUNG
    assert got.stderr.split()[-4:] == ["700", "700", str(YOUNG), "True"], got.stderr


def test_a_lint_process_loads_the_front_end_and_passes_before_its_first_job():
    # the first didOpen's lint then pays no imports (~0.1 s of a 5,000-line file's)
    probe = ("import sys\n"
             "from matc.lsp import lint_worker\n"
             "lint_worker.main()\n"         # standard input is empty: it ends at once, having warmed up
             "print(*[m in sys.modules for m in ('matc.frontend.lower', 'matc.passes.lint', 'matc.passes.ranges')],"
             " file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                         stdin=subprocess.DEVNULL)
    assert got.stderr.split()[-3:] == ["True"] * 3, got.stderr


def test_freeze_loaded_freezes_only_what_a_tuned_process_loaded():
    """Before lint forks its workers: in matc's own process what was loaded
    since tune() is frozen too; a program using matc as a library keeps its
    collector as it was."""
    from matc.system.collector import freeze_loaded
    if gc.get_freeze_count() == 0:
        freeze_loaded()
        assert gc.get_freeze_count() == 0
    probe = ("import gc, sys\n"
             "from matc.system import collector\n"
             "collector.tune()\n"
             "frozen = gc.get_freeze_count()\n"
             "loaded = [[i] for i in range(1000)]\n"
             "collector.freeze_loaded()\n"
             "print(gc.get_freeze_count() - frozen >= 1000, file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert got.stderr.split()[-1:] == ["True"], got.stderr


def test_a_deferring_process_collects_between_its_jobs_never_in_one():
    """collector.Deferred (the lint processes'): no pass however much a job
    makes, nor as it is answered; while the process waits, the generation
    CPython's cadence at tune()'s thresholds would reach, and the cycles the
    job left are freed then."""
    from matc.system.collector import MIDDLE, OLD, Deferred
    passes = []

    def seen(phase, info):
        if phase == "stop":
            passes.append(info["generation"])
    was = gc.isenabled()
    gc.callbacks.append(seen)
    try:
        deferred = Deferred()
        deferred.start()
        for _ in range(100_000):        # a job: cycles enough for two passes at tune()'s thresholds
            a = []
            a.append(a)
        last = _Cycle()
        last.me, last = last, weakref.ref(last)
        assert passes == [] and last() is not None
        deferred.done()                 # answered: the pass waits for a pause
        assert passes == [] and deferred.due
        deferred.idle()
        assert passes == [0] and last() is None and not deferred.due
        for _ in range(MIDDLE * OLD - 1):
            deferred.idle()
        assert passes.count(1) == OLD - 1 and passes.count(2) == 1 and passes[MIDDLE - 1] == 1 and passes[-1] == 2
    finally:
        gc.callbacks.remove(seen)
        if was:
            gc.enable()


class _Cycle:
    me = None


def test_deep_runs_pause_the_collector_of_a_tuned_process_only():
    """matc.system.collector.paused, around every run_deep: no pass while
    the last of the runs (nested here) lasts, the collector as it was after;
    left alone where it was off already (a deferring process), and in a
    program that imports matc as a library."""
    from matc.system.deep import run_deep
    assert gc.get_freeze_count() > 0 and gc.isenabled()       # the suite's process is tuned as matc's
    assert run_deep(lambda: (gc.isenabled(), run_deep(gc.isenabled), gc.isenabled())) == (False, False, False)
    assert gc.isenabled()
    gc.disable()
    try:
        assert run_deep(gc.isenabled) is False
        assert not gc.isenabled()
    finally:
        gc.enable()
    probe = ("import gc, sys\n"
             "from matc.system.deep import run_deep\n"
             "print(run_deep(gc.isenabled), gc.isenabled(), gc.get_freeze_count(), file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert got.stderr.split()[-3:] == ["True", "True", "0"], got.stderr
