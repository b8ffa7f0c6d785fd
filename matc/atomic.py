"""Outputs appear whole or not at all: write a temporary file beside the
target, then rename it over the target.  A failed or interrupted write leaves
any earlier output untouched."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str, suffix: str = ""):
    """Yields a temporary path in the target's directory; on success it is renamed
    to ``path``, on any exception (KeyboardInterrupt included) it is removed."""
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or target.suffix, dir=directory)
    os.close(fd)
    # mkstemp makes the file 0600; an output should get the mode any new file gets.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_atomic(path: str, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
