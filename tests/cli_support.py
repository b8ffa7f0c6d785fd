"""The suite's two ways to run the ``matc`` command, behind the conftest
fixtures ``matc_inprocess`` and ``matc_subprocess`` (and robust_support's
fuzzing runs): every test runs matc through one of them.

:func:`matc` runs ``matc.cli.main(argv)`` in this process, with standard
input, output and error as bytes in memory and the environment and working
directory set for the run and put back after it: the fast way, for whatever
a command prints, writes or exits with.  :func:`process` starts a real
``python -m matc`` (or ``program``), for what only a process has: the console
script, exit by signal, a closed or broken standard stream, file descriptors,
an address-space limit, ``os._exit`` after an interruption, the environment
at start-up.

What :func:`matc` returns reads like ``subprocess.run(..., capture_output=True)``'s
result, so a test can switch between the two.  ``main(argv)`` starts each run
with empty per-run state (the inputs it must never overwrite, the source texts
kept for carets) and, called with an argv, always ends by raising SystemExit
with the exit status.
"""
from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

ROOT = Path(__file__).resolve().parent.parent

#: What a run's output may hold in its first bytes that says matc failed
#: inside (both helpers refuse it unless ``check=False``).
TRACEBACK = b"Traceback (most recent call last)"


@dataclass
class Result:
    args: list
    returncode: int
    stdout: Union[bytes, str]
    stderr: Union[bytes, str]
    #: Bytes written to each stream, kept or not (``keep`` caps what is kept).
    out_written: int = 0
    err_written: int = 0
    #: "TypeError: ..." when something other than SystemExit left main (``check=False`` only).
    escaped: Optional[str] = None

    @property
    def output(self):
        """Both streams, standard output first (a test about where a message
        goes reads the one it means)."""
        return self.stdout + self.stderr


def argv_of(args) -> list:
    """The command line as ``main`` gets it from a real one: str, with bytes
    and paths decoded as Python decodes argv (surrogate escapes)."""
    return [os.fsdecode(a) if isinstance(a, (bytes, os.PathLike)) else str(a) for a in args]


def _updated(base: Mapping[str, str], env: Optional[Mapping[str, Optional[str]]]) -> dict:
    """``base`` without MATC_DEBUG (a traceback is what the tests look for,
    never what they ask for), then ``env``: a value None removes the name."""
    full = {k: v for k, v in base.items() if k != "MATC_DEBUG"}
    for k, v in (env or {}).items():
        if v is None:
            full.pop(k, None)
        else:
            full[k] = v
    return full


#: Names tempfile reads once, at its first use (a real process reads them at start-up).
_TEMP_NAMES = ("TMPDIR", "TEMP", "TMP")


def _set_environ(wanted: Mapping[str, str], now: Optional[Mapping[str, str]] = None) -> None:
    """os.environ made equal to ``wanted``, touching only the names that
    differ (each change is a putenv: clearing and refilling the whole
    environment was a third of a short in-process run); ``now``: a copy of
    os.environ as it is, where the caller has one (os.environ's own look-ups
    encode and decode every name: half of this, twice a run)."""
    now = dict(os.environ) if now is None else now
    for k in [k for k in now if k not in wanted]:
        del os.environ[k]
    for k, v in wanted.items():
        if now.get(k) != v:
            os.environ[k] = v


@contextlib.contextmanager
def _environment(env, cwd):
    """The run's environment and working directory, put back after it; a
    temporary directory named in ``env`` is the one tempfile uses during the
    run, as in a process started with it."""
    import tempfile
    saved_env, saved_cwd, saved_tempdir = dict(os.environ), os.getcwd(), tempfile.tempdir
    _set_environ(_updated(saved_env, env), saved_env)
    if set(env or ()) & set(_TEMP_NAMES):
        tempfile.tempdir = None
    os.chdir(cwd or ROOT)
    try:
        yield
    finally:
        os.chdir(saved_cwd)
        _set_environ(saved_env)
        tempfile.tempdir = saved_tempdir


class _Capture(io.BytesIO):
    """A byte stream that counts every byte written and keeps the first
    ``keep`` (all when None), so a run that prints gigabytes cannot exhaust
    memory; kept open when the text stream over it is closed (a TextIOWrapper
    closes its buffer when it is collected, before the bytes are read)."""

    def __init__(self, keep: Optional[int]):
        super().__init__()
        self.keep, self.written = keep, 0

    def write(self, b) -> int:
        n = len(b)
        room = n if self.keep is None else self.keep - self.written
        self.written += n
        if room > 0:
            super().write(bytes(b[:room]))
        return n

    def isatty(self) -> bool:
        return False

    def close(self):
        pass


def _writer(buf: io.BytesIO) -> io.TextIOWrapper:
    return io.TextIOWrapper(buf, encoding="utf-8", errors="surrogateescape", write_through=True)


def _check(stdout: bytes, stderr: bytes) -> None:
    for stream in (stdout, stderr):
        assert TRACEBACK not in stream, stderr.decode(errors="replace")
        assert b"RecursionError" not in stream, stderr.decode(errors="replace")


def matc(*args, input: Optional[bytes | str] = None, cwd=None, env: Optional[Mapping[str, Optional[str]]] = None,
         text: bool = False, check: bool = True, keep: Optional[int] = None) -> Result:
    """One ``matc ARGS`` run in this process.  ``input`` is standard input
    (empty when None); ``cwd`` the working directory (the repository when
    None); ``env`` adds to the environment (None removes a name); ``text``
    decodes the outputs as UTF-8; ``keep`` caps the bytes kept of each stream.
    ``check`` refuses a traceback in the output; ``check=False`` (the fuzzers)
    reports an exception that escaped main in ``escaped`` instead of raising."""
    from matc.cli import main
    argv = argv_of(args)
    if isinstance(input, str):
        input = input.encode("utf-8")
    out, err = _Capture(keep), _Capture(keep)
    saved = sys.stdin, sys.stdout, sys.stderr
    status, escaped = 0, None
    with _environment(env, cwd):
        sys.stdin = io.TextIOWrapper(io.BytesIO(input or b""), encoding="utf-8", errors="surrogateescape")
        sys.stdout, sys.stderr = _writer(out), _writer(err)
        try:
            main(argv)
        except SystemExit as e:
            status = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
        except Exception as e:                       # noqa: BLE001 - whatever escapes is the finding
            if check:
                raise
            status, escaped = None, f"{type(e).__name__}: {str(e)[:300]}"
        finally:
            with contextlib.suppress(Exception):
                sys.stdout.flush()
                sys.stderr.flush()
            sys.stdin, sys.stdout, sys.stderr = saved
    stdout, stderr = out.getvalue(), err.getvalue()
    if check:
        _check(stdout, stderr)
    if text:
        stdout, stderr = stdout.decode("utf-8", "replace"), stderr.decode("utf-8", "replace")
    return Result(argv, status, stdout, stderr, out.written, err.written, escaped)


def _child(args, cwd, env, program, memory, preexec) -> dict:
    """What :func:`process` and :func:`start` give ``subprocess``: the command
    line, this checkout's matc on PYTHONPATH, the environment without
    MATC_DEBUG and with ``env``, the working directory, the limits."""
    full_env = _updated(os.environ, None)
    full_env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), full_env.get("PYTHONPATH")) if p)
    argv = [a if isinstance(a, bytes) else os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in args]
    child = {"args": [*program, *argv], "cwd": cwd or ROOT, "env": _updated(full_env, env)}

    def limits():
        if memory is not None:
            import resource
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        if preexec is not None:
            preexec()
    if memory is not None or preexec is not None:
        child["preexec_fn"] = limits
    return child


def process(*args, input: Optional[bytes | str] = None, cwd=None, env: Optional[Mapping[str, Optional[str]]] = None,
            program=(sys.executable, "-m", "matc"), timeout: float = 120, text: bool = False, check: bool = True,
            stdin=None, stdout=subprocess.PIPE, stderr=subprocess.PIPE, memory: Optional[int] = None,
            preexec=None, **popen):
    """One real ``python -m matc ARGS`` process (or ``program``) run to its
    end, and ``subprocess.run``'s result: the same arguments as :func:`matc`
    (bytes arguments are passed as they are), plus ``stdin`` (a file or
    ``subprocess.DEVNULL``, the default when ``input`` is None), ``stdout``
    and ``stderr`` (``subprocess.STDOUT`` merges them), ``memory`` (an
    address-space limit in bytes, RLIMIT_AS), ``preexec`` and any other
    ``subprocess.run`` keyword.  It imports this checkout's matc, runs in
    ``cwd`` (the repository when None) and never inherits MATC_DEBUG."""
    if isinstance(input, str):
        input = input.encode("utf-8")
    streams = {"input": input} if input is not None else {"stdin": subprocess.DEVNULL if stdin is None else stdin}
    r = subprocess.run(**_child(args, cwd, env, program, memory, preexec), stdout=stdout, stderr=stderr,
                       timeout=timeout, **streams, **popen)
    if check:
        _check(r.stdout or b"", r.stderr or b"")
    if text:
        r.stdout = (r.stdout or b"").decode("utf-8", "replace")
        r.stderr = (r.stderr or b"").decode("utf-8", "replace")
    return r


def start(*args, cwd=None, env: Optional[Mapping[str, Optional[str]]] = None, program=(sys.executable, "-m", "matc"),
          stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, memory: Optional[int] = None,
          preexec=None, **popen) -> subprocess.Popen:
    """The process :func:`process` runs, started and not waited for (a
    ``subprocess.Popen``), for a test that signals it or reads it as it runs."""
    return subprocess.Popen(**_child(args, cwd, env, program, memory, preexec), stdin=stdin, stdout=stdout,
                            stderr=stderr, **popen)
