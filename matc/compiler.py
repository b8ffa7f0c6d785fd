"""The library behind the command line: inputs -> checked, optimised graphs
-> back-end output.  The CLI is a thin layer over these functions."""
from __future__ import annotations

import dataclasses
import os

from dataclasses import dataclass, field
from typing import Optional, Sequence

from matc.system.deep import run_deep
from matc.system.run_state import in_run
from matc.diagnostics import Diagnostic, Severity, dedupe, diag, has_errors
from matc.readers.dispatch import read_input
from matc.system.inputs import Source
from matc.ir.fragments import Material, Program

TARGETS = ("bytes", "json")


@dataclass
class CompileResult:
    """What compiling some inputs gave."""
    program: Optional[Program]          # None when there were errors
    diagnostics: list = field(default_factory=list)
    ir_dumps: list = field(default_factory=list)   # (material, pass, text) for --emit ir
    imports: tuple = ()             # real paths of every file the inputs' imports read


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


def _range_context(scene):
    """The bake context the value ranges assume (matc.passes.ranges): the
    scene's, or None (the default) without a scene."""
    return scene.context() if scene is not None else None


def _compile(paths, optimise, emit_ir, kind, materials_wanted, scene=None,
             warnings_as_errors=False, approx_error=None) -> CompileResult:
    from matc.passes import PIPELINE, run_pipeline
    from matc.passes.lint import lint_material
    from matc.ir.printer import format_material
    from matc.passes.ranges import value_ranges

    checks = {p.name for p in PIPELINE if p.kind == "check"}

    from matc.project.config import Configs, Overrides
    from matc.diagnostics import MatcError

    diags: list[Diagnostic] = []
    scene = _scene(scene, diags)
    context = _range_context(scene)
    dumps: list = []
    out: list[Material] = []
    imports: set = set()
    configs = Configs(Overrides(approx_error=approx_error))
    for p in paths:
        try:        # the configuration's import-path and approx-error hold for compile as for lint
            settings = configs.for_path(p)
        except MatcError as e:
            return CompileResult(None, _sorted(list(e.diagnostics)), dumps)
        inp = read_input(p, kind, import_path=settings.import_path, approx_error=settings.approx_error,
                         range_context=_range_context(scene))
        own = list(inp.diagnostics)        # this input's findings: shown as lint shows them
        imports.update(inp.imports)
        for m in _select(inp.materials, materials_wanted, inp.path, diags):
            m = _apply_scene(m, scene, own)

            def dump(mat):
                return format_material(mat, value_ranges(mat.fragments, context))
            if emit_ir:
                dumps.append((m.name, "input", dump(m)))

            shown = [m]             # the graph last printed

            def on_pass(name, mat, _m=m):
                # Checks leave the graph as it was: print it after transforms only,
                # and a transform that changed nothing in one line (the dump
                # stays proportional to what the passes did).
                if emit_ir and name not in checks:
                    same = mat is shown[0] or mat.fragments is shown[0].fragments
                    dumps.append((_m.name, name, "(unchanged)\n" if same else dump(mat)))
                    shown[0] = mat

            m2, pd = run_pipeline(m, optimise=optimise, on_pass=on_pass)
            own += pd + lint_material(m, context)      # warnings, as lint reports them
            out.append(m2)
        from matc.report import source_of
        diags += shown_by_settings(own, inp.path, source_of(inp.path) if inp.kind == "mat" else None,
                                   settings).diagnostics
    diags = dedupe(diags)
    if warnings_as_errors:
        diags = [as_error(d) for d in diags]
    ok = not has_errors(diags)
    source = (os.fspath(paths[0]) if not isinstance(paths[0], Source) else paths[0].name) if paths else None
    return CompileResult(Program(tuple(out), source) if ok else None,
                         _sorted(diags), dumps, tuple(sorted(imports)))


def shown_by_settings(diags, name: str, source: Optional[str], settings):
    """One input's findings as lint, compile and bake show them: less the
    warnings and notes its inline suppressions (``source``: its text, when it
    is matc source) and its settings (select, ignore, per-file-ignores) hide
    (a matc.project.config.Filtered).  Errors are always shown."""
    from matc.project.config import apply_settings
    if source is not None and "matc:" in source:      # only a source with a suppression needs them
        from matc.project.suppress import apply_suppressions
        diags = apply_suppressions(diags, source, name)
    return apply_settings(diags, name, settings)


@in_run
def compile_paths(paths: Sequence[str], *, optimise: bool = True, emit_ir: bool = False,
                  kind: Optional[str] = None, materials: Optional[Sequence[str]] = None,
                  scene=None, warnings_as_errors: bool = False,
                  approx_error: Optional[float] = None) -> CompileResult:
    """Read, check and optimise every material of ``paths`` ("-" is stdin; a
    matc.system.inputs.Source is text or bytes given directly), with lint's
    warnings among the diagnostics (``warnings_as_errors``: as errors, so
    nothing compiles while there are any).  ``approx_error``: the target error
    of built-ins lowered to ramps (None: the configuration's, default 1/1024).
    ``scene`` (a matc.readers.scene.Scene or a scene file path) first prunes each
    material to what that scene renders (matc.readers.scene.apply_scene)."""
    return run_deep(_compile, list(paths), optimise, emit_ir, kind, materials, scene, warnings_as_errors,
                    approx_error)


@dataclass(frozen=True)
class _Job:
    """One input to lint: what read_input takes, its bytes when already read."""
    path: object                        # a path, "-" or a Source
    data: Optional[bytes]
    import_path: tuple = ()
    approx_error: Optional[float] = None


def _lint(jobs, kind, scene=None) -> tuple[list, list]:
    """(the scene's diagnostics, each job's diagnostics before suppressions
    and settings)."""
    from matc.passes import graph_findings
    from matc.frontend import incremental

    common: list[Diagnostic] = []
    scene = _scene(scene, common)
    context = _range_context(scene)
    out = []
    for j in jobs:
        inp = read_input(j.path, kind, j.data, j.import_path, approx_error=j.approx_error,
                         range_context=_range_context(scene))
        diags = list(inp.diagnostics)
        for m in inp.materials:
            m = _apply_scene(m, scene, diags)
            # kept with the material's lowering while a session is active (matc.frontend.incremental)
            diags += incremental.findings(m, lambda m=m: graph_findings(m, context))
        out.append(dedupe(diags))
    return common, out


PARALLEL_LINT_MIN_FILES = 32   # below this, forking costs more than it saves
LINT_PARTS_PER_WORKER = 16   # parts of ~30 files on two cores: a process idle at the end waits ~20 ms, not ~75


def _lint_chunk(args):
    jobs, kind, scene = args
    return run_deep(_lint, list(jobs), kind, scene)


def _lint_parallel(jobs, kind, scene, workers) -> Optional[tuple[list, list]]:
    """Lint many files on ``workers`` cores: in forked processes, which
    inherit the built parser and the jobs (matc.system.forked).  None where
    that cannot be done here."""
    from matc.system.forked import can_fork, run_parts
    if not can_fork():
        return None
    _warm_up()
    # More parts than processes, taken as each is free: a process on a core
    # another process keeps busy lints fewer files instead of holding the
    # run up (each part reads the scene again: then one a process).
    n = workers * (LINT_PARTS_PER_WORKER if scene is None else 1)
    parts = run_parts(_lint_chunk, [(jobs[i::n], kind, scene) for i in range(n)], workers)
    if parts is None:
        return None
    out: list = [None] * len(jobs)
    for i, (_, got) in enumerate(parts):
        out[i::n] = got
    return parts[0][0], out


def _warm_up() -> None:
    """Lint a small text before forking: every worker inherits the front end's
    and the passes' modules, a parser and their tables instead of making its
    own (0.15 CPU s a worker; the same wall on idle cores, less on busy ones)."""
    from matc.frontend.loader import load_source
    from matc.passes import graph_findings
    for m in load_source("material m { output color(front: 1) }\n", "<warm-up>").materials:
        graph_findings(m)       # what it finds is dropped
    from matc.system.collector import freeze_loaded
    freeze_loaded()


def _lint_jobs(jobs, kind, scene) -> tuple[list, list, bool]:
    """(_lint's result, whether it ran in other processes)."""
    if not jobs and scene is None:
        return [], [], False        # every input came from the cache: nothing to parse, nothing to import
    workers = min(os.cpu_count() or 1, 8)
    if workers > 1 and len(jobs) >= PARALLEL_LINT_MIN_FILES and not any(j.path == "-" for j in jobs):
        got = _lint_parallel(jobs, kind, scene, workers)
        if got is not None:
            return *got, True
    return *run_deep(_lint, jobs, kind, scene), False


@dataclass
class LintResult:
    """Every diagnostic shown, and whether one reaches its file's fail-on."""
    diagnostics: list
    failing: bool
    files: int


def _pre_read(p, kind) -> Optional[bytes]:
    from matc.system.inputs import ReadError, read_limit, read_source
    try:
        return read_source(p, read_limit(kind))
    except ReadError:
        return None         # read_input reads it again and says why not


def _text_of(name: str, kind: Optional[str], data: Optional[bytes]) -> tuple[Optional[str], Optional[str]]:
    """(the kind an input is read as, its text when that is matc source or JSON)."""
    from matc.system.inputs import TEXT_KINDS, decode_text, sniff
    if data is None:
        return kind, None
    kind = kind or sniff(name, data)
    if kind not in TEXT_KINDS:
        return kind, None
    return kind, decode_text(data, name)[0]     # as read_input reads it: positions agree


def lint_paths(paths: Sequence, *, kind: Optional[str] = None, scene=None) -> list[Diagnostic]:
    """lint_inputs' diagnostics, with the configuration found for each file."""
    return lint_inputs(paths, kind=kind, scene=scene).diagnostics


@in_run
def lint_inputs(paths: Sequence, *, kind: Optional[str] = None, scene=None, overrides=None,
                cache: bool = False) -> LintResult:
    """Every diagnostic for ``paths`` (a directory: the files below it, see
    matc.project.walk): errors, then what is legal but suspicious (after ``scene``,
    as for compile_paths, when given), less what inline suppressions
    (matc.project.suppress) and each file's configuration (matc.project.config, with the
    command line's ``overrides``) hide.  ``cache``: keep and reuse findings
    in the user's cache directory (matc.project.cache).  Many files are linted on every core;
    the result is the same, in the same order.  A broken configuration
    raises MatcError (E902)."""
    from matc.project.config import Configs, Overrides
    from matc.report import remember_source
    from matc.system.inputs import source_name
    from matc.project.walk import expand_inputs

    configs = Configs(overrides or Overrides())
    paths, diags = expand_inputs(list(paths), configs)
    cache = cache and scene is None
    if cache:
        from matc.project import cache as lint_cache
        cache = lint_cache.enabled()
    jobs, settings, keys, raw = [], [], [], []
    for p in paths:
        name = source_name(p)
        s = configs.for_path(p)
        data = _pre_read(p, kind)
        key = None
        if cache and isinstance(p, (str, os.PathLike)) and name != "<stdin>" and data is not None:
            key = lint_cache.entry_key(name, kind, data, s.import_path, s.approx_error)
        raw.append(lint_cache.load(lint_cache.cache_dir(s.root), key) if key else None)
        jobs.append(_Job(p, data, s.import_path, s.approx_error))
        settings.append(s)
        keys.append(key)
    misses = [i for i, r in enumerate(raw) if r is None]
    common, got, elsewhere = _lint_jobs([jobs[i] for i in misses], kind, scene)
    diags += common
    for i, d in zip(misses, got):
        raw[i] = d
        if keys[i]:
            lint_cache.store(lint_cache.cache_dir(settings[i].root), keys[i], source_name(jobs[i].path), jobs[i].data,
                             settings[i].import_path, d)
    failing = False
    missed = set(misses)
    for i, (job, s) in enumerate(zip(jobs, settings)):
        name = source_name(job.path)
        read_as, text = _text_of(name, kind, job.data)
        if text is not None and (i not in missed or elsewhere):    # read_input remembered it only on this process's miss
            remember_source(name, text)
        f = shown_by_settings(raw[i], name, text if read_as == "mat" else None, s)
        diags += f.diagnostics
        failing = failing or f.failing
    return LintResult(_sorted(dedupe(diags)), failing, len(jobs))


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
