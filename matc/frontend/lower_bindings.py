"""Bindings as declarations: a reference to a binding lowers to a placeholder
id (negative) that is resolved once every binding is lowered, so bindings
come in any order and may form cycles; where a constant is wanted, a binding
is copied into the scratch graph instead.  Once the graph is whole, the
placeholders are replaced and Material.failed is worked out."""
from __future__ import annotations

import bisect
from typing import Optional

from matc.ir import fragments as ir
from matc.diagnostics import Note
from matc.passes.cycles import cycle_diagnostic
from matc.frontend import ast as A
from matc.frontend.lower_types import Builder, Env, _Fail

#: _follow's answer for a placeholder whose aliases lead back to it
_LOOP = object()


class BindingLowering:
    """The binding half of MaterialLowering (mixed into it): what it keeps
    per binding is set up in MaterialLowering.__init__ -- ``bindings``,
    ``placeholder``, ``resolved``, ``state``, ``expanding``, ``uses``,
    ``refs_at`` -- and read here."""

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
        # relink gives the fragment itself where no link is a placeholder (the
        # only negative ids), without a list of its links made to ask first
        return {i: ir.relink(f, mapping) for i, f in self.main.fragments.items()}

    def failed(self, frags: dict) -> frozenset:
        """Material.failed: the stand-ins, what failed expressions made before
        they failed (fragments no output or binding reaches) and the bindings
        they named, so that lint does not call what they used dead."""
        if not self.failed_from:        # no failed expression: every fragment is in todo, so live
            return frozenset(self.stand_ins)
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


def _renamed(f: ir.Fragment, name: str) -> ir.Fragment:
    return ir.replaced(f, name=name)
