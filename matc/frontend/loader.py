"""Files and imports: source text -> modules -> materials.

``import "x.mat"`` looks beside the importing file first, then in the
directories of $MATC_PATH, then in the stdlib (``matc/data/stdlib_materials/``).  An
imported file contributes its functions (and, transitively, those it
imports); its materials are not compiled into the importer's output.  Each
file is read once, so import cycles are harmless.

Only regular ``.mat`` files are imported, and only from inside the project
tree (the directory of the file named on the command line, or the current
directory for standard input), a $MATC_PATH directory or the stdlib: the
real path, symlinks followed, must lie inside one of them.  Anything else is
refused (E103) before it is opened, so an import cannot read
/proc/self/environ or /etc/shadow into a diagnostic.
"""
from __future__ import annotations

import contextlib
import contextvars
import functools
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Optional, Sequence

from matc.diagnostics import Diagnostic, Note, dedupe, diag
from matc.display import display, display_path, unsafe
from matc.system.inputs import ReadError, decode_text, read_file, real_dir, real_file, real_path
from matc.system.run_state import current as current_run
from matc.limits import MAX_IMPORT_NAME_CHARS, MAX_TEXT_BYTES
from matc.report import remember_source
from matc.frontend import ast as A
from matc.frontend.builtins import BUILTINS
from matc.frontend.approximate import DEFAULT_APPROX_ERROR
from matc.frontend.lower import MaterialLowering, ModuleScope
from matc.frontend import incremental


def import_path_dirs() -> list[Path]:
    """The directories of $MATC_PATH, in order."""
    return [Path(p) for p in os.environ.get("MATC_PATH", "").split(os.pathsep) if p]


@functools.lru_cache(maxsize=1)
def bundled_stdlib() -> Optional[Path]:
    """The stdlib's folder, package data (real files: in a checkout, an sdist,
    a wheel and on Windows alike).  Looked up once: where this module lies
    does not change while it runs, and resolving it for every file linted
    was 2% of `matc lint` over 1,000 small files."""
    d = Path(__file__).resolve().parent.parent / "data" / "stdlib_materials"
    return d if d.is_dir() else None


def stdlib_dirs(extra: Sequence[str] = ()) -> list[Path]:
    """Where an import is looked for after the importing file's directory:
    ``extra`` (a configuration's import-path), $MATC_PATH, the stdlib."""
    return list(_search_dirs(tuple(extra), os.environ.get("MATC_PATH", "")))


@functools.lru_cache(maxsize=64)
def _search_dirs(extra: tuple, matc_path: str) -> tuple:
    """stdlib_dirs of ``extra`` and $MATC_PATH's value, the same Path objects
    for each file linted (their text, which the run's caches are keyed by,
    made once)."""
    std = bundled_stdlib()
    return tuple([Path(e) for e in extra] + [Path(p) for p in matc_path.split(os.pathsep) if p]
                 + ([std] if std else []))


@dataclass
class Loaded:
    """One source file, parsed and lowered."""
    module: Optional[A.Module]
    materials: list = field(default_factory=list)   # ir.Material, this file's own
    diagnostics: list = field(default_factory=list)
    imports: tuple = ()             # real paths of every file read for its imports, sorted


class _Imports:
    """The import graph read from one top-level file: which files each file
    imports (by real path) and where an import may be read from."""

    def __init__(self, top: str, extra: Sequence[str] = ()):
        # (the directory's text, not a Path: real_dir resolves either alike)
        base = os.getcwd() if top in ("<stdin>", "-") else (os.path.dirname(top) or ".")
        self.search = stdlib_dirs(extra)
        self.roots = [r for r in (real_dir(d) for d in [base] + self.search) if r is not None]
        #: what an import's resolution depends on beyond its directory and name
        self.key = (tuple(map(str, self.search)), tuple(self.roots))
        self.edges: dict[str, list[str]] = {}
        self.visited: set[str] = set()

    def allowed(self, real: str) -> bool:
        return any(_inside(real, root) for root in self.roots)

    def closure(self, key: str) -> set[str]:
        """``key`` and every file it imports, directly or not."""
        seen, todo = set(), [key]
        while todo:
            k = todo.pop()
            if k not in seen:
                seen.add(k)
                todo += self.edges.get(k, [])
        return seen


def _inside(real: str, root: str) -> bool:
    try:
        return os.path.commonpath([real, root]) == root
    except ValueError:              # different drives
        return False


def load_source(text: str, path: str, import_path: Sequence[str] = (),
                approx_error: Optional[float] = None, range_context=None) -> Loaded:
    """Parse and lower one file (and read what it imports; ``import_path``:
    directories searched before $MATC_PATH, and allowed as it is;
    ``approx_error``: the target error of built-ins lowered to ramps (None:
    DEFAULT_APPROX_ERROR, resolved here for every caller that has no
    configuration; a configured run passes its Settings' value), over
    the ranges proven in ``range_context``, a BakeContext or None: the default)."""
    module, syntax = incremental.parse_source(text, path)
    if module is None:
        return Loaded(None, [], list(syntax))
    return load_module(module, path, import_path, approx_error, range_context, syntax, text)


def load_module(module, path: str, import_path: Sequence[str] = (), approx_error: Optional[float] = None,
                range_context=None, syntax: Sequence[Diagnostic] = (), text: Optional[str] = None) -> Loaded:
    """:func:`load_source` of a file already parsed (``module``, with its
    syntax diagnostics ``syntax``; ``text``, where given, lets an editor's
    incremental session keep each material's lowering by its text)."""
    if approx_error is None:
        approx_error = DEFAULT_APPROX_ERROR
    diags: list[Diagnostic] = list(syntax)
    scope = ModuleScope()
    graph = _Imports(path, import_path)
    top = real_file(path) if path not in ("<stdin>", "-") else None
    top = top or path
    graph.visited.add(top)
    imports = _collect_imports(module, path, top, scope, diags, graph)
    _define_fns(module, scope, diags, origin="")
    keys = incremental.material_keys(text, module, sorted(graph.visited - {top}), approx_error) \
        if range_context is None and text is not None else None
    materials = []
    seen: dict[str, A.MaterialDecl] = {}
    for item in module.items:
        if not isinstance(item, A.MaterialDecl):
            continue
        if item.name in seen:
            diags.append(diag("E105", f"material '{item.name}' is defined twice", item.name_span,
                              [Note("first defined here", seen[item.name].name_span)]))
            continue
        seen[item.name] = item
        m = incremental.lower_material(item, path, keys and keys(item), diags, scope,
                                       lambda: MaterialLowering(item, scope, diags, approx_error, range_context).run())
        if m is not None:
            materials.append(m)
    # An import is used when a function used here comes from it or from
    # anything it imports: removing it would break this file.
    for item, key in imports:
        if key != top and not graph.closure(key) & scope.used_imports:
            diags.append(diag("W408", f"nothing from \"{display(item.path)}\" is used", item.span))
    return Loaded(module, materials, dedupe(diags), tuple(sorted(graph.visited - {top})))


def _collect_imports(module, path, key, scope, diags, graph: _Imports) -> list:
    """Read what ``module`` (the file ``path``, real path ``key``) imports,
    depth first, defining their functions in ``scope``; returns (import,
    real path) for each import that was found."""
    found = []
    edges = graph.edges.setdefault(key, [])
    for item in module.items:
        if not isinstance(item, A.ImportDecl):
            continue
        target, sub_key, problem = _found_import(item.path, path, graph)
        if target is None:
            diags.append(diag("E103", problem, item.span))
            continue
        found.append((item, sub_key))
        edges.append(sub_key)
        if sub_key in graph.visited:
            continue
        graph.visited.add(sub_key)
        # The checked real path is what is read, not the name a symlink could
        # be swapped under meanwhile.
        text, errs = _import_text(sub_key, str(target))
        diags += [d if d.span else diag(d.code, d.message, item.span) for d in errs]
        if text is None:
            continue
        remember_source(str(target), text)
        sub, syntax, fns = _parse_import(text, str(target))
        diags += syntax
        if sub is None:
            continue
        _collect_imports(sub, str(target), sub_key, scope, diags, graph)
        _define_imported(fns, scope, diags, origin=sub_key)
    return found


def _parse_import(text: str, name: str):
    """(module, syntax diagnostics, _fn_checks) of an imported text (parsed
    by the editor's kept chunks where an incremental session is active), once
    per run for each text (the parse is only read, never changed, by what
    lowers it)."""
    state = current_run()
    got = state.parsed_imports.get((name, text)) if state is not None else None
    if got is None:
        module, syntax = incremental.parse_source(text, name)
        got = module, syntax, _fn_checks(module) if module is not None else []
        if state is not None:
            state.parsed_imports[name, text] = got
    return got


#: Texts that stand for files not saved yet, by real path (see unsaved_texts):
#: the block's own, in its context (its thread, its task), so two threads' or
#: two tasks' blocks never see each other's texts.
_UNSAVED: contextvars.ContextVar = contextvars.ContextVar("matc_unsaved_texts", default=MappingProxyType({}))


@contextlib.contextmanager
def unsaved_texts(texts: dict[str, str]):
    """While in this block an import of one of these files (real paths) reads
    the text given instead of the disk: lint --fix / --diff lints a set of
    files that import each other as they will be, not as they were.  Only in
    this context: another thread (or asyncio task) reads the disk."""
    token = _UNSAVED.set(MappingProxyType(dict(texts)))
    try:
        yield
    finally:
        _UNSAVED.reset(token)


def _import_text(real: str, name: str) -> tuple[Optional[str], list[Diagnostic]]:
    """The text of the imported file ``real`` (shown as ``name``) and the
    diagnostics of reading it: the unsaved text where one stands for it, else
    what the run read of it, read once per run (a thousand files importing
    common.mat read it once: reading it again, with read_file's checks, was
    most of the 8 % that imports took of linting them)."""
    unsaved = _UNSAVED.get()
    if real in unsaved:
        return unsaved[real], []
    state = current_run()
    if state is None:
        return _read_import(real, name)
    got = state.import_texts.get((real, name))
    if got is None:
        got = state.import_texts[real, name] = _read_import(real, name)
    return got


def _read_import(real: str, name: str) -> tuple[Optional[str], list[Diagnostic]]:
    try:
        data = read_file(real, MAX_TEXT_BYTES)
    except ReadError as e:
        return None, [diag("E112", str(e))]
    from matc.system.atomic import note_input
    note_input(real)    # an imported file is an input of the run: never an output
    return decode_text(data, name)


def _bad_name(name: str) -> Optional[str]:
    """Why ``name`` cannot be imported whatever the files are, or None."""
    if len(name) > MAX_IMPORT_NAME_CHARS:
        return f"an import name is at most {MAX_IMPORT_NAME_CHARS} characters (this one has {len(name)})"
    if "\0" in name or any(unsafe(ch) for ch in name):
        return f"import name \"{display(name)}\" holds a control character; it cannot name a file"
    if not name.endswith(".mat"):
        return f"cannot import \"{display(name)}\": only .mat files can be imported"
    return None


def resolve_import(name: str, importer: str, import_path: Sequence[str] = ()) -> tuple[Optional[Path], str]:
    """The file ``import "name"`` in the file ``importer`` reads, or None and
    why not (the rules of load_source, for editors that follow an import).
    ``import_path``: the configuration's (matc.project.config.import_path_for
    gives that of the configuration closest to ``importer``, as lint and
    compile take it: the front end reads no configuration itself)."""
    return _resolve_import(name, importer, _Imports(importer, import_path))


def _found_import(name: str, importer: str, graph: _Imports) -> tuple[Optional[Path], str, str]:
    """(the file ``import "name"`` in ``importer`` reads, its real path, "")
    or (None, "", why not); once per run for each importing directory, name
    and graph.key, which decide it (only what was found is kept: a refusal
    is rare, and its message may name the importer)."""
    state = current_run()
    if state is None:
        return _lookup(name, importer, graph)
    where = ("-", os.getcwd()) if importer in ("<stdin>", "-") else os.path.dirname(importer)
    key = (where, name, graph.key)
    got = state.resolved_imports.get(key)
    if got is None:
        got = _lookup(name, importer, graph)
        if got[0] is not None:
            state.resolved_imports[key] = got
    return got


def _resolve_import(name: str, importer: str, graph: _Imports) -> tuple[Optional[Path], str]:
    target, _, problem = _lookup(name, importer, graph)
    return target, problem


def _lookup(name: str, importer: str, graph: _Imports) -> tuple[Optional[Path], str, str]:
    """(the file ``import "name"`` in ``importer`` reads, its real path, "")
    or (None, "", why not).

    The first candidate that exists decides: beside the importer, then each
    directory of the configuration's import-path and of $MATC_PATH, then the
    stdlib.  It must be a regular file whose
    real path lies inside one of ``graph.roots``; nothing is opened here."""
    bad = _bad_name(name)
    if bad:
        return None, "", bad
    base = Path.cwd() if importer in ("<stdin>", "-") else Path(importer).parent
    dirs = [base] + graph.search
    for d in dirs:
        p = d / name
        try:
            st = os.stat(p)
        except (OSError, ValueError):
            continue
        real = real_path(p)
        if real is None or not graph.allowed(real):
            return None, "", (f"refusing to import \"{display(name)}\": {display_path(real or p)} is outside "
                              f"the project ({display_path(graph.roots[0]) if graph.roots else '.'}), "
                              "MATC_PATH and the stdlib; add its directory to MATC_PATH to allow it")
        if not stat.S_ISREG(st.st_mode):
            return None, "", f"cannot import \"{display(name)}\": {display_path(p)} is not a regular file"
        return p, real, ""
    where = ", ".join(display_path(d) for d in graph.search) or "no stdlib directory"
    return None, "", f"cannot find \"{display(name)}\" beside {display_path(importer)} or in the stdlib ({where})"


def _fn_checks(module) -> list:
    """(function, E105 of its hiding a built-in or None, E105 of a parameter
    named twice or None) for each function of ``module``: what _define_fns
    finds that does not depend on the scope, made once for an imported file."""
    out = []
    for item in module.items:
        if not isinstance(item, A.FnDecl):
            continue
        hides = diag("E105", f"function '{item.name}' would hide the built-in {item.name}()",
                     item.name_span) if item.name in BUILTINS else None
        names = [n for n, _ in item.params]
        dup = sorted({n for n in names if names.count(n) > 1})
        out.append((item, hides, diag("E105", f"parameter '{dup[0]}' of function '{item.name}' is named twice",
                                      item.name_span) if dup else None))
    return out


def _define_imported(fns: list, scope: ModuleScope, diags, origin: str):
    """_define_fns of an imported file's functions (_fn_checks): the first
    definition of a name wins."""
    for item, hides, dup in fns:
        if hides is not None:
            diags.append(hides)
        elif item.name not in scope.fns:
            if dup is not None:
                diags.append(dup)
            else:
                scope.fns[item.name] = item
                scope.fn_origin[item.name] = origin


def _define_fns(module, scope: ModuleScope, diags, origin: str):
    for item in module.items:
        if not isinstance(item, A.FnDecl):
            continue
        if item.name in BUILTINS:
            diags.append(diag("E105", f"function '{item.name}' would hide the built-in {item.name}()",
                              item.name_span))
            continue
        prev = scope.fns.get(item.name)
        if prev is not None:
            if prev is not item and origin == "" and scope.fn_origin.get(item.name) == "":
                diags.append(diag("E105", f"function '{item.name}' is defined twice", item.name_span,
                                  [Note("first defined here", prev.name_span)]))
                continue
            if origin != "":
                continue          # the first definition wins; local ones override imports
        names = [n for n, _ in item.params]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            n = sorted(dup)[0]
            diags.append(diag("E105", f"parameter '{n}' of function '{item.name}' is named twice",
                              item.name_span))
            continue
        scope.fns[item.name] = item
        scope.fn_origin[item.name] = origin

