"""Run the ``matc`` command in-process: ``matc.cli.main(argv)`` with standard
input, output and error as bytes in memory, and the environment and working
directory set for the run and put back after it.

What a run returns reads like ``subprocess.run(..., capture_output=True)``'s
result, so a test can switch between the two.  Behaviour that only a process
has (the console script, exit by signal, a closed or broken standard stream,
``os._exit`` after an interruption) is tested with real subprocesses
(test_robust_signals.py, test_robust_outputs.py, test_cli.py's few).

``main(argv)`` starts each run with empty per-run state (the inputs it must
never overwrite, the source texts kept for carets) and, called with an argv,
always ends by raising SystemExit with the exit status.
"""
from __future__ import annotations

import contextlib
import io
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Result:
    args: list
    returncode: int
    stdout: Union[bytes, str]
    stderr: Union[bytes, str]


@contextlib.contextmanager
def _environment(env: Optional[Mapping[str, str]], cwd):
    saved_env, saved_cwd = dict(os.environ), os.getcwd()
    os.environ.pop("MATC_DEBUG", None)          # a traceback is what the tests look for, never what they ask for
    os.environ.update(env or {})
    os.chdir(cwd or ROOT)
    try:
        yield
    finally:
        os.chdir(saved_cwd)
        os.environ.clear()
        os.environ.update(saved_env)


class _Kept(io.BytesIO):
    """A buffer that keeps its bytes when the text stream over it is closed
    (a TextIOWrapper closes its buffer when it is collected)."""

    def close(self):
        pass


def _writer(buf: io.BytesIO) -> io.TextIOWrapper:
    return io.TextIOWrapper(buf, encoding="utf-8", write_through=True)


def matc(*args, input: Optional[bytes | str] = None, cwd=None, env: Optional[Mapping[str, str]] = None,
         text: bool = False) -> Result:
    """One ``matc ARGS`` run.  ``input`` is standard input (empty when None);
    ``env`` adds to the environment; ``text`` decodes the outputs as UTF-8."""
    from matc.cli import main
    argv = [os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in args]
    if isinstance(input, str):
        input = input.encode("utf-8")
    out, err = _Kept(), _Kept()
    saved = sys.stdin, sys.stdout, sys.stderr
    with _environment(env, cwd):
        sys.stdin = io.TextIOWrapper(io.BytesIO(input or b""), encoding="utf-8", errors="surrogateescape")
        sys.stdout, sys.stderr = _writer(out), _writer(err)
        try:
            main(argv)
            status = 0
        except SystemExit as e:
            status = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
        finally:
            with contextlib.suppress(Exception):
                sys.stdout.flush()
                sys.stderr.flush()
            sys.stdin, sys.stdout, sys.stderr = saved
    stdout, stderr = out.getvalue(), err.getvalue()
    for stream in (stdout, stderr):
        assert b"Traceback (most recent call last)" not in stream, stderr.decode(errors="replace")
        assert b"RecursionError" not in stream
    if text:
        return Result(argv, status, stdout.decode("utf-8", "replace"), stderr.decode("utf-8", "replace"))
    return Result(argv, status, stdout, stderr)


def process(*args, input: Optional[bytes | str] = None, cwd=None, env: Optional[Mapping[str, str]] = None,
            program=(sys.executable, "-m", "matc"), timeout: float = 120, text: bool = False):
    """One real ``python -m matc ARGS`` process (or ``program``), for what only
    a process shows: the same arguments as :func:`matc` (standard input
    is /dev/null when ``input`` is None), and ``subprocess.run``'s result.  It imports this checkout's matc, runs in
    ``cwd`` (the repository when None) and never inherits MATC_DEBUG."""
    import subprocess
    full_env = {k: v for k, v in os.environ.items() if k != "MATC_DEBUG"}
    full_env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), full_env.get("PYTHONPATH")) if p)
    full_env.update(env or {})
    if isinstance(input, str):
        input = input.encode("utf-8")
    stdin = {"stdin": subprocess.DEVNULL} if input is None else {"input": input}
    argv = [os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in args]
    r = subprocess.run([*program, *argv], capture_output=True, cwd=cwd or ROOT, env=full_env,
                       timeout=timeout, **stdin)
    assert b"Traceback (most recent call last)" not in r.stdout + r.stderr, r.stderr.decode(errors="replace")
    if text:
        r.stdout, r.stderr = r.stdout.decode("utf-8", "replace"), r.stderr.decode("utf-8", "replace")
    return r
