"""Seeing a file's saves as they happen: on Linux an inotify descriptor on
the file's folder (editors save by writing in place or by renaming a new
file over the old, both seen there), which select() can wait on beside a
socket; elsewhere, or where inotify cannot be had, no descriptor and the
caller looks at the file's stamp every POLL seconds.  Either way a change
is decided by the stamp (inode, mtime, size), so an event for another file
in the folder costs one stat and nothing more.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

POLL = 0.02                 # s between looks at the stamp where no notification comes
BACKSTOP = 0.5              # s between looks even with notification (a change it cannot see: a remote mount)

# inotify(7): what a save does to the folder that holds the file
_IN_ATTRIB, _IN_CLOSE_WRITE, _IN_MOVED_FROM, _IN_MOVED_TO = 0x4, 0x8, 0x40, 0x80
_IN_CREATE, _IN_DELETE = 0x100, 0x200
_MASK = _IN_ATTRIB | _IN_CLOSE_WRITE | _IN_MOVED_FROM | _IN_MOVED_TO | _IN_CREATE | _IN_DELETE


def stamp(path) -> Optional[tuple]:
    """What changes when the file is saved (an editor's rename included); None: no file."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns, st.st_size


class FileWatch:
    """``changed()`` is true once per save of ``path``; ``fileno()`` is a
    descriptor that becomes readable when one may have happened (None: poll
    every ``interval`` s instead)."""

    def __init__(self, path):
        self.path = Path(path)
        self.last = stamp(self.path)
        self._fd = _inotify(self.path.resolve().parent) if sys.platform.startswith("linux") else None

    @property
    def interval(self) -> float:
        return POLL if self._fd is None else BACKSTOP

    def fileno(self) -> Optional[int]:
        return self._fd

    def changed(self) -> bool:
        if self._fd is not None:
            _drain(self._fd)
        now = stamp(self.path)
        if now == self.last:
            return False
        self.last = now
        return True

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _inotify(folder: Path) -> Optional[int]:
    """A non-blocking inotify descriptor watching ``folder``, or None."""
    try:
        import ctypes
        import ctypes.util
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if fd < 0:
            return None
        if libc.inotify_add_watch(fd, os.fsencode(folder), _MASK) < 0:
            os.close(fd)
            return None
        return fd
    except (OSError, AttributeError, ValueError):
        return None


def _drain(fd: int) -> None:
    """Read the events waiting (what they say is not needed: the stamp decides)."""
    while True:
        try:
            if not os.read(fd, 65536):
                return
        except OSError:             # BlockingIOError: nothing more waits
            return
