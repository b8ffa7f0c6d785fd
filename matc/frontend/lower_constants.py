"""Where a constant is required (clamp limits, ramp points, matrix entries,
light falloff, ...): the expression is lowered into a scratch graph and
evaluated with the shared fragment semantics (matc.semantics), so a constant
means exactly what the same expression would compute at run time."""
from __future__ import annotations

from matc.ir import fragments as ir
from matc.diagnostics import Note
from matc.ir.graph import dependencies_first
from matc.semantics.table import constant_value
from matc.frontend import ast as A
from matc.frontend.builtins import BLEND_SYMBOLS
from matc.frontend.lower_types import Builder, Env, _Fail, _unparen


#: the blender lower makes of each operator, reading fragments 1 and 2 (literal_binop)
_OPERATORS = {sym: ir.Blender(ir.BlendType[name], 1, 2, None) for sym, name in BLEND_SYMBOLS.items()}


class ConstantLowering:
    """The constant-evaluating part of MaterialLowering (mixed into it)."""

    def constant(self, e: A.Expr, env: Env, what: str):
        """Evaluate ``e`` at compile time, with the run-time semantics."""
        e0 = _unparen(e)
        if _literal(e0) is not None:
            return self.literal_value(e0)
        if isinstance(e0, A.BinOp):
            left, right = _literal(e0.left), _literal(e0.right)
            if left is not None and right is not None:
                return self.literal_binop(e0, left, right, env)
        scratch = Builder(scratch=True, on_full=self.too_many)
        root = yield (e, env, scratch)
        values: dict[int, tuple] = {}
        frags = scratch.fragments
        if len(frags) == 1 and root in frags:      # rgb(...), a colour: nothing to order
            order = [root]
        else:
            order = dependencies_first([root] if root in frags else [],
                                       lambda i: [r for r in ir.links(frags[i]) if r in frags])
        for i in order:
            f = scratch.fragments[i]
            val = constant_value(f, values)
            if val is None:
                kind = f.TYPE.name.lower()
                self.fail("E110", f"{what} must be constant, but it depends on a {kind} fragment, "
                          "which varies over the surface", e.span,
                          [Note(f"the {kind} is here", f.span)] if f.span else [])
            values[i] = val
        return values[root]

    def literal_binop(self, e: A.BinOp, left, right, env: Env) -> tuple:
        """The value of an operator between two literals (``3 / 10``), as the
        scratch graph would give it (the fragments lower makes, their values by
        the same table), without one: a file has thousands of these.  The
        operands are checked in lower's order, both where lowering recovers."""
        failed = False
        try:
            a = self.literal_value(left)
        except _Fail:
            if not self.recovers(env):
                raise
            failed = True
        b = self.literal_value(right)
        if failed:
            raise _Fail()
        return constant_value(_OPERATORS[e.op], {1: a, 2: b})

    def literal_value(self, e) -> tuple:
        """A literal's value (see _literal): the colour fragment's that lower
        makes of it, whose value is its channels as floats."""
        if isinstance(e, A.HexColor):
            return e.rgb
        v = self.number(e) if isinstance(e, A.Number) else -self.number(_unparen(e.operand))
        return (v, v, v)

    def const_number(self, e: A.Expr, env: Env, what: str):
        r, g, b = yield from self.constant(e, env, what)
        # by bit pattern, as fragment_key compares colours: -0.0 is not 0.0, NaN is NaN
        if not (g is r and b is r):     # one float thrice (a literal's value) is a number
            red = ir.float_bits(r)
            if ir.float_bits(g) != red or ir.float_bits(b) != red:
                self.fail("E107", f"{what} must be a single number, not a colour", e.span)
        return r

    def ramp_points(self, e: A.Call, env):
        """(the points that lowered, whether all did); the first error raises
        where lowering does not recover."""
        recover = self.recovers(env)
        if e.block is None:
            message = "ramp() needs its points: ramp(x) { 0.0: rgb(0, 0, 0)  1.0: #ffffff }"
            if not recover:
                self.fail("E107", message, e.span)
            self.error("E107", message, e.span)
            return (), False
        pts = []
        ok = True
        for p in e.block:
            good = True
            try:
                pos = yield from self.const_number(p.pos, env, "a ramp position")
            except _Fail:
                good = False
            try:
                col = yield from self.constant(p.color, env, "a ramp colour")
            except _Fail:
                good = False
            if not good and not recover:
                raise _Fail()
            if good:
                pts.append(ir.RampPoint(pos, *col))
            ok &= good
        return tuple(pts), ok

    def matrix_entries(self, e, env: Env, what: str):
        """A matrix()'s 16 entries, each checked even after one fails where lowering recovers."""
        e = _unparen(e)
        if not isinstance(e, A.ListExpr) or len(e.items) != 16:
            n = len(e.items) if isinstance(e, A.ListExpr) else None
            self.fail("E107", f"{what} must be a list of 16 numbers (row-major 4x4)"
                      + (f", got {n}" if n is not None else ""), e.span)
        entries = []
        failed = False
        for x in e.items:
            try:
                entries.append((yield from self.const_number(x, env, "a matrix entry")))
            except _Fail:
                if not self.recovers(env):
                    raise
                failed = True
        if failed:
            raise _Fail()
        return tuple(entries)


def _literal(e):
    """``e`` without its parentheses where lower makes one colour fragment of
    it and nothing else: a number, a negated number (-0.0 stays -0.0) or a
    #rrggbb; None for any other expression."""
    e = _unparen(e)
    if isinstance(e, (A.Number, A.HexColor)):
        return e
    if isinstance(e, A.Neg) and isinstance(_unparen(e.operand), A.Number):
        return e
    return None
