"""The fragment-graph IR: one frozen dataclass per Verse fragment type.

Field order in every class is the wire order of protocol release 6
(shared/spec/wire-format.md), and each field's ``kind`` metadata names its wire
encoding, so encoders, decoders, the JSON back-end and the validator are all
driven by the classes themselves instead of keeping their own field lists.

A fragment refers to another by a graph-local integer id (``Ref``); ``None`` is
"no link".  Ids are not wire ids: back-ends renumber.  Because references are
ids, a graph can hold a cycle or a dangling reference, and the passes can
report them instead of the data structure forbidding them.

``span`` and ``name`` (the binding that produced a fragment) are excluded from
equality: two fragments are "the same" when they compute the same thing.
Note that float fields compare with ``==``, so use :func:`fragment_key` (bit
patterns) when -0.0/NaN must be told apart.
"""
from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Mapping, Optional

from matc.diagnostics import Span  # noqa: F401  (the graph's spans; importers read it here too)

# --------------------------------------------------------------------------- enums


class FragmentType(IntEnum):
    COLOR = 0
    LIGHT = 1
    REFLECTION = 2
    TRANSPARENCY = 3
    VOLUME = 4
    VIEW = 5
    GEOMETRY = 6
    TEXTURE = 7
    NOISE = 8
    BLENDER = 9
    CLAMP = 10
    MATRIX = 11
    RAMP = 12
    ANIMATION = 13
    ALTERNATIVE = 14
    OUTPUT = 15


class LightType(IntEnum):
    """The reference implementation's six light types (the published text has four)."""
    DIRECT = 0
    AMBIENT = 1
    DIRECT_AND_AMBIENT = 2
    BACK_DIRECT = 3
    BACK_AMBIENT = 4
    BACK_DIRECT_AND_AMBIENT = 5


class NoiseType(IntEnum):
    """The published text numbers POINT_MINUS_ONE_TO_ONE 2 (a typo); the reference uses 3."""
    PERLIN_ZERO_TO_ONE = 0
    PERLIN_MINUS_ONE_TO_ONE = 1
    POINT_ZERO_TO_ONE = 2
    POINT_MINUS_ONE_TO_ONE = 3


class BlendType(IntEnum):
    FADE = 0
    ADD = 1
    SUBTRACT = 2
    MULTIPLY = 3
    DIVIDE = 4


class RampType(IntEnum):
    SQUARE = 0
    LINEAR = 1
    SMOOTH = 2


class RampChannel(IntEnum):
    RED = 0
    GREEN = 1
    BLUE = 2


ENUMS: dict[str, type[IntEnum]] = {
    "light": LightType, "noise": NoiseType, "blend": BlendType,
    "ramp_type": RampType, "ramp_channel": RampChannel,
}

#: Well-known output labels (the spec's three, plus "particles", which the
#: original renderers recognised).
OUTPUT_LABELS = ("color", "displacement", "audio")

NO_NODE = 0xFFFFFFFF      # "no node" in a u32 node-id field (light.brdf)
NAME_MAX_BYTES = 15       # longest string16 that survives the reference receiver
RAMP_MAX_POINTS = 46      # 13 + 32*n bytes must fit a 1496-byte command
RAMP_PROTOCOL_MAX = 48    # what the reference receiver will read at most
MAX_FRAGMENTS = 0xFFFE    # wire ids 1..0xFFFE; 0xFFFF is "none"

# --------------------------------------------------------------------------- spans


# --------------------------------------------------------------------------- field kinds

# Wire kinds of fields: the encoders switch on these.
REAL = "real64"
ENUM = "enum8"        # u8 holding one of the enums above (metadata "enum" names which)
BOOL = "bool8"
NODE = "node32"       # u32 node id
NAME = "string16"
REF = "ref16"         # u16 fragment id; None = no link
MATRIX16 = "real64x16"
RAMP_POINTS = "ramp"  # u8 count then count x (pos, r, g, b) real64

Ref = Optional[int]


@dataclass(frozen=True)
class ValueRange:
    """The numbers a REAL field may hold beyond being numbers (E208), and how
    messages and the language server's hovers say it: from ``low`` to
    ``high``, each bound excluded where ``low_open`` / ``high_open``.  NaN is
    outside every range."""
    low: float
    high: float
    words: str
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, x: float) -> bool:
        above = self.low < x if self.low_open else self.low <= x
        return above and (x < self.high if self.high_open else x <= self.high)


#: The published text's falloff: 0 flat, 1 randomly distributed normals.
UNIT = ValueRange(0.0, 1.0, "in [0, 1]")
#: A refraction index: below 1 is physical (leaving a denser medium); 0, negatives and inf mean nothing.
POSITIVE = ValueRange(0.0, math.inf, "finite and greater than 0", low_open=True, high_open=True)
#: An amount (of scattering).
NON_NEGATIVE = ValueRange(0.0, math.inf, "finite and at least 0", high_open=True)


def _f(kind: str, enum: str | None = None, range: Optional[ValueRange] = None, **kw):
    md: dict = {"kind": kind}
    if enum:
        md["enum"] = enum
    if range is not None:
        md["range"] = range
    return field(metadata=md, **kw)


def _meta():
    return dict(default=None, compare=False, kw_only=True)


# Fragment classes are frozen dataclasses whose __eq__, __hash__ and __repr__
# are written once here instead of generated per class: generating them costs
# ~1 ms a class at import, and every `matc lint` pays for it.
_dataclass = dataclass(frozen=True, eq=False, repr=False, match_args=False, init=False)


def _fragment(cls):
    """The frozen dataclass, with _fast_init's __init__ (the dataclass's own
    is not generated: only to be replaced, it was a tenth of this module's
    import)."""
    cls = _dataclass(cls)
    cls.__init__ = _fast_init(cls)
    return cls


def _fast_init(cls):
    """An __init__ that fills the fragment's __dict__ as the frozen
    dataclass's does (its parameters, its fields in their order), without
    an object.__setattr__ a field: 1.4-1.6 -> ~0.6 us a fragment, thousands
    of them a material (ramp_point and replaced skip it too).  A field that
    is not that plain (a default factory, a field outside __init__, a
    __post_init__) is refused: a fragment class has none."""
    import dataclasses
    fields = dataclasses.fields(cls)
    if hasattr(cls, "__post_init__") or any(not f.init or f.default_factory is not dataclasses.MISSING
                                             for f in fields):
        raise TypeError(f"{cls.__name__}: a fragment's fields are plain (no default factory, none outside "
                        "__init__, no __post_init__)")
    scope: dict = {}

    def param(f) -> str:
        if f.default is dataclasses.MISSING:
            return f.name
        scope[f"_default_{f.name}"] = f.default
        return f"{f.name}=_default_{f.name}"
    std, kw = [param(f) for f in fields if not f.kw_only], [param(f) for f in fields if f.kw_only]
    params = ", ".join(["self", *std, *(["*", *kw] if kw else [])])
    body = "".join(f"    d[{f.name!r}] = {f.name}\n" for f in fields)
    exec(f"def __init__({params}):\n    d = self.__dict__\n{body}", scope)    # made of the fields' names alone
    init = scope["__init__"]
    init.__qualname__, init.__module__ = f"{cls.__qualname__}.__init__", cls.__module__
    return init


@_fragment
class Fragment:
    """Base of all fragments. Subclasses set ``TYPE``."""
    TYPE = None  # type: FragmentType
    span: Optional[Span] = field(**_meta())
    name: Optional[str] = field(**_meta())

    def _values(self) -> tuple:
        return tuple(getattr(self, f.name) for f in wire_fields(self))

    def __eq__(self, other):
        if other.__class__ is not self.__class__:
            return NotImplemented
        return self._values() == other._values()

    def __hash__(self):
        return hash((self.__class__.__name__,) + self._values())

    def __repr__(self):
        parts = [f"{f.name}={getattr(self, f.name)!r}" for f in wire_fields(self)]
        if self.name is not None:
            parts.append(f"name={self.name!r}")
        return f"{self.__class__.__name__}({', '.join(parts)})"


@_fragment
class Color(Fragment):
    """Emits a constant colour."""
    TYPE = FragmentType.COLOR
    red: float = _f(REAL)
    green: float = _f(REAL)
    blue: float = _f(REAL)

    @property
    def rgb(self) -> tuple[float, float, float]:
        return (self.red, self.green, self.blue)


@_fragment
class Light(Fragment):
    """Light falling on the surface."""
    TYPE = FragmentType.LIGHT
    type: LightType = _f(ENUM, "light")
    normal_falloff: float = _f(REAL, range=UNIT, default=0.0)
    brdf: int = _f(NODE, default=NO_NODE)
    brdf_r: str = _f(NAME, default="")
    brdf_g: str = _f(NAME, default="")
    brdf_b: str = _f(NAME, default="")


@_fragment
class Reflection(Fragment):
    """The environment reflected at the surface."""
    TYPE = FragmentType.REFLECTION
    normal_falloff: float = _f(REAL, range=UNIT, default=0.0)


@_fragment
class Transparency(Fragment):
    """What lies behind the surface, refracted."""
    TYPE = FragmentType.TRANSPARENCY
    normal_falloff: float = _f(REAL, range=UNIT, default=0.0)
    refraction_index: float = _f(REAL, range=POSITIVE, default=1.0)


@_fragment
class Volume(Fragment):
    """Light through non-clear air."""
    TYPE = FragmentType.VOLUME
    diffusion: float = _f(REAL, range=NON_NEGATIVE, default=0.0)
    col_r: float = _f(REAL, default=0.0)
    col_g: float = _f(REAL, default=0.0)
    col_b: float = _f(REAL, default=0.0)


@_fragment
class View(Fragment):
    """The direction towards the viewer."""
    TYPE = FragmentType.VIEW


@_fragment
class Geometry(Fragment):
    """Geometry layers read as a colour."""
    TYPE = FragmentType.GEOMETRY
    layer_r: str = _f(NAME, default="")
    layer_g: str = _f(NAME, default="")
    layer_b: str = _f(NAME, default="")


@_fragment
class Texture(Fragment):
    """A bitmap node looked up at the mapping."""
    TYPE = FragmentType.TEXTURE
    bitmap: int = _f(NODE, default=NO_NODE)
    layer_r: str = _f(NAME, default="")
    layer_g: str = _f(NAME, default="")
    layer_b: str = _f(NAME, default="")
    filtered: bool = _f(BOOL, default=True)
    mapping: Ref = _f(REF, default=None)


@_fragment
class Noise(Fragment):
    """Noise looked up at the mapping."""
    TYPE = FragmentType.NOISE
    type: NoiseType = _f(ENUM, "noise", default=NoiseType.PERLIN_ZERO_TO_ONE)
    mapping: Ref = _f(REF, default=None)


@_fragment
class Blender(Fragment):
    """Two inputs blended (fade, add, subtract, multiply, divide)."""
    TYPE = FragmentType.BLENDER
    type: BlendType = _f(ENUM, "blend", default=BlendType.FADE)
    data_a: Ref = _f(REF, default=None)
    data_b: Ref = _f(REF, default=None)
    control: Ref = _f(REF, default=None)


@_fragment
class Clamp(Fragment):
    """Per-channel min or max against a constant."""
    TYPE = FragmentType.CLAMP
    min: bool = _f(BOOL, default=True)
    red: float = _f(REAL, default=0.0)
    green: float = _f(REAL, default=0.0)
    blue: float = _f(REAL, default=0.0)
    data: Ref = _f(REF, default=None)

    @property
    def limit(self) -> tuple[float, float, float]:
        return (self.red, self.green, self.blue)


IDENTITY16 = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)


@_fragment
class Matrix(Fragment):
    """The input through a 4x4 row-major matrix."""
    TYPE = FragmentType.MATRIX
    matrix: tuple = _f(MATRIX16, default=IDENTITY16)  # 16 floats, row-major
    data: Ref = _f(REF, default=None)


@dataclass(frozen=True)
class RampPoint:
    """One (position, colour) entry of a ramp."""
    pos: float
    red: float
    green: float
    blue: float

    @property
    def rgb(self) -> tuple[float, float, float]:
        return (self.red, self.green, self.blue)


@_fragment
class Ramp(Fragment):
    """A look-up table over one input channel."""
    TYPE = FragmentType.RAMP
    type: RampType = _f(ENUM, "ramp_type", default=RampType.LINEAR)
    channel: RampChannel = _f(ENUM, "ramp_channel", default=RampChannel.RED)
    mapping: Ref = _f(REF, default=None)
    points: tuple = _f(RAMP_POINTS, default=())  # tuple[RampPoint, ...]


@_fragment
class Animation(Fragment):
    """An animated value, by label."""
    TYPE = FragmentType.ANIMATION
    label: str = _f(NAME, default="")


@_fragment
class Alternative(Fragment):
    """Path A, or the simpler path B."""
    TYPE = FragmentType.ALTERNATIVE
    alt_a: Ref = _f(REF, default=None)
    alt_b: Ref = _f(REF, default=None)


@_fragment
class Output(Fragment):
    """A root of the graph: one surface property, front and back."""
    TYPE = FragmentType.OUTPUT
    label: str = _f(NAME, default="color")
    front: Ref = _f(REF, default=None)
    back: Ref = _f(REF, default=None)


FRAGMENT_CLASSES: dict[FragmentType, type[Fragment]] = {
    cls.TYPE: cls for cls in (Color, Light, Reflection, Transparency, Volume, View, Geometry,
                              Texture, Noise, Blender, Clamp, Matrix, Ramp, Animation,
                              Alternative, Output)
}

# --------------------------------------------------------------------------- field access


@dataclass(frozen=True)
class WireField:
    """One fragment field: its name, wire kind and enum, and the range of a
    number that has one (E208)."""
    name: str
    kind: str
    enum: Optional[type[IntEnum]]
    range: Optional[ValueRange] = None


_WIRE_FIELDS: dict[type, tuple[WireField, ...]] = {}


def wire_fields(cls_or_frag) -> tuple[WireField, ...]:
    """The fragment's fields in wire order, with their wire kinds."""
    cls = cls_or_frag if isinstance(cls_or_frag, type) else type(cls_or_frag)
    got = _WIRE_FIELDS.get(cls)
    if got is None:
        got = tuple(WireField(f.name, f.metadata["kind"], ENUMS.get(f.metadata.get("enum")), f.metadata.get("range"))
                    for f in dataclasses.fields(cls) if "kind" in f.metadata)
        _WIRE_FIELDS[cls] = got
    return got


def value_ranges() -> dict[str, ValueRange]:
    """Field name -> its range, over every fragment type that has the field
    (a name means one range wherever it appears: the language server says it
    of a builtin's parameter of that name)."""
    return {wf.name: wf.range for cls in FRAGMENT_CLASSES.values() for wf in wire_fields(cls) if wf.range}


_LINK_FIELDS: dict[type, tuple[str, ...]] = {}


def link_fields(cls_or_frag) -> tuple[str, ...]:
    """The names of the fields that link to other fragments (the ``REF`` fields),
    in wire order; none for what is not a fragment.  Cached per class: the passes
    ask once per fragment, 100k times on a big graph."""
    cls = cls_or_frag if isinstance(cls_or_frag, type) else type(cls_or_frag)
    names = _LINK_FIELDS.get(cls)
    if names is None:
        names = (tuple(f.name for f in wire_fields(cls) if f.kind == REF)
                 if issubclass(cls, Fragment) else ())
        _LINK_FIELDS[cls] = names
    return names


def is_id(value) -> bool:
    """Whether a link field's value can name a fragment (ints, but not bools)."""
    return isinstance(value, int) and not isinstance(value, bool)


def links(frag) -> list[int]:
    """The fragment ids ``frag`` reads, in field order (repeats kept), skipping
    ``None`` and values that cannot be ids (the validator reports those).
    This is the one definition of a fragment's inputs; matc.ir.graph builds on it."""
    out = []
    for name in link_fields(frag):
        r = getattr(frag, name)
        if r is not None and (type(r) is int or is_id(r)):
            out.append(r)
    return out


def relink(frag, mapping: Mapping[int, Ref]):
    """``frag`` with each link ``r`` in ``mapping`` replaced by ``mapping[r]``: the
    same object when no link is in ``mapping``."""
    changes = None
    for name in link_fields(frag):
        r = getattr(frag, name)
        if r is not None and (type(r) is int or is_id(r)) and r in mapping:
            if changes is None:
                changes = {}
            changes[name] = mapping[r]
    return replaced(frag, **changes) if changes else frag


def ramp_point(pos: float, red: float, green: float, blue: float) -> RampPoint:
    """RampPoint(pos, red, green, blue) without the frozen dataclass's
    __init__ (an object.__setattr__ a field): the same point in half the
    time, and a material of fitted built-ins makes hundreds of thousands."""
    p = object.__new__(RampPoint)
    d = p.__dict__
    d["pos"], d["red"], d["green"], d["blue"] = pos, red, green, blue
    return p


def replaced(frag: Fragment, **changes) -> Fragment:
    """dataclasses.replace(frag, **changes) for a fragment and names of its
    fields: a copy of its fields with ``changes`` over them, without running
    the generated __init__ again (a fragment has no __post_init__ and no
    field outside __init__, so the copy is the same): under half the cost,
    and the lowering renames, relinks and re-places thousands of fragments."""
    new = object.__new__(frag.__class__)
    d = new.__dict__
    d.update(frag.__dict__)
    d.update(changes)
    return new



_PACK_D = struct.Struct("<d").pack
_UNPACK_Q = struct.Struct("<q").unpack


def float_bits(x: float) -> int:
    """``x``'s bit pattern as fragment_key compares numbers; every NaN is one
    value (NaN payloads carry no meaning in materials)."""
    if x != x:
        return -1
    return _UNPACK_Q(_PACK_D(x))[0]


_PLAIN_FIELD, _LINK_FIELD, _REAL_FIELD, _MATRIX_FIELD, _RAMP_FIELD = range(5)
_FIELD_CODES = {REF: _LINK_FIELD, REAL: _REAL_FIELD, MATRIX16: _MATRIX_FIELD, RAMP_POINTS: _RAMP_FIELD}
_KEY_PLANS: dict[type, tuple] = {}


def _key_plan(cls: type) -> tuple:
    """(the wire fields' names, the positions of those fragment_key rewrites
    with their codes): read once per class, as every key of a 100,000-fragment
    graph asks the same."""
    names = tuple(wf.name for wf in wire_fields(cls))
    special = tuple((i, _FIELD_CODES[wf.kind]) for i, wf in enumerate(wire_fields(cls)) if wf.kind in _FIELD_CODES)
    _KEY_PLANS[cls] = plan = (names, special)
    return plan


def fragment_key(frag: Fragment, with_links: bool = True) -> tuple:
    """A hashable identity of what ``frag`` computes: floats by bit pattern, so that
    -0.0 and 0.0 stay apart and NaN equals NaN.  ``with_links=False``: its
    links only as set or not (what they read is the caller's to add)."""
    plan = _KEY_PLANS.get(frag.__class__) or _key_plan(frag.__class__)
    d = frag.__dict__
    out = [frag.TYPE]
    out += [d[name] for name in plan[0]]
    for i, code in plan[1]:
        v = out[i + 1]
        if code == _REAL_FIELD:
            out[i + 1] = -1 if v != v else _UNPACK_Q(_PACK_D(v))[0]
        elif code == _LINK_FIELD:
            if not with_links:
                out[i + 1] = v is None
        elif code == _MATRIX_FIELD:
            out[i + 1] = tuple([float_bits(x) for x in v])
        else:
            out[i + 1] = tuple([(float_bits(p.pos), float_bits(p.red), float_bits(p.green), float_bits(p.blue))
                                for p in v])
    return tuple(out)


# --------------------------------------------------------------------------- graphs


@dataclass(frozen=True)
class Binding:
    """A name bound in a material's source, kept for diagnostics (unused bindings)."""
    name: str
    fragment: int
    span: Optional[Span] = None
    uses: int = 0          # how many times the source refers to the name


@dataclass(frozen=True)
class Material:
    """One material node's fragment graph.

    ``fragments`` maps graph-local ids to fragments in a deterministic order (the
    order the front end created them); passes return new Materials and never
    mutate this mapping.
    """
    name: str
    fragments: Mapping[int, Fragment]
    span: Optional[Span] = None
    bindings: tuple[Binding, ...] = ()
    #: (fragment id, field name) -> where that field's value is, for readers that
    #: know (VML: the field's element), so a finding about one field points at it.
    field_spans: Mapping[tuple[int, str], Span] = field(default_factory=dict, compare=False, repr=False)
    #: Whether fragment ids are those the input wrote (JSON, protocol bytes, VML),
    #: so a message can name a fragment by its id; source text has no ids.
    ids_written: bool = field(default=True, compare=False)
    #: Source whose errors were reported (matc.frontend.lower): the fragments
    #: that stand in for failed expressions, so that what uses them is still
    #: checked, and those the expressions made before failing.  Lint counts
    #: them as used and takes no path through them for a real one.
    failed: frozenset = field(default=frozenset(), compare=False, repr=False)
    #: Set by matc.passes.run_pipeline when its checks found no error (the
    #: transforms keep a checked graph checked): back-ends then do not check again.
    checked: bool = field(default=False, compare=False, repr=False)
    #: Source: each call lowered to ramps that approximate it (sin, pow, ...),
    #: with its measured error (matc.frontend.approximate.Fitted), in the
    #: order of their N121 notes; what the language server's hints show.
    approximations: tuple = field(default=(), compare=False, repr=False)

    def outputs(self) -> list[tuple[int, Output]]:
        return [(i, f) for i, f in self.fragments.items() if isinstance(f, Output)]

    def with_fragments(self, fragments: Mapping[int, Fragment]) -> "Material":
        return dataclasses.replace(self, fragments=dict(fragments))


@dataclass(frozen=True)
class Program:
    """Everything compiled from one input: its materials, in source order."""
    materials: tuple[Material, ...]
    source: Optional[str] = None  # the input's path, for messages
