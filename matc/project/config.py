"""Lint configuration: ``[tool.matc]`` in ``pyproject.toml`` or a ``matc.toml``.

Each file's configuration is the closest one found walking up from its
directory (as ruff does): in each directory ``matc.toml`` first, then a
``pyproject.toml`` that has a ``[tool.matc]`` table (a ``matc.toml`` holds
the same keys at its top level).  Flags beat the file: ``--config PATH``
uses one file for every input, ``--isolated`` none, ``--select`` replaces
``select``, ``--ignore`` and ``--exclude`` add to ``ignore`` and
``extend-exclude``, ``--fail-on`` replaces ``fail-on``.

Only warnings and notes can be selected or ignored: an error means the
material does not compile, and a linter that hid it would say otherwise.
A code is reported when the longest selector matching it (a code or a
prefix of one: ``W``, ``W4``, ``W402``; ``ALL``) comes from ``select``; on a
tie ``ignore`` wins, and ``per-file-ignores`` always does.
"""
from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass, field, replace
from typing import Optional

from matc.diagnostics import CODES, MatcError, Severity, diag
from matc.frontend.approximate import DEFAULT_APPROX_ERROR, parse_approx_error
from matc.ir.fragments import Span
from matc.limits import MAX_TEXT_BYTES
from matc.system.inputs import ReadError, read_file, without_bom
from matc.project.toml_places import line_col as _line_col, place as _place, toml_reader as _toml

CONFIG_NAMES = ("matc.toml", "pyproject.toml")
FAIL_ON = {"error": Severity.ERROR, "warning": Severity.WARNING, "note": Severity.NOTE, "never": None}
#: Directories a walk never enters unless ``exclude`` says otherwise (hidden ones are skipped anyway).
DEFAULT_EXCLUDE = (".git", ".hg", ".svn", ".venv", "venv", "node_modules", "__pycache__",
                   "build", "dist", "site-packages")
_KEYS = ("select", "ignore", "per-file-ignores", "fail-on", "exclude", "extend-exclude", "import-path",
         "approx-error")
#: Tables of the same file that other commands read (matc-build(1)'s manifest).
_OTHER_COMMANDS = ("build",)


@dataclass(frozen=True)
class Settings:
    """What one file is linted with.  ``root``: the directory that relative
    globs and import paths are taken from (the config file's)."""
    source: Optional[str] = None            # the config file; None: the defaults
    root: str = "."
    select: tuple[str, ...] = ("ALL",)
    ignore: tuple[str, ...] = ()
    per_file_ignores: tuple[tuple[str, tuple[str, ...]], ...] = ()
    fail_on: str = "error"
    exclude: tuple[str, ...] = DEFAULT_EXCLUDE
    extend_exclude: tuple[str, ...] = ()
    import_path: tuple[str, ...] = ()       # absolute directories
    approx_error: float = DEFAULT_APPROX_ERROR     # target error of built-ins lowered to ramps

    def reports(self, code: str, path: str) -> bool:
        """Whether a diagnostic ``code`` found in ``path`` is shown."""
        if code[0] not in "WN":
            return True
        if any(_matches(code, codes) for glob, codes in self.per_file_ignores if _glob(self._rel(path), glob)):
            return False
        best_select = max((len(s) for s in self.select if _matches(code, (s,))), default=-1)
        best_ignore = max((len(s) for s in self.ignore if _matches(code, (s,))), default=-1)
        return best_select > best_ignore

    def excluded(self, path: str) -> bool:
        """Whether a walk skips the file or directory ``path``: a pattern
        without "/" matches its name, one with "/" its path from the root.
        (A walk asks of each directory before entering it, so a name pattern
        excludes everything below a directory of that name.)"""
        by_name, by_path = self._exclude_patterns
        return bool((by_name and by_name.match(os.path.basename(path)))
                    or (by_path and by_path.match(self._rel(path))))

    @functools.cached_property
    def _exclude_patterns(self) -> tuple[Optional[re.Pattern], Optional[re.Pattern]]:
        """The excludes as two regular expressions, made once: a walk asks
        of every file."""
        import fnmatch
        pats = [p.rstrip("/") for p in self.exclude + self.extend_exclude if p.rstrip("/")]
        names = [fnmatch.translate(p) for p in pats if "/" not in p]
        paths = [fnmatch.translate(q) for p in pats if "/" in p
                 for q in ([p, p[3:]] if p.startswith("**/") else [p])]
        return (re.compile("|".join(names)) if names else None, re.compile("|".join(paths)) if paths else None)

    @property
    def fail_level(self) -> Optional[Severity]:
        return FAIL_ON[self.fail_on]

    def _rel(self, path: str) -> str:
        if path in ("-", "<stdin>"):
            return path
        return os.path.relpath(os.path.abspath(path), self.root).replace(os.sep, "/")


@dataclass(frozen=True)
class Overrides:
    """The command line's part: flags beat the file (see the module's doc)."""
    config: Optional[str] = None            # --config PATH
    isolated: bool = False
    select: Optional[tuple[str, ...]] = None
    ignore: tuple[str, ...] = ()
    fail_on: Optional[str] = None
    exclude: tuple[str, ...] = ()
    approx_error: Optional[float] = None

    def apply(self, s: Settings) -> Settings:
        return replace(s, select=self.select if self.select is not None else s.select,
                       ignore=s.ignore + self.ignore, fail_on=self.fail_on or s.fail_on,
                       extend_exclude=s.extend_exclude + self.exclude,
                       approx_error=self.approx_error if self.approx_error is not None else s.approx_error)


def _matches(code: str, selectors) -> bool:
    return any(s == "ALL" or code.startswith(s) for s in selectors)


def _glob(rel: str, pattern: str) -> bool:
    """fnmatch where ``*`` also crosses "/"; a pattern without "/" matches the
    file name, and a leading ``**/`` may match nothing."""
    import fnmatch
    if "/" not in pattern:
        return fnmatch.fnmatchcase(rel.rsplit("/", 1)[-1], pattern)
    return fnmatch.fnmatchcase(rel, pattern) or (pattern.startswith("**/") and fnmatch.fnmatchcase(rel, pattern[3:]))


def selector_problem(s: str) -> Optional[str]:
    """Why ``s`` is not a selector (None when it is one)."""
    if s == "ALL":
        return None
    if s[:1] == "E":
        return f"'{s}' names errors, which cannot be selected or ignored (the material would still not compile)"
    if not re.fullmatch(r"[WN]\d{0,3}", s) or not any(c.startswith(s) for c in CODES):
        return f"'{s}' is not a warning or note code, or a prefix of one (W, W4, W402, N704, ALL)"
    return None


class Configs:
    """The one resolution of configuration: the settings each input is
    read with, for lint, lint --fix/--diff, compile, bake, build and the
    language server alike.  An input's settings are those of the closest
    configuration file above the FILE (never the current directory's, unless
    the input is standard input or a Source without a file's name there),
    with the command line's ``overrides`` on top; found once per directory."""

    def __init__(self, overrides: Overrides = Overrides()):
        self.overrides = overrides
        self._by_dir: dict[str, Settings] = {}
        self._fixed: Optional[Settings] = None
        if overrides.isolated:
            self._fixed = overrides.apply(Settings(root=os.getcwd()))
        elif overrides.config is not None:
            self._fixed = overrides.apply(load_config(overrides.config))

    def for_path(self, path) -> Settings:
        """The settings for the input ``path``: a path, "-" or a Source (by
        its name; "-", "<stdin>": the current directory's)."""
        if self._fixed is not None:
            return self._fixed
        name = getattr(path, "name", None) if not isinstance(path, (str, os.PathLike)) else os.fspath(path)
        if not isinstance(name, str) or name in ("-", "<stdin>"):
            return self.for_dir(os.getcwd())
        return self.for_dir(os.path.dirname(os.path.abspath(name)))

    def for_dir(self, d: str) -> Settings:
        """The settings of the files in the directory ``d`` (absolute): walks
        up, iteratively (a tree thousands of directories deep is fine), and
        remembers the answer for every directory on the way."""
        if self._fixed is not None:
            return self._fixed
        passed: list[str] = []
        got = self._by_dir.get(d)
        while got is None:
            found = _config_in(d)
            if found is not None:
                got = self.overrides.apply(load_config(found))
                break
            passed.append(d)
            parent = os.path.dirname(d)
            if parent == d:
                got = self.overrides.apply(Settings(root=os.getcwd()))
                break
            d = parent
            got = self._by_dir.get(d)
        self._by_dir[d] = got
        for p in passed:
            self._by_dir[p] = got
        return got


def settings_for(path, overrides: Overrides = Overrides()) -> Settings:
    """The effective settings of one input (Configs.for_path, uncached): the
    file's own configuration, then the command line's ``overrides``."""
    return Configs(overrides).for_path(path)


def import_path_for(path) -> tuple:
    """The import-path of the configuration closest to ``path`` (what an
    editor following an import of that file searches), () when that
    configuration is broken: lint reports it (E902)."""
    try:
        return tuple(settings_for(path).import_path)
    except MatcError:
        return ()


def _config_in(d: str) -> Optional[str]:
    """The configuration file of the directory ``d``: its matc.toml, else its
    pyproject.toml when that has a [tool.matc] table, however TOML spells it
    ([tool.matc], [tool."matc"], tool.matc.key = ..., matc = {...} under [tool])."""
    for name in CONFIG_NAMES:
        p = os.path.join(d, name)
        if not os.path.isfile(p):
            continue
        if name == "matc.toml":
            return p
        try:
            data = without_bom(read_file(p, MAX_TEXT_BYTES))
        except ReadError:
            continue
        if _table(_parse(p, data), p) is not None:
            return p
    return None


def _bad(path: str, message: str, line: int = 1, col: int = 1) -> MatcError:
    return MatcError([diag("E902", message, Span(path, line, col, line, col + 1))])


def _parse(path: str, data: bytes) -> dict:
    toml = _toml()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _bad(path, f"a configuration file must be UTF-8: {e.reason}") from None
    try:
        return toml.loads(text)
    except toml.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        message = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(e))
        lines = data.count(b"\n") + 1
        line, col = (int(m.group(1)), int(m.group(2))) if m else (lines, 1)
        raise _bad(path, f"not valid TOML: {message}", line, col) from None
    except ValueError:      # an integer of more digits than Python converts (4300)
        long = re.search(r"[0-9_]{4000,}", text)
        line, col = _line_col(text, long.start()) if long else (1, 1)
        raise _bad(path, "not valid TOML here: a number too long to read", line, col) from None


def _table(doc: dict, path: str):
    """The settings table: [tool.matc] of a pyproject.toml (None when it has
    none); the whole file of any other (matc.toml, or whatever --config
    names), as ruff reads its own."""
    if os.path.basename(path) != "pyproject.toml":
        return doc
    tool = doc.get("tool")
    return tool.get("matc") if isinstance(tool, dict) else None


def load_config(path: str) -> Settings:
    """The settings a config file gives (E902, with the place, when it is
    unreadable or wrong: exit status 2)."""
    table, text, prefix = _read_table(path)
    root = os.path.dirname(os.path.abspath(path))
    return Settings(source=path, root=root, **_TableReader(path, text, prefix, table).settings(root))


def _read_table(path: str) -> tuple[dict, str, tuple]:
    """(matc's table of the file, the file's text, the key path of that table)."""
    # The one bounded reader every input goes through: a --config of /dev/zero or a FIFO is refused, not read
    # until memory runs out or waited on for ever.
    try:
        data = without_bom(read_file(path, MAX_TEXT_BYTES))     # Windows editors save one
    except ReadError as e:
        raise MatcError([diag("E902", f"configuration: {e}")]) from None
    table = _table(_parse(path, data), path)
    text = data.decode("utf-8")
    prefix = ("tool", "matc") if os.path.basename(path) == "pyproject.toml" else ()
    if table is None:
        raise _bad(path, "this pyproject.toml has no [tool.matc] table")
    if not isinstance(table, dict):
        got = _place(text, prefix)
        raise _bad(path, "'tool.matc' must be a table of settings", *(_line_col(text, got[1]) if got else (1, 1)))
    return table, text, prefix


class _TableReader:
    """The values of matc's table checked one by one, each mistake an E902
    at the place of the value (or key) it is about."""

    def __init__(self, path: str, text: str, prefix: tuple, table: dict):
        self.path = path
        self.text = text
        self.prefix = prefix
        self.table = table

    def bad(self, keys, message: str, at_value: bool = True) -> MatcError:
        """E902 at the value of ``keys`` (a key, or a key path below the
        table), or at the key itself."""
        got = _place(self.text, self.prefix + ((keys,) if isinstance(keys, str) else tuple(keys)))
        return _bad(self.path, message, *(_line_col(self.text, got[at_value]) if got else (1, 1)))

    def strings(self, key: str) -> tuple[str, ...]:
        return _strings(self.table[key], f"'{key}'", lambda m: self.bad(key, m))

    def selectors(self, where, v) -> tuple[str, ...]:
        for s in v:
            problem = selector_problem(s)
            if problem:
                name = where if isinstance(where, str) else where[-1]
                raise self.bad(where, f"in '{name}': {problem}")
        return tuple(v)

    def settings(self, root: str) -> dict:
        """Settings' fields, as keyword arguments; ``root``: the directory paths are relative to."""
        got: dict = {}
        for key in self.table:
            if key not in _KEYS and key not in _OTHER_COMMANDS:
                raise self.bad(key, f"unknown key '{key}' (known: {', '.join(_KEYS + _OTHER_COMMANDS)})", at_value=False)
        if "select" in self.table:
            got["select"] = self.selectors("select", self.strings("select"))
        if "ignore" in self.table:
            got["ignore"] = self.selectors("ignore", self.strings("ignore"))
        if "fail-on" in self.table:
            v = self.table["fail-on"]
            if not isinstance(v, str) or v not in FAIL_ON:
                raise self.bad("fail-on", f"'fail-on' must be one of {', '.join(FAIL_ON)}, not {_kind(v)}")
            got["fail_on"] = v
        for key in ("exclude", "extend-exclude"):
            if key in self.table:
                got[key.replace("-", "_")] = self.strings(key)
        if "import-path" in self.table:
            dirs = self.strings("import-path")
            if any("\0" in d for d in dirs):     # no directory's name holds one (fuzz config #6343, seed 1)
                raise self.bad("import-path", "'import-path' holds a NUL character; no directory is named so")
            got["import_path"] = tuple(os.path.normpath(os.path.join(root, p)) for p in dirs)
        if "approx-error" in self.table:
            try:
                got["approx_error"] = parse_approx_error(self.table["approx-error"])
            except ValueError as e:
                raise self.bad("approx-error", f"'approx-error': {e}") from None
        if "per-file-ignores" in self.table:
            pfi = self.table["per-file-ignores"]
            if not isinstance(pfi, dict):
                raise self.bad("per-file-ignores", f"'per-file-ignores' must be a table of glob = [codes], not {_kind(pfi)}")
            entries = []
            for glob, codes in pfi.items():
                where = ("per-file-ignores", glob)
                codes = _strings(codes, f"per-file-ignores '{glob}'", lambda m, w=where: self.bad(w, m))
                entries.append((glob, self.selectors(where, codes)))
            got["per_file_ignores"] = tuple(entries)
        return got


def _strings(v, name: str, bad) -> tuple[str, ...]:
    if not isinstance(v, list):
        raise bad(f"{name} must be a list of strings, not {_kind(v)}")
    odd = next((x for x in v if not isinstance(x, str)), None)
    if odd is not None:
        raise bad(f"{name} must be a list of strings, not one holding {_kind(odd)}")
    return tuple(v)


def _kind(v) -> str:
    """A TOML value as a message names it."""
    if isinstance(v, str):
        return repr(v) if len(v) <= 40 else "a long string"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return "a date or time"


@dataclass(frozen=True)
class Filtered:
    """One input's diagnostics after its settings: what is shown, and
    whether any reaches its ``fail-on``."""
    diagnostics: list = field(default_factory=list)
    failing: bool = False


def apply_settings(diags, path: str, settings: Settings) -> Filtered:
    # the verdict is the code's (and the path's): once a code, not once a finding
    # (~1 ms of the language server's lint of 280 findings after each edit)
    verdict: dict[str, bool] = {}
    for code in {d.code for d in diags}:
        verdict[code] = settings.reports(code, path)
    shown = [d for d in diags if verdict[d.code]]
    level = settings.fail_level
    return Filtered(shown, level is not None and any(d.level >= level for d in shown))
