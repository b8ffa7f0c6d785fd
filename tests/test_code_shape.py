"""No function in matc/ is over 60 lines and no class over 300 (counted from
the ``def``/``class`` line to the last line of its body, docstring included),
so that a reader can hold each one in view; see issue 21."""
from __future__ import annotations

import ast
import functools
from pathlib import Path

MATC = Path(__file__).resolve().parent.parent / "matc"
MAX_FUNCTION_LINES = 60
MAX_CLASS_LINES = 300

#: (path below matc/, qualified name) -> why it is allowed for now.  Empty:
#: the run layer's rewrite split the three functions it held; split a new
#: long function along its seams instead of adding it here.
ALLOWED: dict = {
}


def _shapes(tree: ast.AST, prefix: str = ""):
    """(qualified name, 'function' or 'class', first line, lines) of every
    function and class in ``tree``, nested ones included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            name = prefix + node.name
            kind = "class" if isinstance(node, ast.ClassDef) else "function"
            yield name, kind, node.lineno, node.end_lineno - node.lineno + 1
            yield from _shapes(node, name + ".")
        else:
            yield from _shapes(node, prefix)


# Both tests read the same walk: parsing all of matc/ is most of their time.
@functools.lru_cache(maxsize=None)
def _offenders() -> tuple[tuple[str, str, str, int, int], ...]:
    out = []
    for path in sorted(MATC.rglob("*.py")):
        rel = path.relative_to(MATC).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for name, kind, line, lines in _shapes(tree):
            limit = MAX_CLASS_LINES if kind == "class" else MAX_FUNCTION_LINES
            if lines > limit:
                out.append((rel, name, kind, line, lines))
    return tuple(out)


def test_no_function_or_class_is_too_long():
    offenders = [o for o in _offenders() if (o[0], o[1]) not in ALLOWED]
    for rel, name, kind, line, lines in offenders:
        limit = MAX_CLASS_LINES if kind == "class" else MAX_FUNCTION_LINES
        print(f"matc/{rel}:{line}: {kind} {name} is {lines} lines (at most {limit})")
    assert not offenders, "\n".join(f"matc/{r}:{ln}: {k} {n} is {c} lines" for r, n, k, ln, c in offenders)


def test_the_allow_list_holds_only_what_is_still_too_long():
    # An entry whose function was split (or removed) must leave the list, so
    # that the list only ever shrinks.
    long = {(o[0], o[1]) for o in _offenders()}
    stale = sorted(set(ALLOWED) - long)
    assert not stale, f"no longer over the limit, remove from ALLOWED: {stale}"


def test_the_walk_sees_nested_functions_and_methods():
    tree = ast.parse("class C:\n    def m(self):\n        def inner():\n            pass\n")
    assert [s[:2] for s in _shapes(tree)] == [("C", "class"), ("C.m", "function"), ("C.m.inner", "function")]
