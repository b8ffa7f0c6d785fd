"""Writing outputs: whole or not at all, never over an input, never over a
device node or a symlink.

What a target path is decides how it is written (see matc(1), "Outputs"):

* a regular file, or a name that does not exist yet: written to a temporary
  file in the same directory, ``.NAME.matc-tmp-PID-RANDOM.EXT`` (ASCII only,
  so a library that cannot take the real name can still write it), which is
  then renamed over the target.  An existing target keeps its mode, and its
  owner and group where that is permitted.  A symlink to a regular file
  stays a symlink: the file it names is replaced, where the name is the
  user's own (``-o FILE``).  A name matc made (a pattern's {material} and
  {map}, an import's bitmaps, a build's outputs and record) is written with
  ``follow_links=False``: a symlink found there was not asked for, so the
  file replaces the link and what the link names is left alone.
* a character device or a FIFO (``/dev/null``, ``/dev/stdout``, a named
  pipe): written through, opened without creating or renaming anything.
  When it is this process's own standard output or error, that stream is
  written.
* anything else (a directory, a block device, a socket): refused.

A temporary file is removed on any exception and on SIGTERM, SIGINT and
SIGHUP (which then end matc with status 128 + the signal's number).  One left
by a process killed outright (SIGKILL) is removed by the next write to the
same target once its process is gone or it has not changed for
``STALE_TEMP_SECONDS``.

Every failure here is a :class:`MatcError` with one E900 diagnostic naming
the path.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import stat
import threading
import time
from pathlib import Path
from typing import Iterable, Optional

from matc.diagnostics import MatcError, diag
from matc.display import display_path
from matc.limits import STALE_TEMP_SECONDS
from matc.system.run_state import current, run_scope

TEMP_MARK = ".matc-tmp-"
#: Longest part of the target's name kept in a temporary file's name (NAME_MAX is 255).
_NAME_KEPT = 100
_SAFE_CHAR = re.compile(r"[^A-Za-z0-9._+-]")
_TEMP_TAIL = re.compile(r"(\d+)-[0-9a-f]{8}(\.[A-Za-z0-9_+-]*)?")


class Interrupted(BaseException):
    """A terminating signal arrived while an output was being written.  A
    BaseException, like KeyboardInterrupt, so that no ``except Exception``
    swallows it on its way to matc.cli.main."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        return 128 + self.signum

    @property
    def name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"


def write_error(path, reason: str) -> MatcError:
    return MatcError([diag("E900", f"cannot write {display_path(path)}: {reason}")])


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


# --------------------------------------------------------------------------- inputs


def _identity(path) -> Optional[tuple[int, int]]:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def note_input(path) -> None:
    """Remember that this run reads ``path`` (it may then never be an output).
    The run's inputs end with it (matc.system.run_state): a file an earlier
    run in the same process read may have been deleted and its inode number
    reused since."""
    state = current()
    if path in (None, "-") or state is None:
        return
    ident = _identity(path)
    if ident is not None:
        state.inputs.add(ident)


def _is_input(st: os.stat_result) -> bool:
    # Reading and writing the same character device (/dev/null, a terminal) loses nothing.
    state = current()
    return (state is not None and not stat.S_ISCHR(st.st_mode)
            and (st.st_dev, st.st_ino) in state.inputs)


def _resolved(path) -> str:
    """Where ``path`` ends up once every symbolic link is followed (also for a
    name that does not exist yet: a dangling link names its target)."""
    try:
        return os.path.normcase(os.path.realpath(path))
    except (OSError, ValueError):       # a NUL in the name: nothing to follow
        return os.path.normcase(os.path.abspath(path))


def guard_outputs(outputs: Iterable[Optional[str]], inputs: Iterable[Optional[str]]) -> None:
    """Before any work: note ``inputs`` and refuse (E900) an output that is one
    of them, or two outputs that are one file: the same path once symbolic
    links are followed (a dangling link names a file the other output would
    create), or the same file by identity (a hard link).  Every command that
    writes files passes all its outputs here at once: maps, packages, every
    material's."""
    with run_scope():       # outside a run, this call is one: its inputs count
        _guard(outputs, inputs)


def _guard(outputs, inputs) -> None:
    named = set()
    for p in inputs:
        note_input(p)
        if p not in (None, "-"):
            named.add(_resolved(p))
    by_identity: dict[tuple[int, int], str] = {}
    by_path: dict[str, str] = {}
    for out in outputs:
        if out in (None, "-"):
            continue
        try:
            st = os.stat(out)
        except (OSError, ValueError):
            st = None
        if st is not None and stat.S_ISCHR(st.st_mode):
            continue        # /dev/null or /dev/stdout twice loses nothing
        where = _resolved(out)
        if (st is not None and _is_input(st)) or where in named:
            raise _input_error(out)
        other = by_path.get(where) or (by_identity.get((st.st_dev, st.st_ino)) if st is not None else None)
        if other is not None:
            how = " once symbolic links are followed" if os.path.islink(out) or os.path.islink(other) else ""
            raise write_error(out, f"it is the same file as {display_path(other)}{how}, another output of "
                                   "this run; choose another output file")
        by_path[where] = out
        if st is not None:
            by_identity[(st.st_dev, st.st_ino)] = out


def _input_error(path) -> MatcError:
    return write_error(path, "it is an input of this run; choose another output file")


# --------------------------------------------------------------------------- signals


_TERMINATING = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGINT", "SIGHUP") if hasattr(signal, n))


def _raise_interrupted(signum, frame):
    _ignore_signals()      # the clean-up that follows must not be interrupted again
    raise Interrupted(signum)


def _ignore_signals():
    for s in _TERMINATING:
        with contextlib.suppress(OSError, ValueError):
            signal.signal(s, signal.SIG_IGN)


@contextlib.contextmanager
def signals_raise():
    """While inside, SIGTERM, SIGINT and SIGHUP raise :class:`Interrupted`
    (in the main thread, where Python runs signal handlers; elsewhere and
    where a signal does not exist, nothing changes).  Handlers are restored
    on the way out.  A signal that was ignored when matc started (nohup)
    stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}
    for s in _TERMINATING:
        try:
            old = signal.getsignal(s)
            if old is not signal.SIG_IGN:
                saved[s] = old
                signal.signal(s, _raise_interrupted)
        except (OSError, ValueError):
            continue
    try:
        yield
    finally:
        for s, old in saved.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(s, old if old is not None else signal.SIG_DFL)


# --------------------------------------------------------------------------- temporary files


def _ascii_name(name: str) -> str:
    return _SAFE_CHAR.sub("_", name)[:_NAME_KEPT]


def temp_prefix(target: Path) -> str:
    """The start of every temporary file's name for ``target``."""
    return f".{_ascii_name(target.name)}{TEMP_MARK}"


def _ascii_suffix(target: Path, suffix: str) -> str:
    suffix = suffix or target.suffix
    return suffix if not _SAFE_CHAR.search(suffix[1:]) else ""


def _make_temp(directory: Path, prefix: str, suffix: str) -> str:
    """A new empty file (0600) named PREFIX + PID-RANDOM + SUFFIX."""
    for _ in range(100):
        name = directory / f"{prefix}{os.getpid()}-{os.urandom(4).hex()}{suffix}"
        try:
            fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return str(name)
    raise FileExistsError(errno.EEXIST, "cannot find an unused temporary file name")


def _remove_own(directory: Path, prefix: str) -> None:
    """Remove this process's temporary files of ``prefix`` (a signal can land
    after _make_temp created one and before its name was returned)."""
    own = f"{prefix}{os.getpid()}-"
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            if entry.name.startswith(own):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` still runs.  Where that cannot be told (not
    POSIX), yes: the age rule alone then cleans up."""
    if pid == os.getpid() or os.name != "posix":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:          # EPERM: someone else's process
        return True
    return True


def clean_leftovers(directory: Path, prefix: str, now: Optional[float] = None) -> list[str]:
    """Remove the temporary files of one target that a killed run left: those
    whose process is gone or that have not changed for STALE_TEMP_SECONDS.
    Returns the names removed."""
    now = time.time() if now is None else now
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        m = _TEMP_TAIL.fullmatch(entry.name[len(prefix):])
        if m is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if not stat.S_ISREG(st.st_mode):
                continue
            if _alive(int(m.group(1))) and now - st.st_mtime < STALE_TEMP_SECONDS:
                continue
            os.unlink(entry.path)
            removed.append(entry.name)
        except OSError:
            continue
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _take_over(tmp: str, old: Optional[os.stat_result]) -> None:
    """Give the temporary file the metadata the output should have: the old
    file's mode, owner and group, or those of any new file."""
    if old is None:
        os.chmod(tmp, 0o666 & ~_umask())
        return
    if hasattr(os, "chown") and os.name == "posix":
        with contextlib.suppress(OSError):      # not permitted: the file becomes ours
            os.chown(tmp, old.st_uid, old.st_gid)
    os.chmod(tmp, stat.S_IMODE(old.st_mode))


# --------------------------------------------------------------------------- what a target is


def _std_stream_fd(st: os.stat_result) -> Optional[int]:
    """1 or 2 when ``st`` is this process's standard output or error."""
    for fd in (1, 2):
        try:
            own = os.fstat(fd)
        except OSError:
            continue
        if (own.st_dev, own.st_ino) == (st.st_dev, st.st_ino) and not stat.S_ISREG(st.st_mode):
            return fd
    return None


def _target(path, in_place: bool = False, follow_links: bool = True) -> tuple[str, Path, Optional[os.stat_result]]:
    """("file", the file to replace, its stat or None) or ("through", the path
    to open, its stat); MatcError E900 for what matc does not write.
    ``in_place``: the target is an input on purpose (matc fmt rewrites its
    files), and only a regular file is rewritten.  ``follow_links`` False: a
    symlink at ``path`` is replaced by a new file, never written through."""
    if not follow_links and os.path.islink(path):
        return "file", Path(path), None
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise write_error(path, _reason(e))
    if st is None or stat.S_ISREG(st.st_mode):
        # A symlink (dangling too) keeps pointing where it did: replace what it names.
        real = Path(os.path.realpath(path)) if os.path.islink(path) else Path(path)
        if st is not None and _is_input(st) and not in_place:
            raise _input_error(path)
        return "file", real, st
    if in_place:
        raise write_error(path, "it is not a regular file, so it is not rewritten in place")
    if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
        if _is_input(st):
            raise _input_error(path)
        return "through", Path(path), st
    what = ("a directory" if stat.S_ISDIR(st.st_mode) else "a block device" if stat.S_ISBLK(st.st_mode)
            else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
    raise write_error(path, f"it is {what}; matc writes regular files, character devices and FIFOs")


@contextlib.contextmanager
def _open_through(path: Path, st: os.stat_result):
    """A binary file open on a device or FIFO, never creating anything."""
    fd = _std_stream_fd(st)
    if fd is not None:
        import sys
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        fd = os.dup(fd)
    else:
        fd = os.open(path, os.O_WRONLY | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0))
    with open(fd, "wb", closefd=True) as f:
        yield f


# --------------------------------------------------------------------------- writing


def _check_unchanged(path, target: Path, digest: bytes) -> None:
    """Refuse (E900) to replace ``target`` unless it still holds what was
    read from it (``digest``: its SHA-256 then): a rewrite in place (lint
    --fix, fmt) must not lose what an editor saved while matc was working."""
    import hashlib
    try:
        now = hashlib.sha256(target.read_bytes()).digest()
    except OSError as e:
        raise write_error(path, _reason(e)) from None
    if now != digest:
        raise MatcError([diag("E900", f"{display_path(path)} changed while matc was working on it; it is left as "
                                      "it was saved (run again to work on the new content)")])


@contextlib.contextmanager
def atomic_path(path, suffix: str = "", *, in_place: bool = False, follow_links: bool = True,
                unchanged: Optional[bytes] = None):
    """Yields a path to write the whole output to (for libraries that take a
    file name); when the body returns, that is what ``path`` holds.  For a
    regular target it is a temporary file beside it, renamed over it; for a
    device or FIFO one in the system's temporary directory, copied to it.
    ``suffix`` (default: the target's) ends the temporary name so a library
    can tell the format.  ``in_place``, ``follow_links``: see :func:`_target`;
    ``unchanged``: the SHA-256 of what was read from ``path``, which it must
    still hold just before the rename (else E900 and nothing is written)."""
    with signals_raise():
        kind, target, st = _target(path, in_place, follow_links)
        if kind == "file":
            directory = target.parent
        else:
            import tempfile
            directory = Path(tempfile.gettempdir())
        prefix = temp_prefix(target)
        tmp = None
        try:
            clean_leftovers(directory, prefix)
            tmp = _make_temp(directory, prefix, _ascii_suffix(target, suffix))
            yield tmp
            if kind == "file":
                _take_over(tmp, st)
                if unchanged is not None:
                    _check_unchanged(path, target, unchanged)
                os.replace(tmp, target)
            else:
                import shutil
                with open(tmp, "rb") as src, _open_through(target, st) as dst:
                    shutil.copyfileobj(src, dst, 1 << 20)
                os.unlink(tmp)
        except BaseException as e:
            _ignore_signals()
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            else:       # interrupted between creating the file and learning its name
                _remove_own(directory, prefix)
            if isinstance(e, OSError) and not isinstance(e, BrokenPipeError):
                raise write_error(path, _reason(e)) from e
            raise


def _write_all(f, data: bytes) -> None:
    f.write(data)
    f.flush()


def write_atomic(path, data: bytes, *, in_place: bool = False, follow_links: bool = True,
                 unchanged: Optional[bytes] = None) -> None:
    """``data`` to ``path``: atomically for a regular file (fsync'ed before the
    rename), straight through for a device or FIFO (``follow_links``: see
    :func:`_target`; ``unchanged``: see :func:`atomic_path`)."""
    with signals_raise():
        kind, target, st = _target(path, in_place, follow_links)
        if kind == "through":
            try:
                with _open_through(target, st) as f:
                    _write_all(f, data)
            except BrokenPipeError:
                raise           # the reader went away, as for standard output
            except OSError as e:
                raise write_error(path, _reason(e)) from e
            return
        with atomic_path(path, in_place=in_place, follow_links=follow_links, unchanged=unchanged) as tmp:
            with open(tmp, "wb") as f:
                _write_all(f, data)
                os.fsync(f.fileno())
