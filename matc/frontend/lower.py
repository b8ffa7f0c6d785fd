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

import bisect
import difflib
import math
from dataclasses import dataclass, field
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Note, Replacement, diag
from matc.ir.fragments import Span
from matc.ir.graph import dependencies_first
from matc.passes.cycles import cycle_diagnostic
from matc.semantics.table import constant_value
from matc.srgb import hex_as_linear
from matc.frontend import ast as A
from matc.frontend.ast import ERROR_NAME
from matc.frontend.builtins import (BLEND_SYMBOLS, BUILTINS, CONSTANT_NAMES, ENUM_WORDS, OUTPUT_PARAMS,
                       REQUIRED, Param)
from matc.frontend import approximate
from matc.frontend.approximate import RAMP_LOWERED, Pending

class _Fail(Exception):
    """An error already reported; unwinds to the enclosing binding or output."""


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

    _serial = 0

    def __init__(self, scratch: bool = False, on_full=None):
        Builder._serial += 1
        self.serial = Builder._serial     # thunk caches are keyed by this, never by id()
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
        self.used_imports: set = set()


class MaterialLowering:
    def __init__(self, decl: A.MaterialDecl, scope: ModuleScope, diags: list,
                 approx_error: float, range_context=None):
        self.decl = decl
        self.approx_error = approx_error
        self.range_context = range_context      # the BakeContext ranges are proven in (None: the default)
        self.pending: list[Pending] = []         # calls lowered to placeholder ramps (matc.frontend.approximate)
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
        bindings = tuple(ir.Binding(n, self.root_of(n), b.name_span, self.uses[n])
                         for n, b in self.bindings.items()
                         if self.root_of(n) is not None and not _is_placeholder(b.expr))
        return ir.Material(self.decl.name, frags, self.decl.span, bindings, ids_written=False,
                           failed=self.failed(frags), field_spans=self.field_spans)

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
                                           RangeAnalysis(self.range_context), skip)
        self.diags.extend(diags)
        return frags

    def root_of(self, name: str) -> Optional[int]:
        r = self._follow(self.placeholder[name])
        return None if r is _LOOP else r

    def _follow(self, pid: Optional[int]):
        seen = set()
        while pid is not None and pid < 0:
            if pid in seen:
                return _LOOP
            seen.add(pid)
            pid = self.resolved.get(pid)
        return pid

    def resolve(self) -> dict[int, ir.Fragment]:
        """Replace placeholder links by the fragments the bindings resolved to."""
        # A cycle made only of aliases (a = b; b = a) has no fragment for the
        # cycle pass to report on, so it is reported here.
        by_pid = {p: n for n, p in self.placeholder.items()}
        reported = set()
        for name, pid in self.placeholder.items():
            if self._follow(pid) is not _LOOP:
                continue
            path, p = [], pid
            while p not in path:
                path.append(p)
                p = self.resolved[p]
            cycle = path[path.index(p):]
            if reported & set(cycle):
                continue
            reported |= set(cycle)
            names = [by_pid[c] for c in cycle]
            self.diags.append(cycle_diagnostic(
                names, self.bindings[names[0]].name_span,
                [Note(f"'{n}' is bound here to another name only", self.bindings[n].name_span) for n in names]))
            # What uses the cycle's names is still checked, without new errors.
            first = self.bindings[names[0]]
            self.resolved[cycle[0]] = i = self.stand_in(first.expr.span)
            self.main.fragments[i] = _renamed(self.main.fragments[i], names[0])
        mapping = {pid: self.root_of(n) for n, pid in self.placeholder.items()}
        out = {}
        for i, f in self.main.fragments.items():
            out[i] = ir.relink(f, mapping) if any(r < 0 for r in ir.links(f)) else f
        return out

    def failed(self, frags: dict) -> frozenset:
        """Material.failed: the stand-ins, what failed expressions made before
        they failed (fragments no output or binding reaches) and the bindings
        they named, so that lint does not call what they used dead."""
        starts, ends = [], []          # the failed expressions' id ranges, merged
        for lo, hi in sorted((lo, hi) for hi, lo in self.failed_from.items()):
            if ends and lo <= ends[-1]:
                ends[-1] = max(ends[-1], hi)
            else:
                starts.append(lo)
                ends.append(hi)

        def in_failure(i):              # the stand-in ends its range
            k = bisect.bisect_right(starts, i) - 1
            return k >= 0 and i <= ends[k]

        todo = [i for i in frags if not in_failure(i)]
        todo += [r for r in (self.root_of(n) for n in self.bindings) if r is not None]
        live = set()
        while todo:
            i = todo.pop()
            if i in live or i not in frags:
                continue
            live.add(i)
            todo.extend(ir.links(frags[i]))
        named = {self.root_of(n) for at, n in self.refs_at if in_failure(at)}
        return frozenset(self.stand_ins | {i for i in frags if i not in live} | (named - {None}))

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

    def lower_binding(self, name: str):
        b = self.bindings[name]
        self.state[name] = "active"
        pid = self.placeholder[name]
        first = self.main.next_id
        try:
            root = yield (b.expr, Env(None), self.main)
        except _Fail:
            if self.too_big:
                self.resolved[pid] = None
                self.state[name] = "done"
                raise
            root = self.stand_in(b.expr.span, first)
        self.resolved[pid] = root
        self.state[name] = "done"
        if root is not None and root > 0:
            f = self.main.fragments[root]
            if f.name is None:
                self.main.fragments[root] = _renamed(f, name)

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
        value = error = None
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

    def lower(self, e: A.Expr, env: Env, bld: Builder):
        """A generator that lowers ``e`` (a fragment id); run it with ``drive``."""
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
            return bld.add(ir.Blender(ir.BlendType[BLEND_SYMBOLS[e.op]], a, b, None, span=e.span))
        if isinstance(e, A.Name):
            return (yield from self.lower_name(e, env, bld))
        if isinstance(e, A.Call):
            return (yield from self.lower_call(e, env, bld))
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

    def ref_binding(self, e: A.Name, bld: Builder):
        name = e.id
        if not bld.scratch:
            self.uses[name] += 1
            self.refs_at.append((bld.next_id, name))
            if name not in self.state:
                yield from self.lower_binding(name)
            return self.placeholder[name]
        # In a scratch graph (constant evaluation) bindings are copied in.
        if name in bld.scratch_bindings:
            return bld.scratch_bindings[name]
        if self.resolved.get(self.placeholder[name]) in self.stand_ins:
            raise _Fail()       # the binding failed, and its errors are reported
        # A binding met again while its own expression is being lowered (in the
        # main graph, or copied into any scratch graph, nested ones included: a
        # ramp point inside a binding evaluated inside another) depends on itself.
        if name in self.expanding or self.state.get(name) == "active":
            self.fail("E110", f"'{name}' must be constant here but depends on itself", e.span)
        self.uses[name] += 1
        self.expanding.add(name)
        try:
            i = yield (self.bindings[name].expr, Env(None), bld)
        finally:
            self.expanding.discard(name)
        bld.scratch_bindings[name] = i
        return i

    def undefined(self, e: A.Name, env: Env):
        known = list(env.params or {}) if env.params is not None else list(self.bindings)
        known += list(CONSTANT_NAMES)
        hint, fix = _suggest(e.id, known, e.span)
        where = "in this function" if env.params is not None else f"in material '{self.decl.name}'"
        words = [w for k, ws in ENUM_WORDS.items() for w in ws]
        extra = " (enumeration words such as this are only allowed as arguments)" if e.id in words else ""
        self.fail("E104", f"'{e.id}' is not defined {where}{extra}{hint}", e.span, replacement=fix)

    # ------------------------------------------------------------------ calls
    def lower_call(self, e: A.Call, env: Env, bld: Builder):
        fn = self.scope.fns.get(e.func)
        if fn is not None:
            return (yield from self.expand(fn, e, env, bld))
        b = BUILTINS.get(e.func)
        if b is None:
            hint, fix = _suggest(e.func, list(BUILTINS) + list(self.scope.fns), e.func_span)
            self.fail("E106", f"'{e.func}' is neither a fragment nor a function{hint}", e.func_span, replacement=fix)
        recover = self.recovers(env)
        ok = True
        if e.block is not None and not b.block:
            self.error("E107", f"{e.func}() takes no {{ ... }} block", e.span)
            ok = False
        args, bound = self.bind_args(e.func + "()", b.params, e.args, e.span, recover)
        ok &= bound
        v = {}
        failed_from = {}                    # a failed argument: the first fragment id it made
        for p in b.params:
            if p.name not in args:          # missing, and reported
                continue
            first = bld.next_id
            try:
                v[p.name] = yield from self.arg_value(p, args[p.name], env, bld, e)
            except _Fail:
                if not recover:
                    raise
                ok = False
                failed_from[p.name] = first
        points = ()
        if e.func == "ramp":
            points, good = yield from self.ramp_points(e, env)
            ok &= good
        if ok and not self.constants_fit(e.func, v, e):
            if not recover:
                raise _Fail()
            ok = False
        if ok:
            i = self.build(e.func, v, points, e.span, bld)
            if bld is self.main:
                self.field_spans.update(((i, p.name), args[p.name].span) for p in b.params
                                        if p.kind == "str" and isinstance(args.get(p.name), A.String))
            return i
        if bld.scratch or not recover:
            raise _Fail()
        # The call is made with neutral values for what failed, so that the
        # checks of its other arguments run (a bad noise type and a falloff
        # of 1.5 are two findings) and what uses it needs no stand-in.
        for p in b.params:
            if p.name not in v:
                # the stand-in covers what the failed argument made and named (not dead: W400)
                v[p.name] = self.stand_in(e.span, failed_from.get(p.name)) if p.kind == "frag" else _neutral(p)
        i = self.build(e.func, v, points or (ir.RampPoint(0.0, 0.0, 0.0, 0.0),), e.span, bld)
        self.stand_ins.add(i)
        return i

    def build(self, func: str, v: dict, points: tuple, sp: Span, bld: Builder) -> int:
        """The fragment a built-in call makes, from its argument values."""
        BT = ir.BlendType
        if func == "rgb":
            return bld.add(ir.Color(v["red"], v["green"], v["blue"], span=sp))
        if func == "linear":
            return bld.add(ir.Color(*v["color"], span=sp))
        if func == "light":
            return bld.add(ir.Light(ir.LightType(v["type"]), v["normal_falloff"],
                                    ir.NO_NODE if v["brdf"] is None else v["brdf"],
                                    v["brdf_r"], v["brdf_g"], v["brdf_b"], span=sp))
        if func == "reflection":
            return bld.add(ir.Reflection(v["normal_falloff"], span=sp))
        if func == "transparency":
            return bld.add(ir.Transparency(v["normal_falloff"], v["refraction_index"], span=sp))
        if func == "volume":
            return bld.add(ir.Volume(v["diffusion"], *v["color"], span=sp))
        if func == "view":
            return bld.add(ir.View(span=sp))
        if func == "geometry":
            return bld.add(ir.Geometry(v["layer_r"], v["layer_g"], v["layer_b"], span=sp))
        if func == "texture":
            return bld.add(ir.Texture(ir.NO_NODE if v["bitmap"] is None else v["bitmap"], v["layer_r"],
                                      v["layer_g"], v["layer_b"], v["filtered"], v["mapping"], span=sp))
        if func == "noise":
            return bld.add(ir.Noise(ir.NoiseType(v["type"]), v["mapping"], span=sp))
        if func == "mix":
            return bld.add(ir.Blender(BT.FADE, v["b"], v["a"], v["t"], span=sp))
        if func == "fade":
            return bld.add(ir.Blender(BT.FADE, v["data_a"], v["data_b"], v["control"], span=sp))
        if func in ("min", "max"):
            how, limit = v["limit"]
            if how == "const":
                return bld.add(ir.Clamp(func == "min", *limit, v["data"], span=sp))
            # min(a, b) = a - max(a - b, 0); max(a, b) = b + max(a - b, 0)
            a = v["data"]
            d = bld.add(ir.Blender(BT.SUBTRACT, a, limit, None, span=sp))
            m = bld.add(ir.Clamp(False, 0.0, 0.0, 0.0, d, span=sp))
            if func == "min":
                return bld.add(ir.Blender(BT.SUBTRACT, a, m, None, span=sp))
            return bld.add(ir.Blender(BT.ADD, limit, m, None, span=sp))
        if func == "abs":       # x - 2 min(x, 0)
            m = bld.add(ir.Clamp(True, 0.0, 0.0, 0.0, v["x"], span=sp))
            twice = bld.add(ir.Matrix(_diagonal((2.0, 2.0, 2.0)), m, span=sp))
            return bld.add(ir.Blender(BT.SUBTRACT, v["x"], twice, None, span=sp))
        if func == "saturate":
            lo = bld.add(ir.Clamp(True, 1.0, 1.0, 1.0, v["x"], span=sp))
            return bld.add(ir.Clamp(False, 0.0, 0.0, 0.0, lo, span=sp))
        if func == "remap":
            scale, offset = _remap_affine(v["from_low"], v["from_high"], v["to_low"], v["to_high"])
            scaled = bld.add(ir.Matrix(_diagonal(scale), v["x"], span=sp))
            if offset == (0.0, 0.0, 0.0):
                return scaled
            shift = bld.add(ir.Color(*offset, span=sp))
            return bld.add(ir.Blender(BT.ADD, scaled, shift, None, span=sp))
        if func == "pow" and v["exponent"] in (1.0, 2.0, 3.0, 4.0):
            x = v["x"]
            if v["exponent"] == 1.0:
                return x
            sq = bld.add(ir.Blender(BT.MULTIPLY, x, x, None, span=sp))
            if v["exponent"] == 3.0:
                return bld.add(ir.Blender(BT.MULTIPLY, sq, x, None, span=sp))
            if v["exponent"] == 4.0:
                return bld.add(ir.Blender(BT.MULTIPLY, sq, sq, None, span=sp))
            return sq
        if func in RAMP_LOWERED:
            return self.ramp_lowered(func, v, sp, bld)
        if func == "clamp":
            lo = bld.add(ir.Clamp(True, *v["high"], v["data"], span=sp))
            return bld.add(ir.Clamp(False, *v["low"], lo, span=sp))
        if func == "matrix":
            return bld.add(ir.Matrix(v["matrix"], v["data"], span=sp))
        if func == "ramp":
            return bld.add(ir.Ramp(ir.RampType(v["type"]), ir.RampChannel(v["channel"]), v["mapping"],
                                   points, span=sp))
        if func == "animation":
            return bld.add(ir.Animation(v["label"], span=sp))
        if func == "alternative":
            return bld.add(ir.Alternative(v["a"], v["b"], span=sp))
        raise AssertionError(func)

    def ramp_lowered(self, func: str, v: dict, sp: Span, bld: Builder) -> int:
        """A call that lowers to ramps: in a constant, its exact value; in the
        graph, a placeholder ramp that matc.frontend.approximate resolves."""
        x = v["x"]
        consts = _call_constants(func, v)
        if bld.scratch:
            value = _constant_of(bld.fragments, x)
            if value is not None:
                return bld.add(ir.Color(*approximate.exact_value(func, consts, value), span=sp))
        i = bld.add(ir.Ramp(ir.RampType.LINEAR, ir.RampChannel.RED, x, (), span=sp))
        if not bld.scratch:
            self.pending.append(Pending(i, func, consts, sp))
        return i

    def constants_fit(self, func: str, v: dict, e: A.Call) -> bool:
        """Whether a call's constants are ones it can lower (E107 where not)."""
        def bad(message):
            self.error("E107", message, e.span)
            return False
        if func == "remap" and any(a == b for a, b in zip(v["from_low"], v["from_high"])):
            return bad("remap()'s from_low and from_high must differ in every channel")
        if func == "remap" and not all(map(math.isfinite, sum(_remap_affine(
                v["from_low"], v["from_high"], v["to_low"], v["to_high"]), ()))):
            return bad("remap()'s scale, (to_high - to_low) / (from_high - from_low), and its offset must be "
                       "finite numbers in every channel")
        if func == "mod" and any(y == 0.0 or not math.isfinite(y) for y in v["y"]):
            return bad("mod()'s y must be a finite constant other than 0 in every channel")
        if func == "smoothstep" and any(a == b for a, b in zip(v["edge0"], v["edge1"])):
            return bad("smoothstep()'s edge0 and edge1 must differ in every channel")
        for name in ("edge", "edge0", "edge1", "exponent"):
            vals = v.get(name)
            vals = (vals,) if isinstance(vals, float) else vals
            if vals is not None and not all(math.isfinite(c) for c in vals):
                return bad(f"{func}()'s {name} must be finite")
        return True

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

    def expand(self, fn: A.FnDecl, e: A.Call, env: Env, bld: Builder):
        if fn.name in env.calls:
            chain = " -> ".join(env.calls[env.calls.index(fn.name):] + (fn.name,))
            self.fail("E108", f"function '{fn.name}' calls itself ({chain}); functions expand inline",
                      e.func_span, [Note(f"'{fn.name}' is defined here", fn.name_span)])
        if e.block is not None:
            self.fail("E107", f"function '{fn.name}' takes no {{ ... }} block", e.span)
        origin = self.scope.fn_origin.get(fn.name)
        if origin:
            self.scope.used_imports.add(origin)
        params = tuple(Param(n, "frag") for n, _ in fn.params)
        args, bound = self.bind_args(f"function '{fn.name}'", params, e.args, e.span, self.recovers(env))
        if not bound:
            raise _Fail()
        thunks = {n: Thunk(args[n], env) for n, _ in fn.params}
        first_new = bld.next_id
        root = yield (fn.body, Env(thunks, env.calls + (fn.name,)), bld)
        if root is not None and root >= first_new:
            # The fragment the call produces is reported at the call, not in the body.
            import dataclasses
            bld.fragments[root] = dataclasses.replace(bld.fragments[root], span=e.span)
        return root

    def bind_args(self, what: str, params: tuple, args: list, span: Span, recover: bool = True):
        """Match positional and keyword arguments to parameters: (name ->
        expression, whether all matched).  With ``recover``, every mismatch is
        reported and the arguments that did match are returned (a missing one
        is left out); without, the first raises _Fail."""
        by_name = {}
        for p in params:
            by_name[p.name] = p
            for a in p.aliases:
                by_name[a] = p
        out: dict = {}
        ok = True

        def bad(message, where, fix=None):
            nonlocal ok
            if not recover:
                self.fail("E107", message, where, replacement=fix)
            self.error("E107", message, where, replacement=fix)
            ok = False

        positional = True
        for i, a in enumerate(args):
            if a.keyword is None:
                if not positional:
                    bad(f"positional argument after a keyword argument in {what}", a.span)
                    continue
                if i >= len(params):
                    bad(f"{what} takes at most {len(params)} argument"
                        f"{'s' if len(params) != 1 else ''}, got {len(args)}", a.span)
                    break
                p = params[i]
            else:
                positional = False
                p = by_name.get(a.keyword)
                if p is None:
                    hint, fix = _suggest(a.keyword, list(by_name), a.keyword_span)
                    bad(f"{what} has no parameter '{a.keyword}'{hint}", a.keyword_span or a.span, fix)
                    continue
            if p.name in out:
                bad(f"{what} got '{p.name}' twice", a.span)
                continue
            out[p.name] = a.value
        dropped = not ok      # an argument that did not match may be the missing one
        for p in params:
            if p.name not in out:
                if p.default is REQUIRED:
                    if not dropped:
                        bad(f"{what} needs '{p.name}'", span)
                    continue
                out[p.name] = _DEFAULT if p.kind != "frag" or p.default is not None else None
        return out, ok

    def arg_value(self, p: Param, e, env: Env, bld: Builder, call: A.Call):
        if e is _DEFAULT:
            if p.kind.startswith("enum:"):
                return ENUM_WORDS[p.kind[5:]][p.default]
            return p.default
        if e is None:
            return None
        k = p.kind
        what = f"'{p.name}' of {call.func}()"
        if k == "frag":
            return (yield (e, env, bld))
        if k == "sig":
            if bld.scratch:
                return ("const", (yield from self.constant(e, env, what)))
            # A constant if it is one: tried quietly, and lowered as a signal where not.
            mark, uses = len(self.diags), dict(self.uses)
            try:
                return ("const", (yield from self.constant(e, env, what)))
            except _Fail:
                if self.too_big:
                    raise
                del self.diags[mark:]
                self.uses = uses
            return ("frag", (yield (e, env, bld)))
        if k == "const":
            return (yield from self.constant(e, env, what))
        if k == "num":
            return (yield from self.const_number(e, env, what))
        if k == "str":
            e = _unparen(e)
            if not isinstance(e, A.String):
                self.fail("E107", f"{what} must be a string such as \"map_u\"", e.span)
            return e.value
        if k == "hex":
            e = _unparen(e)
            if not isinstance(e, A.HexColor):
                self.fail("E107", f"{what} must be a #rrggbb literal", e.span)
            return hex_as_linear(e.text[1:])
        if k == "bool":
            w = _word(e)
            if w not in ("true", "false"):
                self.fail("E107", f"{what} must be true or false", e.span)
            return w == "true"
        if k == "node":
            e = _unparen(e)
            if _word(e) == "none":
                return None
            if isinstance(e, A.Number) and 0 <= e.value < ir.NO_NODE and e.value == int(e.value) \
                    and "." not in e.text and "e" not in e.text.lower():
                return int(e.value)
            self.fail("E107", f"{what} must be a node id (an integer from 0 to {ir.NO_NODE - 1}) or none", e.span)
        if k.startswith("enum:"):
            words = ENUM_WORDS[k[5:]]
            w = _word(e)
            if w not in words:
                hint, fix = _suggest(w or "", list(words), _unparen(e).span if w is not None else None)
                self.fail("E111", f"{what} must be one of {', '.join(words)}{hint}", e.span, replacement=fix)
            return words[w]
        if k == "list16":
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
        raise AssertionError(k)

    # ------------------------------------------------------------------ constants
    def constant(self, e: A.Expr, env: Env, what: str):
        """Evaluate ``e`` at compile time, with the run-time semantics."""
        e0 = _unparen(e)
        if isinstance(e0, A.Number):
            v = self.number(e0)
            return (v, v, v)
        if isinstance(e0, A.HexColor):
            return e0.rgb
        scratch = Builder(scratch=True, on_full=self.too_many)
        root = yield (e, env, scratch)
        values: dict[int, tuple] = {}
        frags = scratch.fragments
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

    def const_number(self, e: A.Expr, env: Env, what: str):
        r, g, b = yield from self.constant(e, env, what)
        if ir.fragment_key(ir.Color(r, r, r)) != ir.fragment_key(ir.Color(r, g, b)):
            self.fail("E107", f"{what} must be a single number, not a colour", e.span)
        return r


_DEFAULT = object()
_LOOP = object()


def _neutral(p: Param):
    """A value for parameter ``p`` that no check objects to, where its
    argument failed or is missing (its error is reported)."""
    if p.kind.startswith("enum:"):
        words = ENUM_WORDS[p.kind[5:]]
        return words[p.default] if p.default is not REQUIRED else next(iter(words.values()))
    if p.default is not REQUIRED and p.default is not None:
        return p.default
    return {"num": 0.0, "const": (0.0, 0.0, 0.0), "hex": (0.0, 0.0, 0.0), "str": "", "bool": True, "node": 0,
            "list16": ir.IDENTITY16, "sig": ("const", (0.0, 0.0, 0.0))}.get(p.kind)


def _diagonal(d: tuple) -> tuple:
    return (d[0], 0.0, 0.0, 0.0, 0.0, d[1], 0.0, 0.0, 0.0, 0.0, d[2], 0.0, 0.0, 0.0, 0.0, 1.0)


def _remap_affine(a: tuple, b: tuple, c: tuple, d: tuple) -> tuple:
    """(scale, offset) per channel of x -> c + (x - a) (d - c) / (b - a); a
    channel whose a == b (reported) scales by 0."""
    scale = tuple((dd - cc) / (bb - aa) if bb != aa else 0.0 for aa, bb, cc, dd in zip(a, b, c, d))
    return scale, tuple(cc - aa * s for aa, cc, s in zip(a, c, scale))


def _call_constants(func: str, v: dict) -> tuple:
    """Per channel, the constants a ramp-lowered call's curve takes."""
    if func in ("pow",):
        return ((v["exponent"],),) * 3
    if func == "mod":
        return tuple((y,) for y in v["y"])
    if func == "step":
        return tuple((e,) for e in v["edge"])
    if func == "smoothstep":
        return tuple(zip(v["edge0"], v["edge1"]))
    return ((),) * 3


def _constant_of(frags: dict, root: int):
    """The value of ``root`` in a scratch graph where all it reads is constant, else None."""
    values: dict = {}
    order = dependencies_first([root] if root in frags else [],
                               lambda i: [r for r in ir.links(frags[i]) if r in frags])
    for i in order:
        val = constant_value(frags[i], values)
        if val is None:
            return None
        values[i] = val
    return values.get(root)


def _renamed(f: ir.Fragment, name: str) -> ir.Fragment:
    import dataclasses
    return dataclasses.replace(f, name=name)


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
