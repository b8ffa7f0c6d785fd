"""The standard streams, made safe to use whatever state matc was started in.

* A stream that was closed (``>&-``, ``2>&-``, ``<&-``) gets /dev/null on
  its file descriptor, so no file matc opens later lands on 0, 1 or 2 (where
  a library's stray message would go into it).  Reading or writing a closed
  standard input or output still fails, with EBADF, as it would have: a
  command that needs the stream says so (E112, E900) and exits 2.  A closed
  standard error swallows the messages.
* Text streams escape what their encoding cannot show (a file name that is
  not UTF-8, any character in a non-UTF-8 locale) instead of raising.
* After a write to standard output has failed (a full disk, a closed
  stream), :func:`silence_stdout` makes later writes vanish, so the error is
  reported once and the interpreter's last flush does not fail again.
"""
from __future__ import annotations

import contextlib
import errno
import io
import os
import sys

_closed: dict[int, "_ClosedStream"] = {}


class _ClosedStream(io.RawIOBase):
    """Stands in for a standard stream that was closed when matc started."""

    def __init__(self, fd: int):
        super().__init__()
        self.fd, self.silent = fd, False

    def readable(self):
        return self.fd == 0

    def writable(self):
        return self.fd != 0

    def fileno(self):
        return self.fd

    def readinto(self, b):
        raise OSError(errno.EBADF, os.strerror(errno.EBADF))

    def write(self, b):
        if self.silent:
            return len(b)
        raise OSError(errno.EBADF, os.strerror(errno.EBADF))


def _is_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


def _reserve(fd: int) -> None:
    """/dev/null on ``fd`` (which is closed)."""
    null = os.open(os.devnull, os.O_RDWR)
    if null != fd:
        os.dup2(null, fd)
        os.close(null)


def _stand_in(fd: int):
    raw = _closed[fd] = _ClosedStream(fd)
    if fd == 0:
        return io.TextIOWrapper(io.BufferedReader(raw), encoding="utf-8", errors="surrogateescape")
    return io.TextIOWrapper(io.BufferedWriter(raw), encoding="utf-8", errors="backslashreplace",
                            write_through=True)


def setup() -> None:
    """Call once, first thing in main."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is None and not _is_open(fd):
            with contextlib.suppress(OSError):
                _reserve(fd)
            stream = _stand_in(fd)
            if fd == 2:
                _closed[2].silent = True     # nowhere to report anything: messages vanish
            setattr(sys, name, stream)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError, io.UnsupportedOperation):
            stream.reconfigure(errors="backslashreplace")


def silence_stdout() -> None:
    """Later writes to standard output (and what is still buffered) vanish."""
    if 1 in _closed:
        _closed[1].silent = True
        return
    with contextlib.suppress(OSError, ValueError):
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)


def flush_stdout() -> None:
    """Flush standard output (raises OSError when that fails)."""
    stream = sys.stdout
    if stream is not None:
        stream.flush()
