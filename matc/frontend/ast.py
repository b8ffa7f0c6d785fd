"""The syntax tree of the material language, as the parser builds it.

Nodes compare by identity (``eq=False``): a 10,000-term sum is a 10,000-deep
tree, and structural equality or hashing would recurse through it.  They have
``__slots__``: a 16 MiB file holds a million of them.  (ImportDecl keeps a
``__dict__``: the loader notes on it whether the import provided functions.)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

from matc.diagnostics import new_span
from matc.ir.fragments import Span


#: The name the parser puts where it closed a broken expression at a syntax
#: error (no source name can hold '<'): lowering takes it for an error that
#: was already reported.
ERROR_NAME = "<error>"


def join(a: Span, b: Span) -> Span:
    return new_span(a.file, a.line, a.col, b.end_line, b.end_col)


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Number:
    """A number literal."""
    value: float
    text: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class HexColor:
    """A #rrggbb colour literal: sRGB-encoded digits, ``rgb`` their linear value."""
    rgb: tuple
    text: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class String:
    """A string literal."""
    value: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Name:
    """A name: a binding, parameter or constant."""
    id: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Arg:
    """One argument of a call, positional or keyword."""
    keyword: Optional[str]
    value: "Expr"
    span: Span
    keyword_span: Optional[Span] = None


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class RampPointExpr:
    """One `position: colour` entry of a ramp block."""
    pos: "Expr"
    color: "Expr"
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Call:
    """A call of a built-in or a function, with an optional ramp block."""
    func: str
    func_span: Span
    args: list
    block: Optional[list]      # ramp points, for ``ramp(...) { p: c ... }``
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class BinOp:
    """`a + b`, `a - b`, `a * b` or `a / b`."""
    op: str                    # + - * /
    left: "Expr"
    right: "Expr"
    span: Span
    op_span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Neg:
    """Unary minus."""
    operand: "Expr"
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Paren:
    """A parenthesised expression (kept for spans and the formatter)."""
    inner: "Expr"
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class ListExpr:
    """A `[ ... ]` list (matrix entries)."""
    items: list
    span: Span


Expr = Union[Number, HexColor, String, Name, Call, BinOp, Neg, Paren, ListExpr]


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Binding:
    """`name = expression` inside a material."""
    name: str
    name_span: Span
    expr: Expr
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class OutputDecl:
    """`output label(front: ..., back: ...)`."""
    label: str
    label_span: Span
    args: list
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class MaterialDecl:
    """`material name { ... }`."""
    name: str
    name_span: Span
    members: list
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class FnDecl:
    """`fn name(params) = expression`."""
    name: str
    name_span: Span
    params: list               # [(name, span)]
    body: Expr
    span: Span


@dataclass(eq=False, repr=False, match_args=False)
class ImportDecl:
    """`import "file.mat"`."""
    path: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False, slots=True)
class Comment:
    """A comment, kept for the formatter."""
    text: str
    span: Span


@dataclass(eq=False, repr=False, match_args=False)
class Module:
    """One parsed file."""
    path: str
    items: list                # ImportDecl | FnDecl | MaterialDecl, in source order
    comments: list = field(default_factory=list)
