"""The lint cache: an input's diagnostics, kept by content, in the user's
cache directory (never in the project: an unattended lint touches nothing
there but what it was asked to write).

An entry is keyed by a hash of everything the diagnostics depend on: the
input's bytes, its name (spans carry it), the current directory and the
kind, matc's version and code (size and time of each of its files, so an
edited checkout never reads a stale entry), $MATC_PATH and the
configuration's import paths.  The diagnostics are kept before suppressions
and select/ignore are applied, so changing those needs no new entry.

What a source imports is in the entry: every place each import (and each
import of those) was looked for, with the real path and a hash of the file
found there or "absent"; an entry is used only while each place still holds
the same.  A source where some ``import`` word is not followed by a string
is not cached (its imports cannot be known without parsing it).

Entries are JSON (never pickle: a cache directory is not trusted code),
each written to a temporary file in the cache directory and renamed into
place, so concurrent runs see a whole entry or none; any entry that cannot
be read, or holds anything but what matc writes, is a miss, and a cache that
cannot be written is no cache.  The folders are used only while they are
the user's alone (_entries), and nothing is opened through a symlink.
"""
from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
import re
import stat
from pathlib import Path
from typing import Optional

from matc.version import __version__
from matc.diagnostics import CODES, INPUT, READ, TROUBLE, Diagnostic, Note, Severity
from matc.ir.fragments import Span
from matc.limits import MAX_TEXT_BYTES

try:        # blake2b without hashlib: importing hashlib loads OpenSSL, a fifth of a warm run
    from _blake2 import blake2b
except ImportError:
    from hashlib import blake2b

_FORMAT = "lint-3"
# The grammar's import_decl ("import" STRING), comments allowed between; an
# over-match (a word "import" in a string) only adds a place to check.
_IMPORT_WORD = re.compile(rb"\bimport\b")
_IMPORT = re.compile(rb'\bimport\b(?:\s|#[^\n]*)*"((?:[^"\\\n]|\\["\\])*)"')


def cache_dir(root: Optional[str] = None) -> Optional[Path]:
    """$MATC_CACHE_DIR, else matc's folder in the user's cache directory
    (%LOCALAPPDATA%\\matc\\Cache on Windows, ~/Library/Caches/matc on macOS,
    $XDG_CACHE_HOME/matc or ~/.cache/matc elsewhere); None when there is no
    home to put it in.  A relative $XDG_CACHE_HOME or %LOCALAPPDATA% is
    ignored, as the XDG spec says (it would put the cache in whatever tree is
    being linted).  The key holds the file's name and the current directory,
    so projects share it safely; ``root`` is not used."""
    if os.environ.get("MATC_CACHE_DIR"):
        return Path(os.environ["MATC_CACHE_DIR"])
    try:
        if sys.platform == "win32":
            where = _absolute("LOCALAPPDATA") or Path.home() / "AppData" / "Local"
            where = where / "matc" / "Cache"
        elif sys.platform == "darwin":
            where = Path.home() / "Library" / "Caches" / "matc"
        else:
            where = (_absolute("XDG_CACHE_HOME") or Path.home() / ".cache") / "matc"
    except (RuntimeError, KeyError):        # no home directory
        return None
    return where if where.is_absolute() else None      # a relative $HOME: no cache either


def _absolute(name: str) -> Optional[Path]:
    value = os.environ.get(name, "")
    return Path(value) if value and os.path.isabs(value) else None


def enabled() -> bool:
    return not os.environ.get("MATC_NO_CACHE")


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """matc's version and the size and time of every file of its package."""
    top = Path(__file__).resolve().parent.parent      # the matc package
    h = blake2b(__version__.encode())
    for d, dirs, files in os.walk(top):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".lark", ".json", ".mat")):
                st = os.stat(os.path.join(d, name))
                h.update(f"{os.path.relpath(os.path.join(d, name), top)}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
    return h.hexdigest()


def entry_key(name: str, kind: Optional[str], data: bytes, import_path, approx_error: float = 0.0) -> str:
    h = blake2b()
    for part in (_FORMAT, code_fingerprint(), name, os.getcwd(), kind or "", os.environ.get("MATC_PATH", ""),
                 "\0".join(import_path), repr(approx_error)):
        h.update(part.encode("utf-8", "surrogateescape") + b"\0")
    h.update(blake2b(data).digest())
    return h.hexdigest()


def _import_names(data: bytes) -> Optional[list[str]]:
    """The names a source imports; None when an ``import`` word is not
    followed by a string."""
    names = _IMPORT.findall(data)
    if len(names) != len(_IMPORT_WORD.findall(data)):
        return None
    return [re.sub(r'\\(["\\])', r"\1", n.decode("utf-8", "surrogateescape")) for n in names]


def _read(path: str, roots: list[str]) -> tuple[Optional[str], bytes]:
    """What is at ``path`` (None: nothing) and, for a regular file that the
    loader may read, its bytes.  As the loader, nothing outside ``roots``
    (real paths), nothing but a regular file and nothing too large is opened:
    for those the state is what the loader decides by."""
    try:
        st = os.stat(path)
        real = os.path.realpath(path)
    except (OSError, ValueError):
        return None, b""
    if not any(_inside(real, r) for r in roots):
        return f"outside\0{real}", b""
    if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_TEXT_BYTES:
        return f"special\0{real}\0{st.st_mode}\0{st.st_size}", b""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_TEXT_BYTES + 1)
    except OSError:
        return f"unreadable\0{real}", b""
    return f"{real}\0{blake2b(data).hexdigest()}", data


def _inside(real: str, root: str) -> bool:
    try:
        return os.path.commonpath([real, root]) == root
    except ValueError:
        return False


def _roots(name: str, search: list[str]) -> list[str]:
    """Where the loader reads imports from: the top file's directory and the search path."""
    return [os.path.realpath(d) for d in [os.path.dirname(name) or ".", *search]]


def dependencies(name: str, data: bytes, search: list[str]) -> Optional[list]:
    """[roots, places]: where imports may be read from, and every [place,
    state] the imports of ``data`` (the file ``name``) and theirs were
    looked for in, in the loader's order (beside the importer, then
    ``search``: the import path, $MATC_PATH, the stdlib); None when they
    cannot be known."""
    roots = _roots(name, search)
    places: list[list] = []
    seen: set[str] = set()
    todo = [(os.path.dirname(name) or ".", data)]
    while todo:
        where, text = todo.pop()
        names = _import_names(text)
        if names is None:
            return None
        for n in names:
            for d in [where, *search]:
                p = os.path.join(d, n)
                state, content = _read(p, roots)
                places.append([p, state])
                if state is not None:
                    if p not in seen and content:
                        seen.add(p)
                        todo.append((os.path.dirname(p), content))
                    break
    return [roots, places]


# A diagnostic as JSON data and back: the cache's entries, and the language
# server's lint processes (matc.lsp.lint_worker), which send them as JSON too.

def span_data(s: Optional[Span]):
    """``s`` as JSON data (a list; None for no span)."""
    return None if s is None else [s.file, s.line, s.col, s.end_line, s.end_col]


def span_of_data(v) -> Optional[Span]:
    """The span span_data made ``v`` of."""
    return None if v is None else Span(*v)


def diagnostic_data(d: Diagnostic) -> dict:
    """``d`` as JSON data (its replacement, if any, left out)."""
    return {"c": d.code, "m": d.message, "s": span_data(d.span), "n": [[n.message, span_data(n.span)] for n in d.notes],
            "v": None if d.severity is None else int(d.severity), "x": d.exit_override}


def diagnostic_of_data(v: dict) -> Diagnostic:
    """The diagnostic diagnostic_data made ``v`` of (``v`` checked first: _is_diagnostic)."""
    return Diagnostic(v["c"], v["m"], span_of_data(v["s"]), tuple(Note(m, span_of_data(s)) for m, s in v["n"]),
                      None if v["v"] is None else Severity(v["v"]), v["x"])


# --------------------------------------------------------------------------- what an entry may hold
# An entry is read back as data from a file anyone with access to the
# directory could have changed: every field is checked before it is used,
# and anything off makes the entry a miss.

def _is_int(v) -> bool:
    return type(v) is int and v >= 0            # not bool, not float


def _is_str(v) -> bool:
    return type(v) is str


def _is_span(v) -> bool:
    return v is None or (type(v) is list and len(v) == 5 and _is_str(v[0]) and all(map(_is_int, v[1:])))


def _is_diagnostic(v) -> bool:
    return (type(v) is dict and v.keys() == {"c", "m", "s", "n", "v", "x"}
            and _is_str(v["c"]) and v["c"] in CODES and _is_str(v["m"]) and _is_span(v["s"])
            and type(v["n"]) is list
            and all(type(n) is list and len(n) == 2 and _is_str(n[0]) and _is_span(n[1]) for n in v["n"])
            and (v["v"] is None or (type(v["v"]) is int and v["v"] in _SEVERITIES))
            and (v["x"] is None or (_is_str(v["x"]) and v["x"] in _EXIT_CLASSES)))


def _is_entry(v) -> bool:
    if type(v) is not dict or v.keys() != {"deps", "diags"} or type(v["diags"]) is not list:
        return False
    deps = v["deps"]
    return (type(deps) is list and len(deps) == 2 and type(deps[0]) is list and all(map(_is_str, deps[0]))
            and type(deps[1]) is list
            and all(type(p) is list and len(p) == 2 and _is_str(p[0]) and (p[1] is None or _is_str(p[1]))
                    for p in deps[1])
            and all(map(_is_diagnostic, v["diags"])))


_SEVERITIES = frozenset(int(s) for s in Severity)
_EXIT_CLASSES = frozenset((INPUT, TROUBLE, READ))


# --------------------------------------------------------------------------- the directory


def _private(st: os.stat_result) -> bool:
    """Whether a directory is this user's and no one else may write to it
    (where there are owners and modes).  Only such a directory's entries
    are read or written: another user's could say anything."""
    if not stat.S_ISDIR(st.st_mode):
        return False
    if not hasattr(os, "geteuid"):
        return True
    return st.st_uid == os.geteuid() and not st.st_mode & 0o022


def _entries(directory: Optional[Path]) -> Optional[Path]:
    """The folder of entries in ``directory`` when both are private and the
    folder is no symlink; None: no cache.  (``directory`` itself may be
    reached through one: the user may keep the cache elsewhere.)"""
    if directory is None:
        return None
    where = directory / _FORMAT
    try:
        if _private(os.stat(directory)) and _private(os.lstat(where)):
            return where
    except (OSError, ValueError):
        pass
    return None


def load(directory: Optional[Path], key: str) -> Optional[list[Diagnostic]]:
    """The entry's diagnostics, None when there is none, it cannot be read,
    it is not what matc writes or an import it depends on has changed."""
    where = _entries(directory)
    if where is None:
        return None
    try:
        fd = os.open(where / f"{key}.json", os.O_RDONLY | _NOFOLLOW | getattr(os, "O_BINARY", 0))
    except (OSError, ValueError):
        return None
    try:
        with open(fd, "rb") as f:
            st = os.fstat(f.fileno())
            if not stat.S_ISREG(st.st_mode) or st.st_size > _MAX_ENTRY_BYTES:
                return None
            entry = json.loads(f.read(_MAX_ENTRY_BYTES + 1).decode("utf-8", "surrogateescape"))
    except (OSError, ValueError, RecursionError):
        return None
    if not _is_entry(entry):
        return None
    roots, places = entry["deps"]
    if any(_read(p, roots)[0] != state for p, state in places):
        return None
    return [diagnostic_of_data(v) for v in entry["diags"]]


#: A larger entry is a miss (its file is linted again): reading one never takes unbounded memory.
_MAX_ENTRY_BYTES = 4 * MAX_TEXT_BYTES
#: Where there is no O_NOFOLLOW (Windows), what is at an entry's name is only ever renamed over, never opened for writing.
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def store(directory: Optional[Path], key: str, name: str, data: bytes, import_path, diags: list[Diagnostic]) -> None:
    """Keep ``diags`` of the file ``name`` holding ``data``, with what it imports."""
    if directory is None:
        return
    deps: Optional[list] = [[], []]
    if _IMPORT_WORD.search(data):
        from matc.frontend.loader import stdlib_dirs   # a miss: the loader is imported already
        deps = dependencies(name, data, [str(d) for d in stdlib_dirs(import_path)])
    if deps is None:
        return
    import tempfile
    try:
        where = _entries(directory) or _make(directory)
        if where is None:
            return
        # mkstemp creates with O_EXCL (and O_NOFOLLOW where there is one), mode 0600; the rename
        # replaces whatever is at the entry's name, a symlink too, and never writes through it.
        fd, tmp = tempfile.mkstemp(dir=where, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8", errors="surrogateescape") as f:
                json.dump({"deps": deps, "diags": [diagnostic_data(d) for d in diags]}, f)
            os.replace(tmp, where / f"{key}.json")
        except BaseException:
            os.unlink(tmp)
            raise
    except (OSError, ValueError):
        pass            # a cache that cannot be written is no cache; the run goes on


def _make(directory: Path) -> Optional[Path]:
    """Make the cache directory and its folder of entries (0700), and tag it;
    the folder, or None where what is there is not private (see _entries)."""
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    if not _private(os.stat(directory)):
        return None
    # As other tools' caches: backup tools and git leave it alone.
    for tag, text in (("CACHEDIR.TAG", "Signature: 8a477f597d28d172789f06886806bc55\n# matc lint cache\n"),
                      (".gitignore", "*\n")):
        _create(directory / tag, text.encode("ascii"))
    with contextlib.suppress(FileExistsError):
        (directory / _FORMAT).mkdir(mode=0o700)
    return _entries(directory)


def _create(path: Path, data: bytes) -> None:
    """Write a new file ``path``; nothing when anything is there already, a
    symlink (dangling too) included: O_EXCL never follows one."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | getattr(os, "O_BINARY", 0), 0o644)
    except FileExistsError:
        return
    with open(fd, "wb") as f:
        f.write(data)
