"""The library API: what each ``matc`` command does, as a function that
returns a result instead of printing, exiting or writing standard output.
The commands (matc/commands/) are this plus option parsing and rendering.

An input is a path, "-" (standard input) or a :class:`Source` (text or bytes
with a name).  Every result has ``.diagnostics`` (matc.diagnostics.Diagnostic,
formatted only by matc.report), ``.sources`` (the texts they point into, for
``matc.report.format_text(res.diagnostics, sources=res.sources)``), ``.ok``
(no error among them) and ``.exit_status()`` (what the command would exit
with, by the one rule in matc.diagnostics.exit_status).  Each call is a run
of its own (matc.system.run_state): nothing it read stays behind it.  Importing this module loads neither numpy
nor OpenImageIO; bake_texture, render_preview and bench load them when called.

    compile(sources, target=...)  -> Compiled   bytes / JSON / GLSL       matc compile
    lint(sources)                 -> Linted     every diagnostic          matc lint
    fmt(source)                   -> Formatted  the canonical layout      matc fmt
    import_(source)               -> Imported   matc source from data     matc import
    bake_texture(source, out)     -> Baked      a texture (file or array) matc bake
    bake_set(source, pattern, maps=...) -> BakedSet  texture sets     matc bake --map
    render_preview(source, out)   -> Previewed  a lit sphere              matc preview
    render_sheet(sources, out)    -> Sheeted    a library's contact sheet matc preview --sheet
    bench(source, sizes=...)      -> Benched    speed against accuracy    matc bench

What the runs take and give, all exported here: ContextOptions (the scene and
the options over it), BakeSettings (label, side, size, samples, precision,
pixel_type, bits, compression, mipmap, engine, tileable), MapOptions (normal
strength and convention, height range), PreviewSettings, TimeRange and
DisplayTransform; BakeResult (a file a bake wrote: Baked.result, and each map
of BakedSet.results), TextureSet and WrittenMap (a set's files),
SamplingChoice (what --samples auto chose), Bench, BenchRow and
Recommendation (what bench measured).  A set's packages are
``packages={"gltf": path, "mtlx": path}``, or Package(kind, path, named)
objects, which messages call ``named`` (how matc bake says ``--gltf``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional, Sequence

from matc.compiler import compile_paths, emit, lint_inputs
from matc.diagnostics import MatcError, Outcome, exit_status
from matc.display import display, display_path
from matc.system.inputs import Source, read_text, source_name, split_bom
from matc.system.run_state import in_run
from matc.ir.fragments import Program

__all__ = ["Source", "ContextOptions", "exit_status", "compile", "lint", "fmt", "import_", "bake_texture",
           "bake_set", "render_preview", "render_sheet", "bench", "Compiled", "Linted", "Formatted", "Imported",
           "Baked", "BakedSet", "Previewed", "Sheeted", "Benched",
           "BakeSettings", "MapOptions", "PreviewSettings", "TimeRange", "DisplayTransform",
           "BakeResult", "TextureSet", "WrittenMap", "SamplingChoice", "Bench", "BenchRow", "Recommendation",
           "Package"]

if TYPE_CHECKING:       # for readers and type checkers; at run time see __getattr__
    from matc.readers.importer import Imported, import_source as import_
    from matc.run.runs import Baked, Benched, Previewed, Sheeted, bake_texture, bench, render_preview, render_sheet
    from matc.run.set_run import BakedSet, bake_set
    from matc.run.inputs import ContextOptions
    from matc.engines.bands import BakeResult, BakeSettings
    from matc.run.maps import MapOptions
    from matc.run.preview import PreviewSettings, TimeRange
    from matc.imageio.tonemap import DisplayTransform
    from matc.run.texture_set import TextureSet, WrittenMap
    from matc.run.sampling import SamplingChoice
    from matc.run.benchmark import Bench, Recommendation, Row as BenchRow
    from matc.backends.packages.needs import Package

#: Defined elsewhere and loaded on first use: ``matc lint`` never pays for
#: the importer's or the renderer's imports.
_ELSEWHERE = {"Imported": ("matc.readers.importer", "Imported"),
              "import_": ("matc.readers.importer", "import_source"),
              **{n: ("matc.run.runs", n) for n in ("Baked", "Benched", "Previewed", "Sheeted", "bake_texture", "bench",
                                                   "render_preview", "render_sheet")},
              **{n: ("matc.run.set_run", n) for n in ("BakedSet", "bake_set")},
              "ContextOptions": ("matc.run.inputs", "ContextOptions"),
              "BakeSettings": ("matc.engines.bands", "BakeSettings"),
              "BakeResult": ("matc.engines.bands", "BakeResult"),
              "MapOptions": ("matc.run.maps", "MapOptions"),
              "PreviewSettings": ("matc.run.preview", "PreviewSettings"),
              "TimeRange": ("matc.run.preview", "TimeRange"),
              "DisplayTransform": ("matc.imageio.tonemap", "DisplayTransform"),
              "TextureSet": ("matc.run.texture_set", "TextureSet"),
              "WrittenMap": ("matc.run.texture_set", "WrittenMap"),
              "SamplingChoice": ("matc.run.sampling", "SamplingChoice"),
              "Bench": ("matc.run.benchmark", "Bench"),
              "BenchRow": ("matc.run.benchmark", "Row"),
              "Recommendation": ("matc.run.benchmark", "Recommendation"),
              "Package": ("matc.backends.packages.needs", "Package")}


def __getattr__(name):
    if name in _ELSEWHERE:
        import importlib
        module, attr = _ELSEWHERE[name]
        got = getattr(importlib.import_module(module), attr)
        got = got if isinstance(got, type) else in_run(got)
        globals()[name] = got       # one object per name: matc.bake_set is matc.api.bake_set
        return got
    raise AttributeError(f"module 'matc.api' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_ELSEWHERE])


def _sources(sources) -> list:
    """One input or a sequence of them, as a list."""
    if isinstance(sources, (list, tuple)):
        return list(sources)
    return [sources]


@dataclass
class Compiled(Outcome):
    """What compiling gave.  ``output``: the target's bytes (GLSL and JSON as
    UTF-8), or with ``emit_ir`` the graph after each pass as text; None when
    the input has errors or the back-end refused (``stage`` says which:
    "check" or "emit")."""
    output: Optional[bytes] = None
    program: Optional[Program] = None
    diagnostics: list = field(default_factory=list)
    interface: Optional[str] = None     # glsl with interface=True: the interface as JSON text
    stage: Optional[str] = None


@in_run
def compile(sources, *, target: str = "bytes", optimise: bool = True, emit_ir: bool = False,
            input_format: Optional[str] = None, materials: Optional[Sequence[str]] = None, scene=None,
            node_id: int = 0, create_node: bool = False, real64_order: str = "reference",
            glsl_version: str = "450", glsl_form: str = "functions", glsl_output: str = "color",
            glsl_side: str = "front", interface: bool = False, warnings_as_errors: bool = False,
            approx_error: Optional[float] = None, stage: Optional[str] = None,
            hlsl_model: str = "5.0") -> Compiled:
    """Read, check and optimise ``sources`` (``optimise=False``: -O0, check only)
    and emit ``target``: "bytes" (Verse protocol), "json", or a shader: "glsl",
    "glsl-vulkan", "spirv", "hlsl", "msl", "wgsl" (matc.backends.shaders; ``stage``:
    function, fragment or compute).  The
    diagnostics include lint's warnings; ``warnings_as_errors`` (-W error) makes
    them errors, so that nothing is emitted while there are any.
    ``scene`` (a scene file or matc.readers.scene.Scene) prunes each material to what it renders; for GLSL
    its context gives the uniforms' initial values.  The other keywords are
    matc-compile(1)'s options of the same names."""
    res = compile_paths(_sources(sources), optimise=optimise, emit_ir=emit_ir, kind=input_format,
                        materials=materials, scene=scene, warnings_as_errors=warnings_as_errors,
                        approx_error=approx_error)
    got = Compiled(program=res.program, diagnostics=list(res.diagnostics))
    if emit_ir:
        # The material's name comes from the input (a JSON file may put anything in it).
        got.output = "".join(f";; {display(m)} after {p}\n{t}\n" for m, p, t in res.ir_dumps).encode("utf-8")
        got.stage = "check" if res.program is None else None
        return got
    if res.program is None:
        got.stage = "check"
        return got
    try:
        if target not in ("bytes", "json"):        # a shader: matc.backends.shaders checks which
            got.output, got.interface = _shader(res.program, target, dict(
                version=glsl_version, output=glsl_output, side=glsl_side,
                material=materials[0] if materials else None, stage=stage, glsl_form=glsl_form,
                hlsl_model=hlsl_model), scene, interface)
        else:
            got.output = emit(res.program, target, node_id=node_id, create_node=create_node,
                              real64_order=real64_order)
    except MatcError as e:      # what the back-end cannot encode (node ids past the last, say)
        got.diagnostics.extend(e.diagnostics)
        got.stage = "emit"
    return got


def _shader_context(scene):
    """The context a shader's uniforms and bake plane come from: the scene's
    lights, environment, layers and choices (None: the default)."""
    if isinstance(scene, str):
        from matc.readers.scene import load_scene
        return load_scene(scene).context()
    return scene.context() if scene is not None else None      # a matc.readers.scene.Scene


def _shader(program, target, options, scene, interface):
    from matc.backends.glsl import interface_json
    from matc.backends.shaders import emit_shader
    res = emit_shader(program, target, context=_shader_context(scene), source_name=program.source, **options)
    return res.output, interface_json(res) if interface else None


@dataclass
class Linted(Outcome):
    """Every diagnostic of the inputs that their configuration shows, sorted.
    ``exit_status()`` is 1 when one reaches its file's fail-on (the
    configuration's, or ``fail_on``'s); ``exit_status(fail_on=...)`` takes
    one Severity for all (None: never)."""
    diagnostics: list = field(default_factory=list)
    failing: bool = False
    files: int = 0                  # how many inputs were read (a directory's files counted)

    def exit_status(self, **rule) -> int:
        if rule:
            return exit_status(self.diagnostics, **rule)
        return exit_status(self.diagnostics, fail_on=None, findings=self.failing)


@in_run
def lint(sources, *, input_format: Optional[str] = None, scene=None, select: Optional[Sequence[str]] = None,
         ignore: Sequence[str] = (), fail_on: Optional[str] = None, exclude: Sequence[str] = (),
         config: Optional[str] = None, isolated: bool = False, cache: bool = False,
         approx_error: Optional[float] = None, overrides=None) -> Linted:
    """Every diagnostic for ``sources`` (a directory: the files below it):
    errors, then what is legal but suspicious (after ``scene``, a scene
    file, as for compile), less what inline suppressions and each file's
    configuration hide (matc-lint(1), CONFIGURATION).  The keywords are
    matc lint's options of the same names (``isolated``: read no
    configuration file; ``cache``: keep findings in the user's cache directory, as the
    command does unless --no-cache; ``approx_error``: the target error of
    built-ins lowered to ramps, over the configuration's).  ``overrides``
    (a matc.project.config.Overrides) gives them all at once instead."""
    from matc.project.config import Overrides
    if overrides is None:
        overrides = Overrides(config=config, isolated=isolated, select=tuple(select) if select is not None else None,
                              ignore=tuple(ignore), fail_on=fail_on, exclude=tuple(exclude), approx_error=approx_error)
    try:
        res = lint_inputs(_sources(sources), kind=input_format, scene=scene, overrides=overrides, cache=cache)
    except MatcError as e:          # a broken configuration file (E902)
        return Linted(list(e.diagnostics))
    return Linted(res.diagnostics, res.failing, res.files)


@dataclass
class Formatted(Outcome):
    """One input in the canonical layout.  ``original`` is None when it could
    not be read, ``text`` None when it could not be formatted (syntax errors)."""
    name: str
    original: Optional[str] = None
    text: Optional[str] = None
    diagnostics: list = field(default_factory=list)

    @property
    def changed(self) -> bool:
        return self.text is not None and self.text != self.original


_KIND_WORDS = {"json": "matc JSON", "bytes": "a protocol byte stream", "vml": "VML"}


def _kind_by_extension(source) -> Optional[str]:
    from matc.system.inputs import kind_by_extension
    if not isinstance(source, str) or source == "-":
        return None
    return kind_by_extension(source)


def _not_source(name: str, kind: str) -> "Formatted":
    from matc.diagnostics import diag
    return Formatted(name, diagnostics=[diag(
        "E901", f"matc fmt formats matc source (.mat); {display_path(name)} is {_KIND_WORDS[kind]} "
                "(matc import turns it into source)")])


@in_run
def fmt(source) -> Formatted:
    """``source`` (matc language text) in the one canonical layout: comments
    kept, the compiled graph unchanged, formatting twice changes nothing."""
    # one declaration at a time: the whole file's layout (tests/test_fmt.py
    # holds them equal), with only the declarations that change parsed again
    # to check them, not the whole result lexed or parsed (0.55 vs 0.95 CPU s
    # on a 5,000-line file)
    from matc.frontend.format_pieces import format_by_pieces
    from matc.report import remember_source
    name = source_name(source)
    kind = _kind_by_extension(source)
    if kind not in (None, "mat"):
        # Not read as source: a 2 MB VML file is 2 million "unexpected character"s.
        return _not_source(name, kind)
    original, errors = read_text(source, keep_bom=True)
    if original is None:
        return Formatted(name, diagnostics=errors)
    bom, text = split_bom(original)      # a byte-order mark is kept as it was
    head = text.lstrip()[:1]
    if kind is None and head in ("<", "{"):     # another extension, or stdin: VML or JSON by content
        return _not_source(name, "vml" if head == "<" else "json")
    remember_source(name, text)
    try:
        return Formatted(name, original, bom + format_by_pieces(text, name))
    except MatcError as e:
        return Formatted(name, original, diagnostics=list(e.diagnostics))
