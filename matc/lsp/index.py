"""What an editor asks of a source file: which name is where, what it refers
to, and every place that refers to the same thing.

Built from the compiler's own syntax tree (matc.frontend.parser, with its
error recovery, so a file being typed still has an index) and its import
rules (matc.frontend.loader).  Positions are 1-based lines and columns in
characters, as in matc's spans; the server converts to the protocol's.
Expressions are walked with an explicit stack: a 10,000-term sum must not
meet Python's recursion limit.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from matc.frontend import ast as A
from matc.frontend.loader import resolve_import
from matc.frontend.chunks import ChunkCache, parse_chunked
from matc.frontend.parser import parse
from matc.project.config import import_path_for
from matc.ir.fragments import Span

BINDING, FUNCTION, PARAMETER, MATERIAL, IMPORT = "binding", "function", "parameter", "material", "import"


@dataclass(eq=False)
class Symbol:
    """Something a name defines: where its name is and its whole declaration."""
    kind: str
    name: str
    span: Span                  # the defining name
    decl: object                # the syntax node (A.Binding, A.FnDecl, ...; params: the A.FnDecl)
    scope: object = None        # the A.MaterialDecl or A.FnDecl it is visible in; None: the file


@dataclass(eq=False)
class Occurrence:
    """A name in the text and what it refers to (None: nothing in the files)."""
    name: str
    span: Span
    symbol: Optional[Symbol]
    node: object                # A.Name, A.Call, A.Arg (a keyword), A.ImportDecl, A.OutputDecl, or the declaration


@dataclass(eq=False)
class Index:
    path: str
    module: Optional[A.Module]
    symbols: list = field(default_factory=list)
    occurrences: list = field(default_factory=list)
    functions: dict = field(default_factory=dict)   # name -> Symbol, local ones over imported ones
    parameters: dict = field(default_factory=dict)  # id(A.FnDecl) -> {name: Symbol}, this file's functions
    imports: list = field(default_factory=list)     # (A.ImportDecl, Optional[Path])
    calls: list = field(default_factory=list)       # every A.Call, in source order

    def at(self, line: int, col: int) -> Optional[Occurrence]:
        """The occurrence under (or just after) the cursor."""
        return next((o for o in self.occurrences if contains(o.span, line, col)), None)

    def references(self, symbol: Symbol) -> list[Occurrence]:
        return [o for o in self.occurrences if o.symbol is symbol]

    def enclosing(self, line: int, col: int):
        """The material or function declaration around a position, or None."""
        if self.module is None:
            return None
        return next((i for i in self.module.items if not isinstance(i, A.ImportDecl)
                     and contains(i.span, line, col)), None)


def contains(span: Optional[Span], line: int, col: int) -> bool:
    """Whether (line, col) lies in the span, its end included (a cursor just
    after a word is on it)."""
    return span is not None and (span.line, span.col) <= (line, col) <= (span.end_line, span.end_col)


def _children(e) -> list:
    if isinstance(e, A.BinOp):
        return [e.left, e.right]
    if isinstance(e, (A.Neg,)):
        return [e.operand]
    if isinstance(e, A.Paren):
        return [e.inner]
    if isinstance(e, A.ListExpr):
        return list(e.items)
    if isinstance(e, A.Call):
        kids = [a.value for a in e.args]
        for p in e.block or ():
            kids += [p.pos, p.color]
        return kids
    return []


def walk(e):
    """Every expression node under ``e`` (``e`` included), without recursion."""
    stack = [e]
    while stack:
        x = stack.pop()
        yield x
        stack.extend(reversed(_children(x)))


class _Imported:
    """Imported files parsed once per change of their modification time."""

    def __init__(self):
        self.cache: dict[str, tuple[float, Optional[A.Module]]] = {}

    def module(self, path: Path) -> Optional[A.Module]:
        key = os.path.realpath(path)
        try:
            mtime = os.stat(key).st_mtime
        except OSError:
            return None
        got = self.cache.get(key)
        if got is None or got[0] != mtime:
            try:
                text = Path(key).read_text(encoding="utf-8-sig")  # utf-8-sig: a byte-order mark dropped
            except (OSError, UnicodeDecodeError):
                return None
            got = self.cache[key] = (mtime, parse(text, str(path))[0])
        return got[1]


IMPORTED = _Imported()
#: The open documents' declarations as last parsed: an edit re-parses the one
#: it touched (matc.frontend.chunks).  Used on the server's one worker thread;
#: the server forgets a document when it closes.
DOCUMENTS = ChunkCache()


def _imported_functions(module: A.Module, path: str, out: dict, seen: set):
    """Functions the imports of ``module`` provide, depth first, the first definition winning."""
    for item in module.items:
        if not isinstance(item, A.ImportDecl):
            continue
        target, _ = resolve_import(item.path, path, import_path_for(path))
        if target is None or os.path.realpath(target) in seen:
            continue
        seen.add(os.path.realpath(target))
        sub = IMPORTED.module(target)
        if sub is None:
            continue
        _imported_functions(sub, str(target), out, seen)
        for fn in sub.items:
            if isinstance(fn, A.FnDecl) and fn.name not in out:
                out[fn.name] = Symbol(FUNCTION, fn.name, fn.name_span, fn)


def build_index(text: str, path: str, open_document: bool = False) -> Index:
    """The index of one file's text (``path`` names it and places its
    imports; ``open_document``: its declarations are kept in DOCUMENTS)."""
    module, _ = parse_chunked(text, path, DOCUMENTS) if open_document else parse(text, path)
    index = Index(path, module)
    if module is None:
        return index
    local: dict[str, Symbol] = {}
    materials: dict[int, Symbol] = {}
    for item in module.items:
        if isinstance(item, A.ImportDecl):
            target, _ = resolve_import(item.path, path, import_path_for(path))
            index.imports.append((item, target))
        elif isinstance(item, A.FnDecl):
            sym = Symbol(FUNCTION, item.name, item.name_span, item)
            index.symbols.append(sym)
            local.setdefault(item.name, sym)
            params = index.parameters[id(item)] = {}
            for name, span in item.params:
                params.setdefault(name, Symbol(PARAMETER, name, span, item, item))
            index.symbols += params.values()
        elif isinstance(item, A.MaterialDecl):
            materials[id(item)] = Symbol(MATERIAL, item.name, item.name_span, item)
            index.symbols.append(materials[id(item)])
    imported: dict[str, Symbol] = {}
    _imported_functions(module, path, imported, {os.path.realpath(path)})
    index.functions = {**imported, **local}
    for item in module.items:
        if isinstance(item, A.ImportDecl):
            index.occurrences.append(Occurrence(item.path, item.span, None, item))
        elif isinstance(item, A.FnDecl):
            params = index.parameters[id(item)]
            for name, span in item.params:
                index.occurrences.append(Occurrence(name, span, params.get(name), item))
            index.occurrences.append(Occurrence(item.name, item.name_span, local.get(item.name), item))
            _expression(index, item.body, params)
        elif isinstance(item, A.MaterialDecl):
            index.occurrences.append(Occurrence(item.name, item.name_span, materials[id(item)], item))
            bindings: dict[str, Symbol] = {}
            for m in item.members:
                if isinstance(m, A.Binding) and m.name not in bindings:
                    bindings[m.name] = Symbol(BINDING, m.name, m.name_span, m, item)
                    index.symbols.append(bindings[m.name])
            for m in item.members:
                if isinstance(m, A.Binding):
                    index.occurrences.append(Occurrence(m.name, m.name_span, bindings.get(m.name), m))
                    _expression(index, m.expr, bindings)
                else:
                    index.occurrences.append(Occurrence(m.label, m.label_span, None, m))
                    for a in m.args:
                        _expression(index, a.value, bindings)
    index.occurrences.sort(key=lambda o: (o.span.line, o.span.col))
    return index


def _expression(index: Index, e, names: dict):
    for x in walk(e):
        if isinstance(x, A.Name):
            index.occurrences.append(Occurrence(x.id, x.span, names.get(x.id), x))
        elif isinstance(x, A.Call):
            index.calls.append(x)
            fn = index.functions.get(x.func)
            index.occurrences.append(Occurrence(x.func, x.func_span, fn, x))
            # a keyword argument of a function of this file is its parameter (a rename renames it)
            params = index.parameters.get(id(fn.decl), {}) if fn is not None else {}
            for a in x.args:
                if a.keyword_span is not None:
                    index.occurrences.append(Occurrence(a.keyword, a.keyword_span, params.get(a.keyword), a))
