"""The lint cache: an input's diagnostics, kept by content, in ``.matc_cache``.

An entry is keyed by a hash of everything the diagnostics depend on: the
input's bytes, its name (spans carry it) and kind, matc's version and code
(size and time of each of its files, so an edited checkout never reads a
stale entry), $MATC_PATH and the configuration's import paths.  The
diagnostics are kept before suppressions and select/ignore are applied, so
changing those needs no new entry.  A source that imports another is never
cached: its findings depend on files the key does not hold.

Entries are JSON (never pickle: a cache directory is not trusted code),
each written to a temporary file in the cache directory and renamed into
place, so concurrent runs see a whole entry or none; any entry that cannot
be read is a miss, and a cache that cannot be written is no cache.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Optional

from matc import __version__
from matc.diagnostics import Diagnostic, Note, Severity
from matc.ir.fragments import Span

CACHE_DIR_NAME = ".matc_cache"
_FORMAT = "lint-1"


def cache_dir(root: str) -> Path:
    """$MATC_CACHE_DIR, else ``.matc_cache`` in ``root`` (the config file's
    directory, or the current one)."""
    return Path(os.environ.get("MATC_CACHE_DIR") or os.path.join(root, CACHE_DIR_NAME))


def enabled() -> bool:
    return not os.environ.get("MATC_NO_CACHE")


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """matc's version and the size and time of every file of its package."""
    top = Path(__file__).resolve().parent
    h = hashlib.sha256(__version__.encode())
    for d, dirs, files in os.walk(top):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".lark", ".json", ".mat")):
                st = os.stat(os.path.join(d, name))
                h.update(f"{os.path.relpath(os.path.join(d, name), top)}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
    return h.hexdigest()


def cacheable(data: bytes) -> bool:
    return b"import" not in data


def entry_key(name: str, kind: Optional[str], data: bytes, import_path) -> str:
    h = hashlib.sha256()
    for part in (_FORMAT, code_fingerprint(), name, kind or "", os.environ.get("MATC_PATH", ""),
                 "\0".join(import_path)):
        h.update(part.encode("utf-8", "surrogateescape") + b"\0")
    h.update(hashlib.sha256(data).digest())
    return h.hexdigest()


def _span(s: Optional[Span]):
    return None if s is None else [s.file, s.line, s.col, s.end_line, s.end_col]


def _unspan(v) -> Optional[Span]:
    return None if v is None else Span(*v)


def _encode(d: Diagnostic) -> dict:
    return {"c": d.code, "m": d.message, "s": _span(d.span), "n": [[n.message, _span(n.span)] for n in d.notes],
            "v": None if d.severity is None else int(d.severity), "x": d.exit_override}


def _decode(v: dict) -> Diagnostic:
    return Diagnostic(v["c"], v["m"], _unspan(v["s"]), tuple(Note(m, _unspan(s)) for m, s in v["n"]),
                      None if v["v"] is None else Severity(v["v"]), v["x"])


def load(directory: Path, key: str) -> Optional[list[Diagnostic]]:
    try:
        with open(directory / _FORMAT / f"{key}.json", encoding="utf-8", errors="surrogateescape") as f:
            return [_decode(v) for v in json.load(f)]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def store(directory: Path, key: str, diags: list[Diagnostic]) -> None:
    where = directory / _FORMAT
    try:
        if not where.is_dir():
            _make(directory)
        fd, tmp = tempfile.mkstemp(dir=where, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8", errors="surrogateescape") as f:
                json.dump([_encode(d) for d in diags], f)
            os.replace(tmp, where / f"{key}.json")
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass            # a cache that cannot be written is no cache; the run goes on


def _make(directory: Path) -> None:
    (directory / _FORMAT).mkdir(parents=True, exist_ok=True)
    # As other tools' caches: backup tools and git leave it alone.
    for name, text in (("CACHEDIR.TAG", "Signature: 8a477f597d28d172789f06886806bc55\n# matc lint cache\n"),
                       (".gitignore", "*\n")):
        p = directory / name
        if not p.exists():
            p.write_text(text, encoding="ascii")
