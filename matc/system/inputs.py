"""How matc reads the bytes of its inputs, and of what kind they are: language
source, matc JSON, protocol bytes, VML (matc.readers.dispatch loads each kind
into materials).

Every file matc reads goes through :func:`read_file`: only a regular file (or
standard input, which may be a pipe), and at most a bounded number of bytes,
so a device, /proc or a growing file can neither block matc nor exhaust its
memory.  An input named on the command line (:func:`read_source`) may also be
a pipe: a FIFO or a process substitution (``matc lint <(git show HEAD:a.mat)``),
read as cat reads it, waiting for a writer; imports, scenes, bitmaps and the
files of a walked directory stay regular files only."""
from __future__ import annotations

import os
import select
import stat
import sys
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Optional

from matc.diagnostics import Diagnostic, diag
from matc.display import display_path
from matc.limits import MAX_DATA_BYTES, MAX_TEXT_BYTES
from matc.system.run_state import current as current_run

KINDS = ("mat", "json", "bytes", "vml")
TEXT_KINDS = ("mat", "json")
#: File name extension -> the kind of input it is (any other: the content decides, see sniff).
KIND_OF_EXTENSION = MappingProxyType({".mat": "mat", ".json": "json", ".bin": "bytes", ".bytes": "bytes",
                                      ".verse": "bytes", ".vml": "vml", ".xml": "vml"})

_NOT_REGULAR = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                (stat.S_ISSOCK, "a socket"))


class ReadError(Exception):
    """A file matc will not or cannot read; the message is one line, the reason."""


@dataclass(frozen=True)
class Source:
    """An input given as text or bytes rather than as a file (the library API,
    matc.api).  ``name`` is what diagnostics call it; its extension, when it
    has one, says how to read it, else the content does, as for a file."""
    data: "bytes | str"
    name: str = "<input>"

    def read(self) -> bytes:
        return self.data.encode("utf-8") if isinstance(self.data, str) else bytes(self.data)


def source_name(src) -> str:
    """What diagnostics call an input: a Source's name, "<stdin>" for "-", a path as given."""
    if isinstance(src, Source):
        return src.name
    path = os.fspath(src)
    return "<stdin>" if path == "-" else path


def source_path(src) -> Optional[str]:
    """The file an input names, None for a Source or standard input."""
    if isinstance(src, Source):
        return None
    path = os.fspath(src)
    return None if path == "-" else path


def read_source(src, limit: int = MAX_DATA_BYTES) -> bytes:
    """The bytes of an input named on the command line or given to the API: a
    path (a regular file or a pipe), "-" or a Source (ReadError as read_file)."""
    if isinstance(src, Source):
        data = src.read()
        if len(data) > limit:
            raise ReadError(too_large(display_path(src.name), limit))
        return data
    return read_file(os.fspath(src), limit, pipes=True)


def _kind_of(mode: int) -> str:
    return next((what for test, what in _NOT_REGULAR if test(mode)), "not a regular file")


def not_regular(path: str) -> Optional[str]:
    """Why ``path`` is not read as a file matc found itself (a walked
    directory's entry), which only a regular file is; None when it is, or
    when stat fails (reading it then says why)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    return None if stat.S_ISREG(mode) else _refusal(display_path(path), mode, False)


def not_rewritable(path: str) -> Optional[Diagnostic]:
    """E112 when ``path`` is not a regular file that can be rewritten in
    place (a pipe can be read, but a rewrite would need a file): refused
    before a FIFO's writer is waited on."""
    why = not_regular(path)
    if why is None:
        return None
    return diag("E112", f"{why}; fmt rewrites only a regular file in place (--check and --diff read a pipe)")


def _refusal(shown: str, mode: int, pipes: bool) -> str:
    return f"cannot read {shown}: it is {_kind_of(mode)}, not a regular file{' or a pipe' if pipes else ''}"


def _mib(n: int) -> str:
    return f"{n / (1 << 20):g} MiB"


def read_file(path: str, limit: int = MAX_DATA_BYTES, *, pipes: bool = False) -> bytes:
    """The bytes of ``path`` ("-": standard input), at most ``limit`` of them.

    Only a regular file is opened (stat first, so a device is never opened,
    then O_NONBLOCK and fstat, so a FIFO swapped in meanwhile cannot block);
    with ``pipes``, a FIFO too (see _read_pipe).  At most ``limit + 1`` bytes
    are read, so a file whose size stat does not tell (/proc, a pipe) or that
    grows cannot exhaust memory.  Raises ReadError."""
    if path == "-":
        return _read_stdin(limit)
    shown = display_path(path)

    def readable(mode: int) -> bool:
        return stat.S_ISREG(mode) or (pipes and stat.S_ISFIFO(mode))
    try:
        st = os.stat(path)
        if not readable(st.st_mode):
            raise ReadError(_refusal(shown, st.st_mode, pipes))
        piped = _pipes_read()
        if stat.S_ISFIFO(st.st_mode) and (st.st_dev, st.st_ino) in piped:
            return _piped(piped[st.st_dev, st.st_ino])
        flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | \
            getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
        fd = os.open(path, flags)
    except (OSError, ValueError) as e:     # ValueError: a NUL in the name
        raise ReadError(f"cannot read {shown}: {getattr(e, 'strerror', None) or e}") from None
    try:
        st = os.fstat(fd)
        if not readable(st.st_mode):
            raise ReadError(_refusal(shown, st.st_mode, pipes))
        if stat.S_ISFIFO(st.st_mode):
            try:
                got = _read_pipe(fd, limit, shown)
            except ReadError as e:    # the same refusal next time, not a second wait
                got = e
            piped[st.st_dev, st.st_ino] = got
            return _piped(got)
        if st.st_size > limit:        # no need to read it to know
            raise ReadError(too_large(shown, limit))
        if _in_pseudo_filesystem(path):
            raise ReadError(f"cannot read {shown}: it is a kernel pseudo-file, not a material file")
        data = _read_bounded(lambda n: os.read(fd, n), limit, shown)
        if data and st.st_size == 0:  # a pseudo-file mounted elsewhere: its size says nothing
            raise ReadError(f"cannot read {shown}: it is a kernel pseudo-file, not a material file")
        return data
    except OSError as e:
        raise ReadError(f"cannot read {shown}: {e.strerror or e}") from None
    finally:
        os.close(fd)


#: What pipes read outside any run held (code below the commands and the
#: library calling read_file itself); a run keeps its own (_pipes_read).
_PIPED_OUTSIDE_RUNS: dict = {}


def _pipes_read() -> dict:
    """What each pipe read in this run held (or why it could not be read), by
    (device, inode): a pipe can be read only once, and a command may read its
    input more than once (bake reads a VML input's bitmaps apart from its
    materials; lint reads again what it could not read the first time).  The
    run's own (matc.system.run_state: a command, a library call, a language
    server request), so a process that lives on neither keeps every pipe's
    bytes nor answers a later run's pipe with an earlier one's."""
    state = current_run()
    return _PIPED_OUTSIDE_RUNS if state is None else state.pipes


def _piped(got) -> bytes:
    if isinstance(got, ReadError):
        raise got
    return got


def _read_pipe(fd: int, limit: int, shown: str) -> bytes:
    """A FIFO's bytes, up to its writer's end of file, as cat reads them.

    Opened without blocking (a device swapped in for it is never waited on);
    then, where poll can wait on a pipe, it waits for a writer as cat does
    (blocked in open) -- SIGINT or SIGTERM ends the wait (exit 130 or 143), as
    any signal ends matc.  Without poll (Windows) the read blocks until data
    or end of file."""
    poller = select.poll() if hasattr(select, "poll") else None
    if poller is None:
        _block(fd)
    else:
        poller.register(fd, select.POLLIN)

    def read(n: int) -> bytes:
        nonlocal poller
        while True:
            if poller is not None:
                events = poller.poll()      # data, or POLLHUP once a writer has come and gone
                if any(ev & select.POLLNVAL for _, ev in events):    # poll cannot wait on it here
                    poller = None
                    _block(fd)
            try:
                return os.read(fd, n)
            except BlockingIOError:
                continue
    return _read_bounded(read, limit, shown)


def _block(fd: int) -> None:
    if hasattr(os, "set_blocking"):
        os.set_blocking(fd, True)


#: Kernel pseudo-filesystems: their "regular files" are process state (the
#: environment, memory maps, credentials), never materials.  A link to one, as
#: a hostile repository can commit, must not put its bytes into a CI log.
_PSEUDO_ROOTS = ("/proc", "/sys")


def _in_pseudo_filesystem(path: str) -> bool:
    if os.name != "posix":
        return False
    real = real_file(path)
    return real is not None and any((real == r or real.startswith(r + "/")) and os.path.isdir(r)
                                    for r in _PSEUDO_ROOTS)


def real_path(path) -> Optional[str]:
    """os.path.realpath of ``path``; None where it fails."""
    try:
        return os.path.realpath(path)
    except (OSError, ValueError):
        return None


def real_dir(d) -> Optional[str]:
    """real_path of a directory, once per run (a thousand files read from one
    directory have the same: resolving it again for each was 4 % of linting
    them)."""
    state = current_run()
    if state is None:
        return real_path(d)
    key = str(d)
    if key not in state.real_dirs:
        state.real_dirs[key] = real_path(d)
    return state.real_dirs[key]


def real_file(path) -> Optional[str]:
    """real_path of a file: its directory's (real_dir, kept for the run) and
    its name, where that is no symbolic link; realpath as it is otherwise and
    off POSIX.  (realpath's walk of every directory above it, for each of a
    thousand files read, was 2 % of linting them, and again as much for the
    check that none is a kernel pseudo-file.)"""
    path = os.fspath(path)
    head, name = os.path.split(path)
    if os.name != "posix" or name in ("", ".", "..") or "\0" in path or os.path.islink(path):
        return real_path(path)
    d = real_dir(head or ".")
    return os.path.join(d, name) if d is not None else None


def _read_stdin(limit: int) -> bytes:
    stream = getattr(sys.stdin, "buffer", None)
    if stream is None or stream.closed:
        raise ReadError("cannot read standard input: it is closed")
    try:
        return _read_bounded(stream.read, limit, "standard input")
    except (OSError, ValueError) as e:
        raise ReadError(f"cannot read standard input: {getattr(e, 'strerror', None) or e}") from None


def _read_bounded(read, limit: int, shown: str) -> bytes:
    chunks, total = [], 0
    while total <= limit:
        chunk = read(min(1 << 20, limit + 1 - total))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    if total > limit:
        raise ReadError(too_large(shown, limit))
    return b"".join(chunks)


def too_large(shown: str, limit: int) -> str:
    """What E112 says of the input ``shown`` past ``limit`` bytes (read_file's own refusal)."""
    return f"cannot read {shown}: it is larger than {_mib(limit)}, the most matc reads"


#: The UTF-8 byte-order mark that Windows editors save at the start of a file.
UTF8_BOM = b"\xef\xbb\xbf"


def without_bom(data: bytes) -> bytes:
    """``data`` without a leading UTF-8 byte-order mark: it is not part of the
    text, so line 1 column 1 is the first character after it.  Every reader of
    a text format (source, JSON, VML, scenes, manifests) strips it here."""
    return data[len(UTF8_BOM):] if data.startswith(UTF8_BOM) else data


def split_bom(text: str) -> tuple[str, str]:
    """("\ufeff" or "", the rest): for a command that rewrites a file (fmt,
    lint --fix) and keeps its byte-order mark as it found it."""
    return ("\ufeff", text[1:]) if text.startswith("\ufeff") else ("", text)


def read_text(path, limit: int = MAX_TEXT_BYTES, *, keep_bom: bool = False
              ) -> tuple[Optional[str], list[Diagnostic]]:
    """A file (or "-", or a Source) as UTF-8 text, without a byte-order mark
    unless ``keep_bom`` (see split_bom); a failure is a diagnostic (E112),
    not an exception."""
    name = source_name(path)
    try:
        data = read_source(path, limit)
    except ReadError as e:
        return None, [diag("E112", str(e))]
    text, errors = decode_text(data, name)
    if keep_bom and text is not None and data.startswith(UTF8_BOM):
        text = "\ufeff" + text
    return text, errors


def decode_text(data: bytes, name: str) -> tuple[Optional[str], list[Diagnostic]]:
    """UTF-8 ``data`` as text, a leading byte-order mark dropped; E112 at the
    first byte that is not UTF-8."""
    data = without_bom(data)
    try:
        return data.decode("utf-8"), []
    except UnicodeDecodeError as e:
        from matc.diagnostics import Span
        line = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        return None, [diag("E112", f"{display_path(name)} is not UTF-8 text (byte 0x{data[e.start]:02x})",
                           Span(name, line, col, line, col + 1))]


def kind_by_extension(path: str) -> Optional[str]:
    """The kind of input (KINDS) ``path``'s extension says it is, or None where
    it says nothing (the content then decides: sniff)."""
    name = os.path.basename(path)
    if name in ("", "."):            # a trailing separator or '.': the name is Path's to find
        return KIND_OF_EXTENSION.get(Path(path).suffix.lower())
    i = name.rfind(".")             # Path.suffix's rule, without a Path made for each file
    return KIND_OF_EXTENSION.get(name[i:].lower()) if 0 < i < len(name) - 1 else None


def sniff(path: str, data: bytes) -> str:
    """The kind of input ``path`` holding ``data`` is: its extension's, else
    what its first bytes look like."""
    kind = kind_by_extension(path)
    if kind is not None:
        return kind
    data = without_bom(data)
    head = data.lstrip()[:64]
    if head.startswith(b"{"):
        return "json"
    if head.startswith(b"<"):
        return "vml"
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return "bytes"
    if data[:1] in (b"\x0a", b"\x44"):
        return "bytes"
    return "mat"


def read_limit(kind: Optional[str]) -> int:
    """The most bytes matc reads of an input of ``kind``: text or data (matc.limits)."""
    return MAX_TEXT_BYTES if kind in TEXT_KINDS else MAX_DATA_BYTES
