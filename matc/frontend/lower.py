"""Syntax tree -> fragment graph.

Bindings are declarations: a reference to a binding becomes a placeholder id
that is resolved once every binding is lowered, so bindings can come in any
order and can even form cycles (which the cycle pass then reports).  Bindings
are lowered on demand, starting from the outputs, so that a binding used only
where a constant is wanted (a clamp limit) does not also become a dead
fragment; bindings nothing uses are lowered last, so that their errors are
still reported and lint can flag them.

Functions expand inline.  An argument is lowered at most once per call, the
first time the body uses it, so ``fn sq(x) = x * x`` makes one fragment for x.

Lowering recovers, so that one run reports every mistake: a binding whose
expression fails becomes a stand-in fragment (listed in ``Material.failed``) that
later bindings use without new errors; every argument of a call, both operands
of an operator and every ramp point and matrix entry are checked even after one
of them fails; an output keeps the sides that lowered.  Inside a function
expansion the first error unwinds to the call: an expansion can be exponentially
larger than its source, and its errors are the function's, reported once.

Where a constant is required (clamp limits, ramp points, matrix entries, light
falloff, ...), the expression is lowered into a scratch graph and evaluated
with the shared fragment semantics (matc.semantics), so constants mean exactly
what the same expression would compute at run time.
"""
from __future__ import annotations

import math
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Note, diag
from matc.ir.fragments import Span
from matc.ir.graph import dependencies_first
from matc.frontend import ast as A
from matc.frontend.ast import ERROR_NAME
from matc.frontend.builtins import BLEND_SYMBOLS, CONSTANT_NAMES, ENUM_WORDS, OUTPUT_PARAMS
from matc.frontend import approximate
from matc.frontend.approximate import Pending
from matc.frontend.lower_bindings import BindingLowering
from matc.frontend.lower_calls import CallLowering
from matc.frontend.lower_constants import ConstantLowering
from matc.frontend.lower_types import Builder, Env, ModuleScope, Thunk, _Fail, _is_placeholder, _suggest

__all__ = ["Builder", "Env", "MaterialLowering", "ModuleScope", "Thunk"]
#: the blend type of each operator (looked up by name, BlendType[...], at each of a file's thousands)
_BLEND_TYPE = {sym: ir.BlendType[name] for sym, name in BLEND_SYMBOLS.items()}


class MaterialLowering(BindingLowering, CallLowering, ConstantLowering):
    """One material's lowering: the driver, the state every part shares, its
    errors and the lowering of expressions; bindings, calls and constants are
    lowered by the parts it mixes in (matc.frontend.lower_bindings,
    lower_calls, lower_constants)."""

    def __init__(self, decl: A.MaterialDecl, scope: ModuleScope, diags: list,
                 approx_error: float, range_context=None):
        self.decl = decl
        self.approx_error = approx_error
        self.range_context = range_context      # the BakeContext ranges are proven in (None: the default)
        self.pending: list[Pending] = []         # calls lowered to placeholder ramps (matc.frontend.approximate)
        self.fitted: list = []                   # their approximations' errors (approximate.Fitted)
        self.scope = scope
        self.diags = diags
        self.main = Builder(on_full=self.too_many)
        #: Material.field_spans: where a string field's literal is (a layer name,
        #: an output label), so a finding about it carries that word's fix.
        self.field_spans: dict[tuple[int, str], Span] = {}
        self.too_big = False
        self.bindings: dict[str, A.Binding] = {}
        self.placeholder: dict[str, int] = {}
        self.resolved: dict[int, Optional[int]] = {}   # placeholder -> root id
        self.state: dict[str, str] = {}                # binding -> "active" | "done"
        self.expanding: set[str] = set()                # bindings being copied into a scratch graph
        self.uses: dict[str, int] = {}
        self.stand_ins: set[int] = set()
        self.failed_from: dict[int, int] = {}    # stand-in -> first fragment its expression made
        self.refs_at: list[tuple[int, str]] = []  # (next fragment id, binding) per reference in the graph

    # ------------------------------------------------------------------ driver
    def run(self) -> Optional[ir.Material]:
        try:
            return self._run()
        finally:
            # self.main holds self.too_many, a bound method of self: a reference
            # cycle that would keep the material's syntax tree, graph and findings
            # alive until the cyclic collector's next pass (1,434 of them in a
            # 128 KiB file of failed materials, measured)
            self.main.on_full = None

    def _run(self) -> Optional[ir.Material]:
        outputs = []
        for m in self.decl.members:
            if isinstance(m, A.Binding):
                if m.name in self.bindings:
                    first = self.bindings[m.name]
                    self.error("E105", f"'{m.name}' is bound twice in material '{self.decl.name}'",
                               m.name_span, [Note("first bound here", first.name_span)])
                    continue
                self.bindings[m.name] = m
                self.placeholder[m.name] = -(len(self.placeholder) + 1)
                self.uses[m.name] = 0
            else:
                outputs.append(m)
        for out in outputs:
            try:
                self.lower_output(out)
            except _Fail:
                pass
        # Bindings nothing refers to, so that their errors are reported and lint can
        # flag them.  (A binding used only as a constant was evaluated in place.)
        for name in self.bindings:
            if name not in self.state and self.uses[name] == 0:
                try:
                    self.drive(self.lower_binding(name))
                except _Fail:       # only when the material is too big (E209)
                    pass
        if self.too_big:
            return None
        frags = self.resolve()
        if self.pending:
            frags = self.approximate(frags)
            if len(frags) > ir.MAX_FRAGMENTS:
                self.error("E209", f"material '{self.decl.name}' needs {len(frags)} fragments once its built-ins "
                                   f"are lowered to ramps, more than the {ir.MAX_FRAGMENTS} 16-bit fragment ids can "
                                   "number (a larger --approx-error needs fewer ramps)", self.decl.span)
                return None
        # A binding the parser made of a placeholder alone is no binding of the author's.
        roots = {n: self.root_of(n) for n in self.bindings}
        bindings = tuple(ir.Binding(n, roots[n], b.name_span, self.uses[n]) for n, b in self.bindings.items()
                         if roots[n] is not None and not _is_placeholder(b.expr))
        return ir.Material(self.decl.name, frags, self.decl.span, bindings, ids_written=False,
                           failed=self.failed(frags), field_spans=self.field_spans,
                           approximations=tuple(self.fitted))

    def approximate(self, frags: dict) -> dict:
        """The placeholders of calls that lower to ramps, resolved now that
        the graph is whole and ranges can be known.  One whose argument
        failed or lies on a cycle (both reported) is left a constant."""
        from matc.ir.graph import CycleError
        from matc.passes.ranges import RangeAnalysis
        skip = set()
        for p in self.pending:
            try:
                needs = dependencies_first([p.fid], lambda i: [r for r in ir.links(frags[i]) if r in frags])
            except CycleError:
                needs = None
            if needs is None or self.stand_ins.intersection(needs):
                skip.add(p.fid)
        frags, diags = approximate.resolve(frags, self.pending, self.approx_error,
                                           RangeAnalysis(self.range_context), skip, self.fitted)
        self.diags.extend(diags)
        return frags

    # ------------------------------------------------------------------ errors
    def error(self, code, message, span, notes=(), replacement=None):
        self.diags.append(diag(code, message, span, notes, replacement))

    def fail(self, code, message, span, notes=(), replacement=None):
        self.error(code, message, span, notes, replacement)
        raise _Fail()

    def recovers(self, env: Env) -> bool:
        """Whether lowering goes on after an error here (see the module's doc)."""
        return env.params is None and not self.too_big

    def stand_in(self, span: Optional[Span], first: Optional[int] = None) -> int:
        """A fragment for an expression that failed (its errors are reported);
        ``first``: the first fragment id that expression made."""
        nan = math.nan
        i = self.main.add(ir.Color(nan, nan, nan, span=span))
        self.stand_ins.add(i)
        if first is not None:
            self.failed_from[i] = first
        return i

    def too_many(self, bld: Builder, frag: ir.Fragment):
        """E209 once, where the graph outgrows 16-bit ids; the material is then dropped."""
        if not self.too_big:
            self.too_big = True
            what = "a constant here" if bld.scratch else f"material '{self.decl.name}'"
            self.error("E209", f"{what} needs more than {ir.MAX_FRAGMENTS} fragments, the most 16-bit "
                               "fragment ids can number (every call of a function expands in full)", frag.span)
        raise _Fail()

    # ------------------------------------------------------------------ members
    def lower_output(self, out: A.OutputDecl):
        env = Env(None)
        args, _ = self.bind_args(f"output {out.label}", OUTPUT_PARAMS, out.args, out.span)
        links = {}
        for p in OUTPUT_PARAMS:
            e = args.get(p.name)
            first = self.main.next_id
            try:
                links[p.name] = None if e is None else self.drive(self.lower(e, env, self.main))
            except _Fail:     # reported; keep the output so no "no output" error follows
                if self.too_big:
                    raise
                links[p.name] = self.stand_in(e.span, first)
        i = self.main.add(ir.Output(out.label, links["front"], links["back"], span=out.span))
        self.field_spans[(i, "label")] = out.label_span

    # ------------------------------------------------------------------ expressions
    # Lowering is written as generators so that it never recurses in Python:
    # where it needs a sub-expression lowered, a generator yields the request
    # ``(expr, env, builder)`` and ``drive`` runs it on an explicit stack and
    # sends back the fragment id.  Source nesting (bounded by the parser, E109),
    # binding chains and function expansions of any length then cost heap, not
    # stack.  Within one request, helpers delegate with ``yield from`` (a
    # bounded depth); _Fail and every other exception unwind through the stack
    # exactly as they would through recursive calls.

    def drive(self, gen):
        """Run a lowering generator to its result, every sub-expression it asks
        for on an explicit stack instead of Python's."""
        stack = [gen]
        value = error = thrown = None
        try:
            while True:
                top, thrown, error = stack[-1], error, None
                try:
                    request = top.send(value) if thrown is None else top.throw(thrown)
                except StopIteration as done:
                    stack.pop()
                    if not stack:
                        return done.value
                    value = done.value
                    continue
                except Exception as e:      # noqa: BLE001 - handed to the caller's frame, as a raise would be
                    stack.pop()
                    if not stack:
                        raise
                    error = e
                    continue
                stack.append(self.lower(*request))
                value = None
        finally:
            # An exception raised out of here has this frame in its traceback:
            # held in these locals too, it would be a reference cycle (exception,
            # traceback, frame), freed only by the cyclic collector, with the
            # material's whole lowering state (measured: 8 tracebacks a failed material)
            thrown = error = top = None

    def lower(self, e: A.Expr, env: Env, bld: Builder):
        """A generator that lowers ``e`` (a fragment id); run it with ``drive``."""
        # the commonest first (a file's names, then calls: half and a quarter of what it lowers)
        if isinstance(e, A.Name):
            return (yield from self.lower_name(e, env, bld))
        if isinstance(e, A.Call):
            return (yield from self.lower_call(e, env, bld))
        if isinstance(e, A.Paren):
            return (yield (e.inner, env, bld))
        if isinstance(e, A.Number):
            v = self.number(e)
            return bld.add(ir.Color(v, v, v, span=e.span))
        if isinstance(e, A.HexColor):
            return bld.add(ir.Color(*e.rgb, span=e.span))
        if isinstance(e, A.Neg):
            inner = e.operand
            while isinstance(inner, A.Paren):
                inner = inner.inner
            if isinstance(inner, A.Number):     # a literal: -0.0 must stay -0.0
                v = -self.number(inner)
                return bld.add(ir.Color(v, v, v, span=e.span))
            x = yield (e.operand, env, bld)
            m1 = bld.add(ir.Color(-1.0, -1.0, -1.0, span=e.span))
            return bld.add(ir.Blender(ir.BlendType.MULTIPLY, x, m1, None, span=e.span))
        if isinstance(e, A.BinOp):
            failed = False
            try:
                a = yield (e.left, env, bld)
            except _Fail:
                if not self.recovers(env):
                    raise
                failed = True
            b = yield (e.right, env, bld)
            if failed:
                raise _Fail()
            return bld.add(ir.Blender(_BLEND_TYPE[e.op], a, b, None, span=e.span))
        if isinstance(e, A.String):
            self.fail("E107", "a string is not a colour; strings name layers and labels", e.span)
        if isinstance(e, A.ListExpr):
            self.fail("E107", "a list is not a colour; lists give matrix entries", e.span)
        raise AssertionError(type(e))

    def number(self, e: A.Number) -> float:
        v = e.value
        if math.isinf(v):
            self.fail("E102", f"number {e.text} is too large for a double (write inf if you mean it)", e.span)
        if v == 0.0 and any(c in "123456789" for c in e.text.lower().split("e")[0]):
            self.fail("E102", f"number {e.text} is too small for a double and would read as 0", e.span)
        return v

    def lower_name(self, e: A.Name, env: Env, bld: Builder):
        if env.params is not None:
            th = env.params.get(e.id)
            if th is not None:
                key = bld.serial
                if key not in th.ids:
                    th.ids[key] = yield (th.expr, th.env, bld)
                return th.ids[key]
        elif e.id in self.bindings:
            return (yield from self.ref_binding(e, bld))
        if e.id in CONSTANT_NAMES:
            v = CONSTANT_NAMES[e.id]
            return bld.add(ir.Color(v, v, v, span=e.span))
        if e.id == ERROR_NAME:
            raise _Fail()       # the syntax error is reported
        self.undefined(e, env)

    def undefined(self, e: A.Name, env: Env):
        known = list(env.params or {}) if env.params is not None else list(self.bindings)
        known += list(CONSTANT_NAMES)
        hint, fix = _suggest(e.id, known, e.span)
        where = "in this function" if env.params is not None else f"in material '{self.decl.name}'"
        words = [w for k, ws in ENUM_WORDS.items() for w in ws]
        extra = " (enumeration words such as this are only allowed as arguments)" if e.id in words else ""
        self.fail("E104", f"'{e.id}' is not defined {where}{extra}{hint}", e.span, replacement=fix)
