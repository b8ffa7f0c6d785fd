"""Files and imports: source text -> modules -> materials.

``import "x.mat"`` looks beside the importing file first, then in the stdlib
(``stdlib_materials/``, or the directories in $MATC_PATH).  An imported file
contributes its functions (and, transitively, those it imports); its materials
are not compiled into the importer's output.  Each file is read once, so
import cycles are harmless.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .. import ir
from ..diagnostics import Diagnostic, Note, dedupe, diag
from . import ast as A
from .builtins import BUILTINS
from .lower import MaterialLowering, ModuleScope
from .parser import parse


def stdlib_dirs() -> list[Path]:
    dirs = [Path(p) for p in os.environ.get("MATC_PATH", "").split(os.pathsep) if p]
    here = Path(__file__).resolve().parent.parent
    for d in (here.parent / "stdlib_materials", here / "data" / "stdlib_materials"):
        if d.is_dir():
            dirs.append(d)
            break
    return dirs


def read_source(path: str) -> tuple[Optional[str], list[Diagnostic]]:
    """Read a file as UTF-8 text; a failure is a diagnostic, not an exception."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        return None, [diag("E112", f"cannot read {path}: {e.strerror or e}", None)]
    from ..atomic import note_input
    note_input(path)    # an imported file is an input of the run: never an output
    try:
        return data.decode("utf-8"), []
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        return None, [diag("E112", f"{path} is not UTF-8 text (byte 0x{data[e.start]:02x})",
                           ir.Span(path, line, col, line, col + 1))]


@dataclass
class Loaded:
    """One source file, parsed and lowered."""
    module: Optional[A.Module]
    materials: list = field(default_factory=list)   # ir.Material, this file's own
    diagnostics: list = field(default_factory=list)


def load_source(text: str, path: str) -> Loaded:
    """Parse and lower one file (and read what it imports)."""
    diags: list[Diagnostic] = []
    module, syntax = parse(text, path)
    diags += syntax
    if module is None:
        return Loaded(None, [], diags)
    scope = ModuleScope()
    imports = _collect_imports(module, path, scope, diags, {_key(path)})
    _define_fns(module, scope, diags, origin="")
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
        m = MaterialLowering(item, scope, diags).run()
        if m is not None:
            materials.append(m)
    for imp in imports:
        if imp.path not in scope.used_imports and _fns_of(imp):
            diags.append(diag("W408", f"nothing from \"{imp.path}\" is used", imp.span))
    return Loaded(module, materials, dedupe(diags))


def _fns_of(imp) -> bool:
    return bool(getattr(imp, "_has_fns", True))


def _key(path: str) -> str:
    try:
        return str(Path(path).resolve())
    except OSError:
        return path


def _collect_imports(module, path, scope, diags, visited) -> list:
    found = []
    for item in module.items:
        if not isinstance(item, A.ImportDecl):
            continue
        target = _resolve_import(item.path, path)
        if target is None:
            where = ", ".join(str(d) for d in stdlib_dirs()) or "no stdlib directory"
            diags.append(diag("E103", f"cannot find \"{item.path}\" beside {path} or in the stdlib ({where})",
                              item.span))
            continue
        found.append(item)
        key = _key(str(target))
        if key in visited:
            item._has_fns = False
            continue
        visited.add(key)
        text, errs = read_source(str(target))
        diags += [d if d.span else diag(d.code, d.message, item.span) for d in errs]
        if text is None:
            continue
        sub, syntax = parse(text, str(target))
        diags += syntax
        if sub is None:
            continue
        _collect_imports(sub, str(target), scope, diags, visited)
        before = len(scope.fns)
        _define_fns(sub, scope, diags, origin=item.path)
        item._has_fns = len(scope.fns) > before
    return found


def _resolve_import(name: str, importer: str) -> Optional[Path]:
    base = Path(importer).parent if importer not in ("<stdin>", "-") else Path.cwd()
    for d in [base] + stdlib_dirs():
        p = d / name
        if p.is_file():
            return p
    return None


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

