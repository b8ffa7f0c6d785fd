"""The library behind the command line: inputs -> checked, optimised graphs
-> back-end output.  The CLI is a thin layer over these functions."""
from __future__ import annotations

import dataclasses
import os

from dataclasses import dataclass, field
from typing import Optional, Sequence

from matc.system.deep import run_deep
from matc.diagnostics import Diagnostic, Severity, dedupe, diag, has_errors
from matc.system.inputs import Source, read_input
from matc.ir.fragments import Material, Program

TARGETS = ("bytes", "json")


@dataclass
class CompileResult:
    """What compiling some inputs gave."""
    program: Optional[Program]          # None when there were errors
    diagnostics: list = field(default_factory=list)
    ir_dumps: list = field(default_factory=list)   # (material, pass, text) for --emit ir


def _sorted(diags):
    return sorted(diags, key=Diagnostic.sort_key)


def as_error(d: Diagnostic) -> Diagnostic:
    """A warning made an error (compile -W error); anything else as it is."""
    return dataclasses.replace(d, severity=Severity.ERROR) if d.level == Severity.WARNING else d


def _select(materials, names: Optional[Sequence[str]], where: str, diags: list):
    if not names:
        return materials
    have = {m.name: m for m in materials}
    out = []
    for n in names:
        if n in have:
            out.append(have[n])
        else:
            diags.append(diag("E901", f"{where} has no material '{n}' (it has: "
                                      f"{', '.join(have) or 'none'})"))
    return out


def _scene(scene, diags: list):
    """A Scene from a Scene or a scene file path (errors into ``diags``)."""
    if scene is None or not isinstance(scene, str):
        return scene
    from matc.diagnostics import MatcError
    from matc.readers.scene import load_scene
    try:
        return load_scene(scene)
    except MatcError as e:
        diags.extend(e.diagnostics)
        return None


def _apply_scene(m: Material, scene, diags: list) -> Material:
    if scene is None:
        return m
    from matc.readers.scene import apply_scene
    m, sd = apply_scene(m, scene)
    diags.extend(sd)
    return m


def _compile(paths, optimise, emit_ir, kind, materials_wanted, scene=None,
             warnings_as_errors=False) -> CompileResult:
    from matc.passes import PIPELINE, run_pipeline
    from matc.passes.lint import lint_material
    from matc.ir.printer import format_material

    checks = {p.name for p in PIPELINE if p.kind == "check"}

    diags: list[Diagnostic] = []
    scene = _scene(scene, diags)
    dumps: list = []
    out: list[Material] = []
    for p in paths:
        inp = read_input(p, kind)
        diags += inp.diagnostics
        for m in _select(inp.materials, materials_wanted, inp.path, diags):
            m = _apply_scene(m, scene, diags)
            if emit_ir:
                dumps.append((m.name, "input", format_material(m)))

            def on_pass(name, mat, _m=m):
                # Checks leave the graph as it was: print it after transforms only.
                if emit_ir and name not in checks:
                    dumps.append((_m.name, name, format_material(mat)))

            m2, pd = run_pipeline(m, optimise=optimise, on_pass=on_pass)
            diags += pd + lint_material(m)      # warnings, as lint reports them
            out.append(m2)
    diags = dedupe(diags)
    if warnings_as_errors:
        diags = [as_error(d) for d in diags]
    ok = not has_errors(diags)
    source = (os.fspath(paths[0]) if not isinstance(paths[0], Source) else paths[0].name) if paths else None
    return CompileResult(Program(tuple(out), source) if ok else None,
                         _sorted(diags), dumps)


def compile_paths(paths: Sequence[str], *, optimise: bool = True, emit_ir: bool = False,
                  kind: Optional[str] = None, materials: Optional[Sequence[str]] = None,
                  scene=None, warnings_as_errors: bool = False) -> CompileResult:
    """Read, check and optimise every material of ``paths`` ("-" is stdin; a
    matc.system.inputs.Source is text or bytes given directly), with lint's
    warnings among the diagnostics (``warnings_as_errors``: as errors, so
    nothing compiles while there are any).
    ``scene`` (a matc.readers.scene.Scene or a scene file path) first prunes each
    material to what that scene renders (matc.readers.scene.apply_scene)."""
    return run_deep(_compile, list(paths), optimise, emit_ir, kind, materials, scene, warnings_as_errors)


def _lint(paths, kind, scene=None) -> list[Diagnostic]:
    from matc.passes import run_pipeline
    from matc.passes.lint import lint_material

    diags: list[Diagnostic] = []
    scene = _scene(scene, diags)
    for p in paths:
        inp = read_input(p, kind)
        diags += inp.diagnostics
        for m in inp.materials:
            m = _apply_scene(m, scene, diags)
            _, pd = run_pipeline(m, optimise=False)
            # Warnings come with errors: lint says nothing about what stands in
            # for a failed expression (Material.stand_ins), so what it reports
            # is independent of the errors.
            diags += pd + lint_material(m)
    return _sorted(dedupe(diags))



PARALLEL_LINT_MIN_FILES = 32   # below this, forking costs more than it saves


def _lint_chunk(args):
    paths, kind, scene = args
    return run_deep(_lint, list(paths), kind, scene)


def _lint_parallel(paths, kind, scene, workers) -> Optional[list[Diagnostic]]:
    """Lint many files on several cores (fork: the workers inherit the built
    parser).  None where that cannot be done here."""
    import multiprocessing
    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:
        return None
    chunks = [paths[i::workers] for i in range(workers)]
    try:
        with ctx.Pool(workers) as pool:
            parts = pool.map(_lint_chunk, [(c, kind, scene) for c in chunks])
    except (OSError, RuntimeError):
        return None
    return _sorted([d for part in parts for d in part])


def lint_paths(paths: Sequence[str], *, kind: Optional[str] = None, scene=None) -> list[Diagnostic]:
    """Every diagnostic for ``paths``: errors, then what is legal but suspicious
    (after ``scene``, as for compile_paths, when given).  Many files are linted
    on every core; the result is the same, in the same order."""
    paths = list(paths)
    workers = min(os.cpu_count() or 1, 8)
    if workers > 1 and len(paths) >= PARALLEL_LINT_MIN_FILES and "-" not in paths:
        got = _lint_parallel(paths, kind, scene, workers)
        if got is not None:
            return dedupe(got)
    return run_deep(_lint, paths, kind, scene)


def emit(program: Program, target: str, *, node_id: int = 0, create_node: bool = False,
         real64_order: str = "reference") -> bytes:
    """The program in a back-end's format."""
    if target == "bytes":
        from matc.backends.wire import encode_program
        return encode_program(program, node_id, create_node=create_node, real64_order=real64_order)
    if target == "json":
        from matc.backends.json_graph import to_json
        return to_json(program).encode("utf-8")
    raise ValueError(target)
