"""Diagnostics: what went wrong, where, and the stable code that names it.

A Diagnostic keeps message and span apart; rendering (text, JSON, SARIF,
GitHub annotations) happens only at the edge, in ``matc.report``.  Every code
is listed in CODES with its severity and a one-line description; the man page
``matc-language.7`` documents each, and a test keeps the two in step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from types import MappingProxyType
from typing import Mapping, Optional



@dataclass(frozen=True, order=True)
class Span:
    """A source range. Lines and columns are 1-based; ``end_col`` is exclusive.
    Here, not in the IR, because everything that reports a place (the input
    reader, configurations, the report) sits below the IR; matc.ir.fragments
    re-exports it for the graph's own spans."""
    file: str
    line: int
    col: int
    end_line: int
    end_col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


def new_span(file: str, line: int, col: int, end_line: int, end_col: int) -> Span:
    """``Span(file, line, col, end_line, end_col)`` at half the cost: a frozen
    dataclass's own __init__ sets each field through object.__setattr__, and
    the parser makes one or two spans a token."""
    s = _NEW(Span)
    d = s.__dict__
    d["file"], d["line"], d["col"], d["end_line"], d["end_col"] = file, line, col, end_line, end_col
    return s


_NEW = object.__new__


class Severity(IntEnum):
    NOTE = 0
    WARNING = 1
    ERROR = 2

    def __str__(self) -> str:
        return self.name.lower()


#: What a run's diagnostics of each exit class make its exit status (see exit_status).
#: "input": the input is at fault (1); "trouble": matc could not do the job for a
#: reason outside the input's text, usage, I/O or an unusable scene or image (2);
#: "read": trouble when the diagnostic names no place (the file itself cannot be
#: read), the input's fault when it points into one (bytes that are not UTF-8).
EXIT_CLASSES = {"input": 1, "trouble": 2}
INPUT, TROUBLE, READ = "input", "trouble", "read"


@dataclass(frozen=True)
class Code:
    """One diagnostic code: its stable id and name, default severity, summary,
    and its exit class (INPUT, TROUBLE or READ)."""
    code: str          # stable id, e.g. "E201"
    name: str          # stable kebab-case rule name, e.g. "enum-out-of-range"
    severity: Severity
    summary: str
    exit_class: str = INPUT


_E, _W, _N = Severity.ERROR, Severity.WARNING, Severity.NOTE

CODES: dict[str, Code] = {c.code: c for c in (
    # front end: reading and parsing
    Code("E100", "syntax-error", _E, "The source does not follow the language grammar."),
    Code("E101", "bad-character", _E, "A character that cannot start any token."),
    Code("E102", "bad-literal", _E, "A malformed number, color or string literal."),
    Code("E103", "import-not-found", _E, "An imported file exists neither beside the importing file nor in the "
         "stdlib, or is refused: not a .mat file, not a regular file, or outside the project and MATC_PATH."),
    Code("E104", "undefined-name", _E, "A name that no binding, parameter, function or enum value defines."),
    Code("E105", "duplicate-definition", _E, "A binding, material, function or parameter defined twice."),
    Code("E106", "unknown-function", _E, "A call to something that is neither a fragment constructor nor a function."),
    Code("E107", "bad-arguments", _E, "Wrong number, name or kind of arguments in a call."),
    Code("E108", "recursive-function", _E, "A function that calls itself, directly or indirectly; functions expand inline."),
    Code("E109", "too-deep", _E, "Expressions nested deeper than matc accepts."),
    Code("E110", "not-constant", _E, "A value that must be known at compile time (clamp limit, ramp point, volume color) depends on the surface."),
    Code("E111", "bad-enum", _E, "A word that is not one of the allowed enumeration values."),
    Code("E112", "read-error", _E, "An input file cannot be read or decoded as text.", READ),
    Code("E120", "unbounded-argument", _E, "A built-in that lowers to ramps (sin, fract, pow, ...) of an argument whose range the value-range analysis cannot bound, or that would need too many ramps; bound it with clamp(x, lo, hi) or a scene file's layer range."),
    Code("N121", "approximation-error", _N, "A built-in lowered to ramps that approximate it (sin, cos, pow, sqrt): how many ramps, over which range, and the largest error against the exact function there."),
    # validation of the graph
    Code("E200", "bad-field", _E, "A fragment field holds a value of the wrong type."),
    Code("E201", "enum-out-of-range", _E, "An enumeration field holds a value the protocol does not define."),
    Code("E202", "name-too-long", _E, "A string field longer than 15 bytes; the reference receiver loses sync after it."),
    Code("E203", "ramp-not-increasing", _E, "Ramp positions must be strictly increasing (the reference sender drops everything after the first that is not)."),
    Code("E204", "ramp-too-many-points", _E, "A ramp with more than 46 points cannot be sent in one 1500-byte packet."),
    Code("E205", "ramp-empty", _E, "A ramp without points; the reference sender does not send it at all."),
    Code("E206", "dangling-reference", _E, "A link to a fragment that does not exist."),
    Code("E207", "no-output", _E, "A material without an output fragment has no effect."),
    Code("E208", "value-out-of-range", _E, "A number outside the range the field allows (e.g. normal_falloff outside [0, 1])."),
    Code("E209", "too-many-fragments", _E, "More fragments than 16-bit fragment ids can number."),
    Code("E210", "missing-link", _E, "A link that the fragment cannot work without is missing."),
    Code("E211", "link-to-output", _E, "A link to an output fragment; outputs are roots and feed nothing."),
    # cycles
    Code("E300", "cycle", _E, "Fragments that depend on themselves; a material must be a directed acyclic graph."),
    # lint: legal but suspicious
    Code("W400", "dead-fragment", _W, "A fragment that no output reaches."),
    Code("W401", "unused-binding", _W, "A binding that nothing uses."),
    Code("W402", "layer-name-typo", _W, "A layer name that looks like a misspelling of a conventional one."),
    Code("W403", "unreachable-alternative", _W, "An alternative whose path B can never be chosen."),
    Code("W404", "division-by-zero", _W, "A division by a constant zero."),
    Code("W405", "unknown-output-label", _W, "An output label other than color, displacement or audio."),
    Code("W406", "output-without-sides", _W, "An output with neither front nor back: the material is invisible."),
    Code("W407", "duplicate-output", _W, "Two outputs with the same label; renderers use only the last."),
    Code("W408", "unused-import", _W, "An import whose definitions nothing uses."),
    Code("W410", "color-may-clip", _W, "A color output whose value range leaves [0, 1], so an 8-bit bake clips it."),
    Code("W411", "divisor-may-be-zero", _W, "A division whose divisor's value range holds 0."),
    # reading protocol bytes and JSON
    Code("E500", "truncated-input", _E, "The byte stream ends inside a command."),
    Code("E501", "unknown-command", _E, "A command id that is not a material command matc reads."),
    Code("E502", "bad-encoding", _E, "Bytes that do not decode as the field they should hold."),
    Code("E503", "bad-json", _E, "JSON that does not follow the matc graph schema."),
    # reading VML (the Uni-Verse tools' XML scenes)
    Code("E600", "vml-not-well-formed", _E, "XML that is not well formed; what comes before the error still converts."),
    Code("E601", "vml-bad-value", _E, "A VML field whose text cannot be read as its type (number, vector, boolean, id); the default is used."),
    Code("W602", "vml-odd-value", _W, "A VML value in an unusual format (1.0f, 1,5, 1.#INF, hex, surrounding spaces) that was read anyway."),
    Code("E603", "vml-bad-enum", _E, "A VML enumeration name that the protocol does not define; the default is used."),
    Code("W604", "vml-unknown-element", _W, "A VML element matc does not know; it is ignored."),
    Code("W605", "vml-missing-field", _W, "A VML field the schema requires is missing; the documented default is used."),
    Code("W606", "vml-dangling-reference", _W, "A VML link to a fragment the material does not have; read as no link, as a Verse reader does."),
    Code("W607", "vml-duplicate", _W, "A VML id, field or name given twice; the later one is used, as on a Verse server."),
    Code("E608", "vml-bad-id", _E, "A VML fragment or node without a usable id (a letter followed by digits); it is skipped."),
    Code("W609", "vml-encoding", _W, "A VML file that declares no encoding and is not UTF-8; read as Latin-1."),
    Code("W610", "vml-missing-layer", _W, "A geometry or texture fragment names a layer that its geometry or bitmap node in the file does not have."),
    Code("W611", "vml-missing-node", _W, "A VML link to a node (bitmap, BRDF) that is not in the file."),
    Code("W612", "vml-no-materials", _W, "A VML file without any material node."),
    # writing graphs back as source (matc import)
    Code("W620", "not-expressible", _W, "A graph feature the language cannot write (a missing required link, a link to an output, a label or material name that is not a name, a string with a control character); the imported source approximates it."),
    # evaluating and baking: the bake context and scene files
    Code("E700", "missing-context", _E, "The material reads a geometry layer, bitmap or bitmap layer that the bake context (or scene file) does not provide."),
    Code("E701", "nothing-to-bake", _E, "The material has no output with the requested label, or that output has no link on the requested side."),
    Code("E702", "bad-scene", _E, "A scene file that is not JSON or does not follow matc-scene.schema.json.", TROUBLE),
    Code("E703", "bad-image", _E, "An image (texture bitmap, environment) that cannot be read.", TROUBLE),
    Code("N704", "scene-dropped", _N, "What a scene file made matc drop: outputs or sides the scene does not render, alternative paths it does not take."),
    Code("W710", "albedo-not-separable", _W, "An albedo map (bake --map albedo) of a colour that reaches the lighting through a fragment other than sums and products with it (a ramp over light()): the map is the colour with light 1 and reflection 0, which is not the unlit colour."),
    Code("W711", "pbr-map-blended", _W, "A roughness or ior map (bake --map roughness, orm, ior...) of a colour whose reflections or transparencies have different fall-offs or refraction indices: the map is their mean by weight at each pixel, which one lobe of an engine's material only approximates."),
    Code("W720", "cannot-tile", _W, "A fragment whose value over the bake plane does not repeat across the wrap (matc bake --tileable): a non-linear function of u or v, a point light, a bitmap mapped a fractional number of times; the bake goes on without tiling there."),
    Code("W721", "tile-adjusted", _W, "A noise that matc bake --tileable made periodic by scaling its input to a whole number of lattice cells, or with a shorter period than the texture spans."),
    Code("N722", "tile-measured", _N, "What the seams measured of a --tileable texture set decided for its glTF and MaterialX packages, where the tiling analysis could not show that the maps tile (W720): repeat when no pixel and no line across the wraps steps more than inside, else clamp."),
    # the command line
    Code("E900", "io-error", _E, "An output file cannot be written.", TROUBLE),
    Code("E901", "usage", _E, "The command line asks for something matc cannot do.", TROUBLE),
    Code("E930", "bad-manifest", _E, "A build manifest (matc build) that is not TOML, has an unknown key or value, matches no file, or writes two targets to one file.", TROUBLE),
    Code("E902", "bad-config", _E, "A configuration file ([tool.matc] in pyproject.toml, or matc.toml) that is not "
         "valid TOML, has an unknown key or a value of the wrong kind.", TROUBLE),
    # a live Verse server (matc push, watch, pull)
    Code("E940", "verse-unreachable", _E, "No Verse server answered within --timeout, nothing listens at the address, or the connection was lost.", TROUBLE),
    Code("E941", "verse-refused", _E, "The Verse server refused the login (name or password), or speaks another protocol release.", TROUBLE),
    Code("W942", "verse-bad-data", _W, "A datagram or command from the server that cannot be read (cut short, unknown command, too long, a fragment id that names no slot); it is dropped, as the reference receiver drops it."),
    Code("E943", "verse-mismatch", _E, "What the server holds, read back, is not what matc sent, and does not become so.", TROUBLE),
    Code("W944", "verse-foreign-edit", _W, "Another client changed a fragment of the node matc watch keeps (kept by default; --force reasserts matc's)."),
    Code("E945", "verse-credentials", _E, "The Verse credentials cannot be used: a config file readable by group or others, unreadable or malformed, or a name or password longer than 31 bytes.", TROUBLE),
    Code("W990", "unused-suppression", _W, "A '# matc: ignore[...]' comment that hides nothing: no such "
         "diagnostic on its line, an unknown or error code, or no code named."),
)}


@dataclass(frozen=True)
class Note:
    """A secondary message pointing at a related place."""
    message: str
    span: Optional[Span] = None


@dataclass(frozen=True)
class Replacement:
    """The edit a "did you mean" finding asks for: the text at ``span``
    (exactly the misspelt word, nothing around it) becomes ``text``.  What
    lint --fix and the language server's code actions apply: a fix never
    reads its target out of the message."""
    span: Span
    text: str


@dataclass(frozen=True)
class Diagnostic:
    """One finding: a code, a message and where (formatted only at the edge)."""
    code: str
    message: str
    span: Optional[Span] = None
    notes: tuple[Note, ...] = ()
    severity: Optional[Severity] = None   # None: the code's default
    exit_override: Optional[str] = None   # None: the code's exit class
    #: The fix a suggestion carries; not part of what the finding is (a finding
    #: read back from the lint cache is the same finding without it).
    replacement: Optional[Replacement] = field(default=None, compare=False)

    @property
    def level(self) -> Severity:
        return self.severity if self.severity is not None else CODES[self.code].severity

    @property
    def exit_class(self) -> str:
        """INPUT or TROUBLE: the code's class, READ resolved by the span."""
        cls = self.exit_override or CODES[self.code].exit_class
        if cls == READ:
            return INPUT if self.span is not None else TROUBLE
        return cls

    @property
    def rule(self) -> Code:
        return CODES[self.code]

    def sort_key(self):
        s = self.span
        return (s.file, s.line, s.col, self.code, self.message) if s else ("", 0, 0, self.code, self.message)


def diag(code: str, message: str, span: Optional[Span] = None, notes=(),
         replacement: Optional[Replacement] = None) -> Diagnostic:
    assert code in CODES, code
    return Diagnostic(code, message, span, tuple(notes), replacement=replacement)


class MatcError(Exception):
    """Raised when work cannot go on; carries the diagnostics that say why."""

    def __init__(self, diagnostics):
        self.diagnostics = tuple(diagnostics)
        super().__init__("; ".join(d.message for d in self.diagnostics))

    def __reduce__(self):       # pickled by its diagnostics (a band worker raises it in its parent)
        return (type(self), (self.diagnostics,))


def dedupe(diags) -> list:
    """The diagnostics without repeats (same code, message and span), in order:
    a graph read twice, or an input checked by two passes, reports once."""
    seen, out = set(), []
    for d in diags:
        k = (d.code, d.message, d.span)
        if k not in seen:
            seen.add(k)
            out.append(d)
    return out


def has_errors(diags) -> bool:
    return any(d.level >= Severity.ERROR for d in diags)


EXIT_OK = 0


def exit_status(diags, *, fail_on: Optional[Severity] = Severity.ERROR, findings: bool = False) -> int:
    """A run's exit status, for every command: 2 when any diagnostic is of exit
    class TROUBLE; else 1 when one is at or above ``fail_on`` (None: never; lint
    sets it from --fail-on) or the run has other ``findings`` (fmt --check: files
    that would change); else 0."""
    diags = list(diags)
    if any(d.exit_class == TROUBLE for d in diags):
        return EXIT_CLASSES[TROUBLE]
    if findings or (fail_on is not None and any(d.level >= fail_on for d in diags)):
        return EXIT_CLASSES[INPUT]
    return EXIT_OK


class Outcome:
    """Mixed into every result of the library API (matc.api): its
    ``diagnostics``, whether they hold an error, and the exit status the
    command ends with (exit_status's keywords: ``fail_on``, ``findings``).
    ``sources``: the texts the call read (path -> text), set by
    matc.system.run_state.in_run, for matc.report's carets after the call."""
    diagnostics: list
    sources: Mapping[str, str] = MappingProxyType({})

    @property
    def ok(self) -> bool:
        return not has_errors(self.diagnostics)

    def exit_status(self, **rule) -> int:
        return exit_status(self.diagnostics, **rule)
