"""The robustness harness: a forked run that hangs is tried again in a fresh
interpreter, whose result reads like a forked one.  The suite's conftest: a
suite started as a background job still lets its children see SIGINT, and
each pytest-xdist worker keeps a lint cache of its own."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import robust_support as rs

TESTS = Path(__file__).resolve().parent


def test_a_forked_hang_is_retried_in_a_fresh_interpreter(monkeypatch, tmp_path):
    monkeypatch.setattr(rs, "_run_forked_once", lambda *a: rs.Run(list(a[0]), status="hang", escaped="hang"))
    (tmp_path / "dir.mat").mkdir()
    run = rs.run_forked(["compile", "dir.mat"], cwd=tmp_path)
    assert run.status == 2 and b"is a directory" in run.err and run.err_written == len(run.err)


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
