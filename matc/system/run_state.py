"""What one run remembers while it lasts, and nothing after: the texts it read
(matc.report draws carets under them, compiler reads suppression comments
from them) and the files it reads (matc.system.atomic never lets one be an
output).

A run is a command (matc.cli.main), a library call (matc.api, via
:func:`in_run`), a build, or a language-server request.  Its state lives in a
context variable set by :func:`run_scope`, so it ends with the run: library
callers and the language server, which live on, do not accumulate it, and
two runs (also in two threads) never see each other's files.  Outside any run
nothing is remembered.
"""
from __future__ import annotations

import functools
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Iterator, Optional


@dataclass
class RunState:
    """The state of one run."""
    #: path (or stdin's name) -> the text read from it
    sources: dict = field(default_factory=dict)
    #: path -> matc.report's newline counts per block of the text (built on demand)
    line_index: dict = field(default_factory=dict)
    #: (st_dev, st_ino) of every file the run reads
    inputs: set = field(default_factory=set)
    #: (name, text) of an imported file -> its parse (module, syntax
    #: diagnostics, the checks of its functions that the importer's scope
    #: does not change): a thousand files importing common.mat parse it once
    parsed_imports: dict = field(default_factory=dict)
    #: (importing directory, import name, search directories, allowed roots)
    #: -> where the import was found (matc.frontend.loader): the same for
    #: every file of one directory, so resolved once
    resolved_imports: dict = field(default_factory=dict)
    #: a directory an import may be read from -> its real path (or None)
    real_dirs: dict = field(default_factory=dict)
    #: real path of an imported file -> (its text or None, the diagnostics of
    #: reading it): read once (see forget_files for runs that last)
    import_texts: dict = field(default_factory=dict)
    #: (st_dev, st_ino) of each pipe read -> its bytes, or the ReadError
    #: reading it gave (matc.system.inputs.read_file: a pipe is read once)
    pipes: dict = field(default_factory=dict)


_CURRENT: ContextVar[Optional[RunState]] = ContextVar("matc_run_state", default=None)


def current() -> Optional[RunState]:
    """The state of the run in progress, or None outside any run."""
    return _CURRENT.get()


@contextmanager
def run_scope() -> Iterator[RunState]:
    """The run's state: a fresh one, or where a run is already in progress (a
    command calling the library, a build making its targets) that run's."""
    outer = _CURRENT.get()
    if outer is not None:
        yield outer
        return
    state = RunState()
    token = _CURRENT.set(state)
    try:
        yield state
    finally:
        _CURRENT.reset(token)


def forget_files() -> None:
    """Forget which files the run in progress found and read for its imports:
    a run that lasts (matc watch recompiling on every save) sees the files as
    they are now, not as they were when it began."""
    state = _CURRENT.get()
    if state is not None:
        state.resolved_imports.clear()
        state.real_dirs.clear()
        state.import_texts.clear()


def in_run(fn):
    """``fn`` (a library entry point) as a run of its own, unless one is in
    progress; a result with diagnostics (matc.diagnostics.Outcome) keeps the
    texts they point into as ``.sources``, for matc.report after the run."""
    @functools.wraps(fn)
    def run(*args, **kwargs):
        with run_scope() as state:
            result = fn(*args, **kwargs)
            if isinstance(getattr(result, "diagnostics", None), list):
                try:
                    object.__setattr__(result, "sources", MappingProxyType(dict(state.sources)))
                except (AttributeError, TypeError):     # a result with __slots__: it keeps none
                    pass
            return result
    return run
