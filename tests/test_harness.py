"""The robustness harness: a guarded run past its time is stopped as a hang
and one past its address space fails with a MemoryError, each failing its
test and not the session.  The suite's conftest: a suite started as a
background job still lets its children see SIGINT, and each pytest-xdist
worker keeps a lint cache of its own."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import robust_support as rs

TESTS = Path(__file__).resolve().parent


@pytest.mark.skipif(not hasattr(signal, "setitimer") or not hasattr(os, "mkfifo"), reason="POSIX timers and FIFOs")
def test_a_guarded_run_past_its_time_is_a_hang_and_the_process_goes_on(tmp_path):
    """A FIFO that never gets a writer is waited for, as cat waits: the guard
    stops the run, and this process's directory and streams are put back."""
    os.mkfifo(tmp_path / "pipe.mat")
    cwd, streams = os.getcwd(), (sys.stdin, sys.stdout, sys.stderr)
    try:
        run = rs.run_guarded(["lint", "pipe.mat"], cwd=tmp_path, timeout=0.2)      # 2 s of wall time
    finally:        # a writer that comes and goes ends a wait left on another thread
        _come_and_go(tmp_path / "pipe.mat")
    assert run.status == "hang" and [k for k, _ in rs.problems(run)] == ["hang"], run
    assert os.getcwd() == cwd and (sys.stdin, sys.stdout, sys.stderr) == streams
    (tmp_path / "ok.mat").write_text(rs.GOOD_MAT)
    assert rs.run_guarded(["lint", "ok.mat"], cwd=tmp_path).status == 0       # and the next run is whole


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="POSIX timers")
def test_a_guarded_run_that_spins_is_stopped_by_its_cpu_time(tmp_path, monkeypatch):
    import matc.cli

    def spin(argv):
        while True:
            pass
    monkeypatch.setattr(matc.cli, "_run", spin)
    run = rs.run_guarded(["lint", "x.mat"], cwd=tmp_path, timeout=0.3)
    assert run.status == "hang" and [k for k, _ in rs.problems(run)] == ["hang"], run


def _come_and_go(fifo) -> None:
    """Open ``fifo`` for writing and close it: a reader waiting on it sees end of file."""
    try:
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
    except OSError:                 # ENXIO: nobody has it open for reading
        pass


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="Linux: the guard reads VmSize")
def test_a_guarded_run_may_map_only_its_budget_and_the_limit_is_put_back():
    import resource
    before = resource.getrlimit(resource.RLIMIT_AS)
    with rs._address_space(64 << 20):
        with pytest.raises(MemoryError):
            bytearray(256 << 20)
    assert resource.getrlimit(resource.RLIMIT_AS) == before
    assert len(bytearray(256 << 20)) == 256 << 20


def _after_conftest(code: str, env=None, **popen) -> str:
    """What ``code`` prints in a fresh interpreter once tests/conftest.py is imported."""
    r = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(TESTS)!r}); import conftest\n{code}"],
                       capture_output=True, text=True, timeout=120, env=env, **popen)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="POSIX signals")
def test_a_suite_started_with_sigint_ignored_gives_its_children_the_default():
    """`nohup pytest &` from a script starts pytest with SIGINT and SIGHUP
    ignored, which every child would inherit (the interrupt tests failed)."""
    def ignore():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    child = ("import signal, subprocess, sys\n"
             "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n"
             "subprocess.run([sys.executable, '-c', 'import signal; print(*(signal.getsignal(s) != signal.SIG_IGN "
             "for s in (signal.SIGINT, signal.SIGHUP)))'])")
    assert _after_conftest(child, preexec_fn=ignore) == ["True", "True", "True"]


def test_each_xdist_worker_has_a_lint_cache_of_its_own(tmp_path):
    show = "import os; print(os.environ['MATC_CACHE_DIR'])"
    env = {k: v for k, v in os.environ.items() if k not in ("MATC_CACHE_DIR", "MATC_TEST_CACHE_DIR")}
    (controller,) = _after_conftest(show, env=env)
    env.update(MATC_CACHE_DIR=controller, MATC_TEST_CACHE_DIR=controller, PYTEST_XDIST_WORKER="gw1")
    (worker,) = _after_conftest(show, env=env)
    assert worker != controller
    chosen = str(tmp_path / "mine")                  # the user's own folder is kept, in every worker
    env.update(MATC_CACHE_DIR=chosen)
    assert _after_conftest(show, env=env) == [chosen]


def test_an_in_process_run_uses_the_temporary_directory_its_environment_names(tmp_path, monkeypatch):
    """TMPDIR given to an in-process run is where tempfile puts things during
    it, as in a process started with it, and the environment, the working
    directory and tempfile's choice are put back after it."""
    import tempfile

    import cli_support
    before, cwd = dict(os.environ), os.getcwd()
    chosen = tempfile.gettempdir()
    (tmp_path / "tmp").mkdir()
    seen = {}

    def main(argv):
        seen.update(tempdir=tempfile.gettempdir(), home=os.environ.get("HOME"), cwd=os.getcwd())
        raise SystemExit(0)
    import matc.cli
    monkeypatch.setattr(matc.cli, "main", main)
    r = cli_support.matc("lint", env={"TMPDIR": str(tmp_path / "tmp"), "HOME": None}, cwd=tmp_path)
    assert r.returncode == 0
    assert seen == {"tempdir": str(tmp_path / "tmp"), "home": None, "cwd": str(tmp_path)}
    assert dict(os.environ) == before and os.getcwd() == cwd and tempfile.gettempdir() == chosen
