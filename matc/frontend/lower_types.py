"""What the pieces of lowering (matc.frontend.lower and its lower_* modules)
pass between them: the graph under construction, the environment a name is
looked up in, the exception that unwinds a reported error, and the "did you
mean" every unknown word gets."""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Replacement
from matc.ir.fragments import Span
from matc.frontend import ast as A
from matc.frontend.ast import ERROR_NAME


class _Fail(Exception):
    """An error already reported; unwinds to the enclosing binding or output."""


#: bind_args' value for an argument left to its parameter's default
_DEFAULT = object()


@dataclass
class Thunk:
    """A function argument: lowered on first use, in the caller's environment."""
    expr: A.Expr
    env: "Env"
    ids: dict = field(default_factory=dict)   # builder id -> lowered fragment id


@dataclass
class Env:
    """Where a name is looked up: material level, or inside a function expansion."""
    params: Optional[dict]          # None at material level; name -> Thunk inside a function
    calls: tuple = ()               # function names being expanded (recursion check)


class Builder:
    """Fragments under construction.  Placeholder ids (negative) stand for bindings."""

    def __init__(self, scratch: bool = False, on_full=None):
        # Thunk caches are keyed by this token, never by id(self): a cache holds
        # the token, so it is never reused while any cache could meet it again
        # (an id is, once the builder is freed), and no counter outlives the run.
        self.serial = object()
        self.fragments: dict[int, ir.Fragment] = {}
        self.next_id = 1
        self.scratch = scratch
        self.scratch_bindings: dict[str, int] = {}
        # Called (and expected to raise) at the fragment past MAX_FRAGMENTS:
        # functions expand inline, so a few lines can ask for 2**40 fragments.
        self.on_full = on_full

    def add(self, frag: ir.Fragment) -> int:
        i = self.next_id
        if i > ir.MAX_FRAGMENTS and self.on_full is not None:
            self.on_full(self, frag)
        self.next_id += 1
        self.fragments[i] = frag
        return i


class ModuleScope:
    """What a module can call: its own functions and those of what it imports."""

    def __init__(self):
        self.fns: dict[str, A.FnDecl] = {}
        self.fn_origin: dict[str, str] = {}       # fn name -> import path it came from ('' = local)
        self.fn_params: dict = {}                 # A.FnDecl -> its parameters as bind_args takes them
        self.used_imports: set = set()


def _unparen(e):
    while isinstance(e, A.Paren):
        e = e.inner
    return e


def _is_placeholder(e) -> bool:
    return isinstance(e, A.Name) and e.id == ERROR_NAME


def _word(e) -> Optional[str]:
    e = _unparen(e)
    return e.id if isinstance(e, A.Name) else None


def _closest(word: str, candidates) -> Optional[str]:
    close = difflib.get_close_matches(word, sorted(set(candidates)), n=1, cutoff=0.7)
    return close[0] if close else None


def _suggest(word: str, candidates, span: Optional[Span]) -> tuple[str, Optional[Replacement]]:
    """A "did you mean" for the misspelt ``word`` written exactly at ``span``:
    the message's hint, and the fix replacing that word (None without a
    guess, or without the word's own span)."""
    guess = _closest(word, candidates)
    if guess is None:
        return "", None
    return f"; did you mean '{guess}'?", Replacement(span, guess) if span is not None else None
