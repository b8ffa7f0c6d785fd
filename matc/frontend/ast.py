"""The syntax tree of the material language, as the parser builds it.

Nodes compare by identity (``eq=False``): a 10,000-term sum is a 10,000-deep
tree, and structural equality or hashing would recurse through it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

from ..ir import Span


def join(a: Span, b: Span) -> Span:
    return Span(a.file, a.line, a.col, b.end_line, b.end_col)


@dataclass(eq=False)
class Number:
    value: float
    text: str
    span: Span


@dataclass(eq=False)
class HexColor:
    rgb: tuple
    text: str
    span: Span


@dataclass(eq=False)
class String:
    value: str
    span: Span


@dataclass(eq=False)
class Name:
    id: str
    span: Span


@dataclass(eq=False)
class Arg:
    keyword: Optional[str]
    value: "Expr"
    span: Span
    keyword_span: Optional[Span] = None


@dataclass(eq=False)
class RampPointExpr:
    pos: "Expr"
    color: "Expr"
    span: Span


@dataclass(eq=False)
class Call:
    func: str
    func_span: Span
    args: list
    block: Optional[list]      # ramp points, for ``ramp(...) { p: c ... }``
    span: Span


@dataclass(eq=False)
class BinOp:
    op: str                    # + - * /
    left: "Expr"
    right: "Expr"
    span: Span
    op_span: Span


@dataclass(eq=False)
class Neg:
    operand: "Expr"
    span: Span


@dataclass(eq=False)
class Paren:
    inner: "Expr"
    span: Span


@dataclass(eq=False)
class ListExpr:
    items: list
    span: Span


Expr = Union[Number, HexColor, String, Name, Call, BinOp, Neg, Paren, ListExpr]


@dataclass(eq=False)
class Binding:
    name: str
    name_span: Span
    expr: Expr
    span: Span


@dataclass(eq=False)
class OutputDecl:
    label: str
    label_span: Span
    args: list
    span: Span


@dataclass(eq=False)
class MaterialDecl:
    name: str
    name_span: Span
    members: list
    span: Span


@dataclass(eq=False)
class FnDecl:
    name: str
    name_span: Span
    params: list               # [(name, span)]
    body: Expr
    span: Span


@dataclass(eq=False)
class ImportDecl:
    path: str
    span: Span


@dataclass(eq=False)
class Comment:
    text: str
    span: Span


@dataclass(eq=False)
class Module:
    path: str
    items: list                # ImportDecl | FnDecl | MaterialDecl, in source order
    comments: list = field(default_factory=list)
