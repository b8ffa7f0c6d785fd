"""Calls: a function expands inline (each argument a Thunk, lowered at most
once per call, the first time the body uses it); a built-in's arguments are
matched to its parameters, lowered or evaluated by their kind, and handed to
matc.frontend.lower_builtins for the fragment the call makes."""
from __future__ import annotations


from matc.ir import fragments as ir
from matc.diagnostics import Note
from matc.srgb import hex_as_linear
from matc.ir.fragments import Span
from matc.frontend import ast as A
from matc.frontend.builtins import BUILTINS, ENUM_WORDS, REQUIRED, Param
from matc.frontend.lower_builtins import constants_problem, make_builtin, neutral_value
from matc.frontend.lower_types import _DEFAULT, Builder, Env, Thunk, _Fail, _suggest, _unparen, _word


#: the built-ins with a string parameter (a layer name, a label): the others
#: have no field span to keep
_WITH_STRINGS = frozenset(b.name for b in BUILTINS.values() if any(p.kind == "str" for p in b.params))


#: id of a parameter tuple -> (the tuple, its names and aliases -> Param):
#: made once for each built-in's, output's and function's (kept by its
#: scope), not at each of its calls
_BY_NAME: dict = {}
_BY_NAME_MOST = 4096


def _by_name(params: tuple) -> dict:
    got = _BY_NAME.get(id(params))
    if got is None or got[0] is not params:    # (the tuple is kept in the entry: its id is not reused meanwhile)
        names = {}
        for p in params:
            names[p.name] = p
            for a in p.aliases:
                names[a] = p
        if len(_BY_NAME) >= _BY_NAME_MOST:
            _BY_NAME.clear()
        got = _BY_NAME[id(params)] = (params, names)
    return got[1]


class CallLowering:
    """The call-lowering part of MaterialLowering (mixed into it)."""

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
            i = make_builtin(e.func, v, points, e.span, bld, self.pending)
            if bld is self.main and b.name in _WITH_STRINGS:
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
                v[p.name] = self.stand_in(e.span, failed_from.get(p.name)) if p.kind == "frag" else neutral_value(p)
        i = make_builtin(e.func, v, points or (ir.RampPoint(0.0, 0.0, 0.0, 0.0),), e.span, bld, self.pending)
        self.stand_ins.add(i)
        return i

    def constants_fit(self, func: str, v: dict, e: A.Call) -> bool:
        """Whether a call's constants are ones it can lower (E107 where not)."""
        problem = constants_problem(func, v)
        if problem is not None:
            self.error("E107", problem, e.span)
        return problem is None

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
        params = self.scope.fn_params.get(fn)
        if params is None:      # made once per function and module, not at every call
            params = self.scope.fn_params[fn] = tuple(Param(n, "frag") for n, _ in fn.params)
        args, bound = self.bind_args(f"function '{fn.name}'", params, e.args, e.span, self.recovers(env))
        if not bound:
            raise _Fail()
        thunks = {n: Thunk(args[n], env) for n, _ in fn.params}
        first_new = bld.next_id
        root = yield (fn.body, Env(thunks, env.calls + (fn.name,)), bld)
        if root is not None and root >= first_new:
            # The fragment the call produces is reported at the call, not in the body.
            bld.fragments[root] = ir.replaced(bld.fragments[root], span=e.span)
        return root

    def bind_args(self, what: str, params: tuple, args: list, span: Span, recover: bool = True):
        """Match positional and keyword arguments to parameters: (name ->
        expression, whether all matched).  With ``recover``, every mismatch is
        reported and the arguments that did match are returned (a missing one
        is left out); without, the first raises _Fail."""
        by_name = None          # made at the first keyword: most calls have none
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
                if by_name is None:
                    by_name = _by_name(params)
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
        """A built-in's argument as its parameter's kind wants it: a fragment
        id, a constant, a number, a matrix, or a literal (see literal_arg)."""
        if e is _DEFAULT:
            if p.kind.startswith("enum:"):
                return ENUM_WORDS[p.kind[5:]][p.default]
            return p.default
        if e is None:
            return None
        k = p.kind
        if k == "frag":
            return (yield (e, env, bld))
        what = f"'{p.name}' of {call.func}()"      # what the messages call it (not for a fragment's)
        if k == "sig":
            return (yield from self.signal_arg(e, env, bld, what))
        if k == "const":
            return (yield from self.constant(e, env, what))
        if k == "num":
            return (yield from self.const_number(e, env, what))
        if k == "list16":
            return (yield from self.matrix_entries(e, env, what))
        return self.literal_arg(k, e, what)

    def signal_arg(self, e, env: Env, bld: Builder, what: str):
        """("const", value) where ``e`` is a constant, else ("frag", its fragment id)."""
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

    def literal_arg(self, k: str, e, what: str):
        """An argument written as a literal or a word, never lowered: a
        string, a #rrggbb, true/false, a node id or an enumeration word."""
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
        raise AssertionError(k)
