"""Runs every case of tests/fixtures/passes/*.txt: an input graph, then what
each named stage makes of it.  Adding a case is adding lines; the format is
described in tests/fixtures/passes/README.md.

``MATC_UPDATE_FIXTURES=1 python -m pytest tests/test_fixtures.py`` rewrites the
expectations (and puts graph inputs in the printer's canonical layout) from
what the code does now: review the diff by eye before committing it.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from ir_text import parse_material
from matc.diagnostics import has_errors
from matc.frontend.loader import load_source
from matc.ir.printer import format_material
from matc.passes import detect_cycles, fold_constants, merge_identical, prune_dead, run_pipeline, validate
from matc.passes.fold import fold_constants_counted
from matc.passes.ranges import value_ranges

FIXTURES = Path(__file__).parent / "fixtures" / "passes"
UPDATE = bool(os.environ.get("MATC_UPDATE_FIXTURES"))
SOURCE_NAME = "t.mat"            # the file name a .mat input's spans carry
_CASE = re.compile(r"=== ?(.*)$")
_STAGE = re.compile(r"--- (\S.*)$")


@dataclass(frozen=True)
class Section:
    head: str           # the marker's words ('fold prune'), or '' for the input
    line: int           # 1-based line of the first text line
    text: str           # without trailing blank lines, ending with "\n" unless empty


@dataclass(frozen=True)
class Case:
    path: Path
    index: int          # which case of its file, from 0
    line: int           # the line of its === marker
    title: str
    input: Section
    stages: tuple[Section, ...]


def _section(head, line, lines) -> Section:
    while lines and not lines[-1].strip():
        lines.pop()
    return Section(head, line, "".join(x + "\n" for x in lines))


def read_cases(path: Path) -> list[Case]:
    """The cases of one fixture file (lines before the first === are its notes)."""
    cases, current = [], None
    for n, raw in enumerate(path.read_text(encoding="utf-8").split("\n"), 1):
        case, stage = _CASE.match(raw), _STAGE.match(raw)
        if case:
            current = {"line": n, "title": case[1].strip(), "sections": [("", n + 1, [])]}
            cases.append(current)
        elif current is None:
            continue
        elif stage:
            current["sections"].append((stage[1].strip(), n + 1, []))
        else:
            current["sections"][-1][2].append(raw)
    out = []
    for i, c in enumerate(cases):
        sections = [_section(*s) for s in c["sections"]]
        out.append(Case(path, i, c["line"], c["title"], sections[0], tuple(sections[1:])))
    return out


def _show_diagnostics(diags) -> str:
    lines = []
    for d in diags:
        lines.append(f"{d.code} {d.span or '-'}: {d.message}")
        lines += [f"  note {n.span or '-'}: {n.message}" for n in d.notes]
    return "".join(x + "\n" for x in lines)


def _input(case: Case):
    """(materials, the text the lower stage shows, whether it has errors) of the
    case's input: a printout (it starts ``material NAME`` with no brace, and
    ``lower`` shows None) or matc source."""
    text = case.input.text
    first = text.split("\n", 1)[0]
    if first.startswith("material ") and "{" not in first:
        return [parse_material(text)], None, False
    loaded = load_source(text, SOURCE_NAME)
    errors = has_errors(loaded.diagnostics)
    shown = _show_diagnostics(loaded.diagnostics)
    if not errors:
        shown += "\n".join(format_material(m) for m in loaded.materials)
    return loaded.materials, shown or "ok\n", errors


def _fold_stats(m):
    _, stats = fold_constants_counted(m)
    return f"{stats.constants} constants, {stats.identities} identities, {stats.clamps} clamp chains\n"


TRANSFORMS = {"prune": prune_dead, "fold": fold_constants, "merge": merge_identical}
CHECKS = {"validate": validate, "cycles": detect_cycles}


def _graph(out, m) -> str:
    """The printout of ``out``, which a stage made of ``m``: '(unchanged)' where
    it is the very material (the pipeline only marks it checked: the same
    fragments object), '(as input)' where it prints the same."""
    if out is m or (out.fragments is m.fragments and out.bindings is m.bindings):
        return "(unchanged)\n"
    text = format_material(out)
    return "(as input)\n" if text == format_material(m) else text


def _pipeline(m, optimise):
    out, diags = run_pipeline(m, optimise=optimise)
    return _show_diagnostics(diags) + ("" if has_errors(diags) else _graph(out, m))


def run_stage(head: str, materials) -> str:
    """What one ``--- head`` section shows for ``materials``.

    ``lower`` (source input only) shows the front end's diagnostics and graph;
    ``validate`` / ``cycles`` the check's diagnostics ('ok' for none);
    ``pipeline`` / ``pipeline -O0`` run_pipeline's diagnostics, then its graph
    if no error stopped it; ``fold-stats`` what fold_constants_counted counted;
    ``ranges`` the printout with each fragment's value range (matc.passes.ranges);
    any other words name transforms run in turn.  A graph a stage leaves shows
    as its printout, '(unchanged)' where it is the very material given, or
    '(as input)' where it is a new material that prints the same."""
    words = head.split()
    shown = []
    for m in materials:
        if words[0] in CHECKS and len(words) == 1:
            shown.append(_show_diagnostics(CHECKS[words[0]](m)) or "ok\n")
        elif words[0] == "pipeline":
            shown.append(_pipeline(m, optimise=words[1:] != ["-O0"]))
        elif words == ["fold-stats"]:
            shown.append(_fold_stats(m))
        elif words == ["ranges"]:
            shown.append(format_material(m, value_ranges(m.fragments)))
        else:
            out = m
            for w in words:
                out = TRANSFORMS[w](out)
            shown.append(_graph(out, m))
    return "\n".join(shown)


def _all_cases():
    for path in sorted(FIXTURES.glob("*.txt")):
        for case in read_cases(path):
            yield pytest.param(case, id=f"{path.name}:{case.line}")


def _rewrite(case: Case, got: dict) -> None:
    """Write ``got`` (line of a section -> its new text) into the case's file."""
    lines = case.path.read_text(encoding="utf-8").split("\n")
    fresh = read_cases(case.path)[case.index]          # line numbers as the file is now
    sections = [fresh.input] + list(fresh.stages)
    old = [case.input] + list(case.stages)
    for new_s, old_s in reversed(list(zip(sections, old))):
        if old_s.line in got:
            end = new_s.line - 1 + len(new_s.text.splitlines())
            lines[new_s.line - 1:end] = got[old_s.line].rstrip("\n").split("\n") if got[old_s.line] else []
    case.path.write_text("\n".join(lines), encoding="utf-8")


@pytest.mark.parametrize("case", list(_all_cases()))
def test_case(case: Case):
    materials, lowered, errors = _input(case)
    wrong = {}
    if lowered is None:
        canonical = format_material(materials[0])
        if canonical != case.input.text:
            wrong[case.input.line] = canonical      # a graph input is written as the printer writes it
    if errors:
        assert [s.head for s in case.stages] == ["lower"], f"{case.title}: the input has errors"
    for stage in case.stages:
        got = lowered if stage.head == "lower" else run_stage(stage.head, materials)
        assert got is not None, f"{case.title}: 'lower' needs a source input"
        if got != stage.text:
            wrong[stage.line] = got
    if wrong and UPDATE:
        _rewrite(case, wrong)
        return
    for line, got in wrong.items():
        expected = next(s.text for s in (case.input, *case.stages) if s.line == line)
        assert got == expected, f"{case.path.name}:{line} ({case.title})"
