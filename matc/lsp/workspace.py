"""References and rename across files: a function is defined in one file and
used in every file that imports it (directly or through other imports).

The files looked at are the open documents (as edited) and the .mat files
under the workspace folders (read from disk), at most MAX_WORKSPACE_FILES;
each is parsed at most once a request, and one whose text does not hold the
function's name as a word is not parsed at all.
"""
from __future__ import annotations

import os
import re
from typing import Iterable, Iterator, Optional

from matc.frontend import ast as A
from matc.frontend.builtins import BUILTINS, CONSTANT_NAMES
from matc.lsp.index import BINDING, FUNCTION, PARAMETER, Index, Symbol, build_index, contains

#: The most .mat files under the workspace folders that one request reads.
MAX_WORKSPACE_FILES = 5000
KEYWORDS = ("material", "fn", "import", "output", "true", "false", "none")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _real(path: str) -> str:
    return os.path.realpath(path)


def uses_elsewhere(sym: Symbol, index: Index, texts: Iterable[tuple[str, str]]) -> Iterator[tuple[str, str, Index, list]]:
    """(path, text, index, spans) of each file of ``texts`` but the one of
    ``index`` whose occurrences of the function ``sym`` are ``spans`` (its
    declaration among them, in the file that holds it); each file once."""
    seen = {_real(index.path)}
    word = re.compile(rf"(?<![A-Za-z0-9_]){re.escape(sym.name)}(?![A-Za-z0-9_])")
    home = _real(sym.span.file)
    for path, text in texts:
        real = _real(path)
        if real in seen:
            continue
        seen.add(real)
        if not word.search(text):
            continue
        other = build_index(text, path)
        spans = [o.span for o in other.occurrences if o.symbol is not None and o.symbol.kind == FUNCTION
                 and o.symbol.name == sym.name and _real(o.symbol.span.file) == home]
        if spans:
            yield path, text, other, spans


def check_new_name(sym: Symbol, index: Index, new: str, others: Iterable[Index] = ()) -> None:
    """ValueError (saying why) when renaming ``sym`` to ``new`` would make no
    name or another meaning of a name: not a name, a keyword or built-in, a
    name already used where ``sym`` is visible (another binding of its
    material, parameter of its function, a word such as inf used there, a
    function of a file the rename edits: ``others``)."""
    if not _NAME.match(new) or new in KEYWORDS or new in BUILTINS:
        raise ValueError(f"'{new}' cannot name a {sym.kind}: it is "
                         + ("not a name" if not _NAME.match(new) else "a word of the language"))
    if new == sym.name:
        return
    if sym.kind in (BINDING, PARAMETER):
        if new in CONSTANT_NAMES:
            raise ValueError(f"'{new}' is a constant of the language; a {sym.kind} named so would hide it")
        clash = _clash_in_scope(sym, index, new)
        if clash is not None:
            where = f"material '{sym.scope.name}'" if sym.kind == BINDING else f"function '{sym.decl.name}'"
            raise ValueError(f"'{new}' is already {clash} in {where}")
        return
    for ix in (index, *others):
        got = ix.functions.get(new)
        if got is not None:
            raise ValueError(f"'{new}' is already a function ({got.span}), visible in {ix.path}")


def _clash_in_scope(sym: Symbol, index: Index, new: str) -> Optional[str]:
    """How ``new`` is already used in the scope of a binding or parameter (None: it is not)."""
    scope = sym.scope
    for o in index.occurrences:
        if o.name != new or o.symbol is sym or not contains(scope.span, o.span.line, o.span.col):
            continue
        if o.symbol is not None and o.symbol.kind in (BINDING, PARAMETER):
            return "bound" if o.symbol.kind == BINDING else "a parameter"
        if isinstance(o.node, A.Name):
            return "a word used"
    return None
