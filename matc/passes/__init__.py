"""The passes over a material's fragment graph, and the one order they run in.

Checks come first and all of them run, so one compile reports dangling links and
cycles together; transforms assume a graph the checks passed (acyclic, every
link landing), and the pipeline stops before them on any error.

Why this order:

* prune before fold: folding dead code is wasted work.
* fold before merge: folding turns different-looking constant subgraphs into
  equal colors and bypasses identities, which exposes duplicates; merging first
  would find fewer.  Merging never creates anything to fold (fold decisions
  depend on values and fragment types, which merging keeps).
* prune between fold and merge: fold leaves the fragments it bypassed and the
  inputs of what it folded unlinked; without this prune, merge could keep such
  an orphan as a group's first member.  Merge itself orphans nothing (a
  dropped duplicate's inputs are the kept copy's inputs), so no prune is needed
  after it, and the whole pipeline is idempotent.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Literal, Optional

from matc.diagnostics import Diagnostic, has_errors
from matc.ir.fragments import Material
from matc.ir.graph import Shape, shape_of
from matc.passes.cycles import detect_cycles
from matc.passes.fold import fold_constants
from matc.passes.merge import merge_identical
from matc.passes.prune import prune_dead
from matc.passes.validate import representable, validate


@dataclass(frozen=True)
class Pass:
    """One pass of the pipeline."""
    name: str
    run: Callable
    kind: Literal["check", "transform"]
    optimisation: bool      # skipped at -O0
    #: a check that takes the graph's shape (shape=, matc.ir.graph.Shape)
    shaped: bool = False


PIPELINE: tuple[Pass, ...] = (
    Pass("validate", validate, "check", False),
    Pass("detect-cycles", detect_cycles, "check", False, shaped=True),
    Pass("prune", prune_dead, "transform", True),
    Pass("fold", fold_constants, "transform", True),
    Pass("prune", prune_dead, "transform", True),
    Pass("merge", merge_identical, "transform", True),
)


def run_pipeline(material: Material, *, optimise: bool = True,
                 on_pass: Optional[Callable[[str, Material], None]] = None, shape: Optional[Shape] = None
                 ) -> tuple[Material, list[Diagnostic]]:
    """Run PIPELINE over ``material``: every check, then (if no check reported an
    error, and ``optimise``) every transform.  ``on_pass(name, material)`` is
    called after each pass that ran, with the material as that pass left it
    (checks leave it unchanged).  Returns the final material and the checks'
    diagnostics; on errors, the material is the one passed in, else it is
    marked ``checked``.  ``shape``: the material's (matc.ir.graph.shape_of),
    where the caller has it, for the checks that walk it."""
    diagnostics = run_checks(material, on_pass=on_pass, shape=shape)
    if has_errors(diagnostics):
        return material, diagnostics
    material = dataclasses.replace(material, checked=True)
    for p in PIPELINE:
        if p.kind != "transform" or (p.optimisation and not optimise):
            continue
        material = p.run(material)
        if on_pass is not None:
            on_pass(p.name, material)
    return material, diagnostics


def run_checks(material: Material, *, on_pass: Optional[Callable[[str, Material], None]] = None,
               shape: Optional[Shape] = None) -> list[Diagnostic]:
    """The diagnostics of every check of PIPELINE over ``material``, as
    run_pipeline runs them (``on_pass``, ``shape``: see there)."""
    diagnostics: list[Diagnostic] = []
    for p in PIPELINE:
        if p.kind != "check":
            continue
        diagnostics.extend(p.run(material, shape=shape) if p.shaped else p.run(material))
        if on_pass is not None:
            on_pass(p.name, material)
    return diagnostics


def graph_findings(material: Material, context=None) -> list[Diagnostic]:
    """What lint reports about one material's graph: the errors of every check
    (validation, cycles, representability) and the lint rules' warnings
    (``context``: the bake context the value ranges assume; None: the
    default).  matc lint and matc import both report exactly this."""
    from matc.passes.lint import lint_material
    shape = shape_of(material)      # for the cycle check, the ranges and lint: made once
    found = run_checks(material, shape=shape)     # run_pipeline's checks, without a checked copy to drop
    # Warnings come with errors: lint says nothing about what stands in for a
    # failed expression (Material.stand_ins), so what it reports is
    # independent of the errors.
    return found + lint_material(material, context, shape)


def writable_problems(material: Material) -> list[Diagnostic]:
    """Why a back-end cannot write ``material`` (empty: it can): nothing for a
    material the pipeline checked; else the checker's verdict on what can be
    written at all (validate.representable) and the cycle check."""
    if material.checked:
        return []
    return representable(material) + detect_cycles(material)


def needed_fragments(material: Material, root: int, reads) -> list[int]:
    """What ``root`` needs, each fragment after the ones it reads, for the
    evaluator and the GLSL writer: ``reads(fragment, fid)`` gives the links
    its value depends on (a fade's control, an alternative's chosen path).
    Both run any graph they are given (a float32 bake of a ramp at -inf that
    no wire could carry, for one), so only what makes a graph impossible to
    evaluate is refused, with the checker's own diagnostics: a link to
    nothing or to an output (validate.representable) and a cycle."""
    from matc.diagnostics import MatcError, diag
    from matc.ir.fragments import Output
    from matc.ir.graph import CycleError, dependencies_first
    frags = material.fragments

    def inputs(fid):
        frag = frags.get(fid)
        if frag is None or isinstance(frag, Output):      # a link to nothing, or to an output
            raise MatcError([d for d in representable(material) if d.code in ("E206", "E211")]
                            or [diag("E206" if frag is None else "E211", f"a link to fragment {fid}, "
                                     + ("which does not exist" if frag is None else "an output"))])
        return reads(frag, fid)

    try:
        return dependencies_first([root], inputs)
    except CycleError:
        raise MatcError(detect_cycles(material)) from None


__all__ = ["PIPELINE", "Pass", "run_pipeline", "validate", "detect_cycles", "prune_dead",
           "fold_constants", "merge_identical", "writable_problems", "needed_fragments"]
