"""The GLSL back-end: each output side of each material as a self-contained
GLSL function, plus the helpers it needs (emitted once) and a documented
interface (``MatcSurface`` and the scene uniforms), also as JSON.

What a fragment computes is defined by ``matc.semantics`` and the evaluator;
this module only writes the same arithmetic down in GLSL, in the same order,
so that a float32 GPU gets the float32 evaluator's answer:

* constants are float32 literals that round-trip exactly (NaN, inf, -0.0 and
  subnormals as ``uintBitsToFloat``: GLSL has no literal for them, and drivers
  may flush subnormal literals);
* locals are ``MATC_PRECISE`` (``precise`` from GLSL 4.00), so the driver
  cannot fuse ``a*b + c`` into an fma that rounds once and so moves the
  overflow threshold;
* helpers spell out what GLSL's built-ins leave open (``min`` with NaN, the
  sign of zero).

Forms: ``functions`` (to paste into an engine's shader), ``fragment`` (a
complete fragment shader) and ``compute`` (a complete compute shader baking
one output side into an image).  See matc-glsl(7).
"""
from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Callable, Optional

from ..diagnostics import MatcError, diag
from ..ir import (Blender, BlendType, Clamp, Color, Fragment, FragmentType, Material, Matrix,
                  Output, Program, Ramp, RampType, refs)
from ..semantics import BLEND_OPS, CLAMP_GLSL, matrix_rows

VERSIONS = ("330", "450")
FORMS = ("functions", "fragment", "compute", "points")
INTERFACE_VERSION = 1
#: compute shaders need GLSL 4.30 (glslang refuses them before 4.20 even with extensions)
COMPUTE_MIN_VERSION = 430
LOCAL_SIZE = (8, 8)


@dataclass(frozen=True)
class GlslResult:
    source: str
    interface: dict


# --------------------------------------------------------------------------- literals

def to_float32(x: float) -> float:
    """``x`` rounded to the nearest float32 (overflow to inf), as the float32
    evaluator and a GPU both hold it."""
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return float("inf") if x > 0 else float("-inf")


def float32_bits(x: float) -> int:
    if x != x:
        return 0x7FC00000
    x = to_float32(x)
    if x in (float("inf"), float("-inf")):
        return 0x7F800000 | (0x80000000 if x < 0 else 0)
    return struct.unpack("<I", struct.pack("<f", x))[0]


def _f32(bits: int) -> Fraction:
    return Fraction(struct.unpack("<f", struct.pack("<I", bits))[0])


def _nearest_float32_exact(d: Fraction, f: float) -> bool:
    """Whether the decimal ``d`` lies strictly inside the rounding interval of the
    finite, non-zero float32 ``f``, so that every correct parser (strtof, or
    strtod and then a cast) reads ``d`` as ``f``."""
    bits = float32_bits(abs(f))
    mag, d = Fraction(abs(f)), abs(d)
    below = _f32(bits - 1)
    above = _f32(bits + 1) if bits < 0x7F7FFFFF else mag + (mag - below)   # FLT_MAX: same spacing
    return (below + mag) / 2 < d < (above + mag) / 2 and (d > 0) == (f != 0)


def float_literal(x: float) -> str:
    """A GLSL expression for float32(x), exact.  Ordinary values print as the
    shortest decimal that every correctly rounding parser reads back as the
    same float32; NaN, +-inf, -0.0 and subnormals (which have no literal, or
    which drivers flush) are written as their bit pattern."""
    f = to_float32(x)
    bits = float32_bits(f)
    exp = (bits >> 23) & 0xFF
    if f != f or exp == 0xFF or exp == 0 and bits & 0x7FFFFF or bits == 0x80000000:
        return f"uintBitsToFloat(0x{bits:08x}u)"
    if f == 0.0:
        return "0.0"
    for p in range(1, 10):
        s = f"{f:.{p}g}"
        if to_float32(float(s)) == f and _nearest_float32_exact(Fraction(s), f):
            break
    else:  # pragma: no cover - 9 significant digits always round-trip a float32
        s = f"{f:.9g}"
    if "e" in s:
        mant, e = s.split("e")
        s = f"{mant}e{int(e)}"
    elif "." not in s:
        s += ".0"
    return s


def vec3_literal(rgb) -> str:
    parts = [float_literal(c) for c in rgb]
    if parts[0] == parts[1] == parts[2]:
        return f"vec3({parts[0]})"
    return f"vec3({', '.join(parts)})"


# --------------------------------------------------------------------------- names

_PLAIN_UNDERSCORED = re.compile(r"[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*\Z")
_PLAIN_WORD = re.compile(r"[A-Za-z][A-Za-z0-9]*\Z")


def mangle(name: str, *, underscores: bool = True) -> str:
    """An identifier part for ``name``, injective: a plain name (a letter, then
    letters, digits and single inner underscores; no underscores at all when
    ``underscores`` is false) stays as it is; anything else becomes ``0``
    followed by the hex of its UTF-8 bytes, which no plain name can look like.
    Plain names never hold ``__`` (reserved in GLSL) nor end in ``_``."""
    pat = _PLAIN_UNDERSCORED if underscores else _PLAIN_WORD
    if pat.match(name):
        return name
    return "0" + name.encode("utf-8").hex()


def function_name(material: str, label: str, side: str) -> str:
    """``matc_<material>_<label>_<side>``.  Labels and sides hold no
    underscore, so the last two parts always split off, and the material part
    is what is left: names of two different triples never collide.  Helpers
    never end in ``_front`` or ``_back``."""
    return f"matc_{mangle(material)}_{mangle(label, underscores=False)}_{side}"


def layer_field(layer: str) -> str:
    return f"layer_{mangle(layer)}"


# --------------------------------------------------------------------------- helpers

@dataclass(frozen=True)
class Helper:
    code: str
    deps: tuple = ()


NAN = "uintBitsToFloat(0x7fc00000u)"

HELPERS: dict[str, Helper] = {
    "matc_fade": Helper("""\
// Blender FADE: A*c + B*(1 - c), but exactly A where c == 1 and exactly B where
// c == 0, so that an inf or NaN on the input faded out does not leak (inf * 0).
vec3 matc_fade(vec3 a, vec3 b, vec3 c)
{
    MATC_PRECISE vec3 m = a * c + b * (1.0 - c);
    return mix(mix(m, b, equal(c, vec3(0.0))), a, equal(c, vec3(1.0)));
}
"""),
    "matc_minimum": Helper("""\
// Clamp min: IEEE 754-2019 minimum.  GLSL's min() leaves NaN and the sign of
// zero to the driver; here NaN in gives NaN out and -0.0 is below +0.0.
float matc_minimum1(float a, float b)
{
    if (isnan(a) || isnan(b))
        return a + b;
    if (a == b)
        return floatBitsToInt(a) < 0 ? a : b;
    return a < b ? a : b;
}
vec3 matc_minimum(vec3 a, vec3 b)
{
    return vec3(matc_minimum1(a.x, b.x), matc_minimum1(a.y, b.y), matc_minimum1(a.z, b.z));
}
"""),
    "matc_maximum": Helper("""\
// Clamp max: IEEE 754-2019 maximum (NaN propagates, +0.0 is above -0.0).
float matc_maximum1(float a, float b)
{
    if (isnan(a) || isnan(b))
        return a + b;
    if (a == b)
        return floatBitsToInt(a) < 0 ? b : a;
    return a > b ? a : b;
}
vec3 matc_maximum(vec3 a, vec3 b)
{
    return vec3(matc_maximum1(a.x, b.x), matc_maximum1(a.y, b.y), matc_maximum1(a.z, b.z));
}
"""),
}


# --------------------------------------------------------------------------- what a side needs

@dataclass
class Needs:
    """Everything the emitted functions read, collected while emitting, so that
    only that is declared."""
    helpers: dict = field(default_factory=dict)        # name -> None (ordered set)
    layers: dict = field(default_factory=dict)         # layer name -> None
    surface: dict = field(default_factory=dict)        # fixed MatcSurface member -> None
    uniforms: dict = field(default_factory=dict)       # uniform name -> declaration info
    code: dict = field(default_factory=dict)           # extra declarations (tables) -> None

    def helper(self, name: str) -> str:
        for d in HELPERS[name].deps:
            self.helper(d)
        self.helpers.setdefault(name, None)
        return name


class _Emit:
    """The body of one side's function: one precise local per fragment, in
    dependency order, constants written where they are used."""

    def __init__(self, material: Material, needs: Needs, alternative: str):
        self.m = material
        self.needs = needs
        self.alternative = alternative
        self.lines: list[str] = []
        self.expr: dict[int, str] = {}
        self.n = 0

    def link(self, ref) -> str:
        return "vec3(0.0)" if ref is None else self.expr[ref]

    def local(self, frag: Fragment, value: Optional[str]) -> str:
        name = f"t{self.n}"
        self.n += 1
        note = f"   // {frag.name}" if frag.name else ""
        if value is None:
            self.lines.append(f"    MATC_PRECISE vec3 {name};{note}")
        else:
            self.lines.append(f"    MATC_PRECISE vec3 {name} = {value};{note}")
        return name

    def order(self, root: int) -> list[int]:
        """Fragments ``root`` needs, each after its inputs (iterative DFS: graphs
        can be deeper than Python's recursion limit)."""
        out, state = [], {}
        stack = [(root, False)]
        while stack:
            i, done = stack.pop()
            if done:
                if state.get(i) != 2:
                    state[i] = 2
                    out.append(i)
                continue
            if state.get(i):
                continue
            state[i] = 1
            stack.append((i, True))
            for r in reversed(list(self.inputs(self.m.fragments[i]))):
                if not state.get(r):
                    stack.append((r, False))
        return out

    def inputs(self, frag: Fragment):
        """The links whose values ``frag`` reads (a non-fade blender ignores its
        control; an alternative reads only the chosen path)."""
        if isinstance(frag, Blender) and frag.type != BlendType.FADE:
            return [r for r in (frag.data_a, frag.data_b) if r is not None]
        if frag.TYPE == FragmentType.ALTERNATIVE:
            chosen = _alternative_choice(frag, self.alternative)
            return [] if chosen is None else [chosen]
        if isinstance(frag, Matrix) and not any(matrix_rows(frag)):
            return []
        return list(refs(frag))

    def run(self, root: int) -> str:
        for i in self.order(root):
            frag = self.m.fragments[i]
            self.expr[i] = EMITTERS[frag.TYPE](self, frag)
        return self.expr[root]


def _alternative_choice(frag, alternative: str):
    return frag.alt_a if alternative == "a" else frag.alt_b


# --------------------------------------------------------------------------- per fragment type

def _color(e: _Emit, f: Color) -> str:
    return vec3_literal(f.rgb)


def _blender(e: _Emit, f: Blender) -> str:
    op = BLEND_OPS[f.type]
    if f.type == BlendType.FADE:
        e.needs.helper("matc_fade")
    c = e.link(f.control) if f.type == BlendType.FADE else ""
    return e.local(f, op.glsl.format(a=e.link(f.data_a), b=e.link(f.data_b), c=c))


def _clamp(e: _Emit, f: Clamp) -> str:
    tmpl = CLAMP_GLSL[f.min]
    e.needs.helper(tmpl.split("(", 1)[0])
    return e.local(f, tmpl.format(x=e.link(f.data), limit=vec3_literal(f.limit)))


def _matrix(e: _Emit, f: Matrix) -> str:
    x = e.link(f.data)
    rows = []
    for terms in matrix_rows(f):
        parts = [f"{x}.{'xyz'[j]}" if k == 1.0 else f"{x}.{'xyz'[j]} * {float_literal(k)}"
                 for j, k in terms]
        rows.append(" + ".join(parts) if parts else "0.0")
    return e.local(f, f"vec3({', '.join(rows)})")


def _ramp(e: _Emit, f: Ramp) -> str:
    pts = f.points
    if not pts:
        return "vec3(0.0)"
    x = e.link(f.mapping)
    out = e.local(f, None)
    P = [float_literal(p.pos) for p in pts]
    C = [vec3_literal(p.rgb) for p in pts]
    pos32 = [to_float32(p.pos) for p in pts]
    sorted_ = all(a <= b for a, b in zip(pos32, pos32[1:]))
    L = e.lines
    L.append("    {")
    L.append(f"        float v = {x}.{'xyz'[int(f.channel)]};")
    L.append(f"        if (isnan(v)) {out} = vec3({NAN});")
    L.append(f"        else if (v <= {P[0]}) {out} = {C[0]};")
    L.append(f"        else if (v >= {P[-1]}) {out} = {C[-1]};")
    segs = list(range(len(pts) - 1))
    for k in segs:
        p0, p1, c0, c1 = P[k], P[k + 1], C[k], C[k + 1]
        # Points in order (always, after validation): the first segment whose
        # upper end is above v is the one, since v is already above P[0].
        cond = f"v < {p1}" if sorted_ else f"v >= {p0} && v < {p1}"
        if f.type == RampType.SQUARE:
            body = f"{out} = (v - {p0}) <= ({p1} - v) ? {c0} : {c1};"
        else:
            t = f"(v - {p0}) / ({p1} - {p0})"
            body = f"MATC_PRECISE float t = {t}; "
            if f.type == RampType.SMOOTH:
                body += "t = t * t * (3.0 - 2.0 * t); "
            body += f"{out} = {c0} * (1.0 - t) + {c1} * t;"
        L.append(f"        else if ({cond}) {{ {body} }}")
    if not sorted_:
        L.append(f"        else {out} = {C[-1]};")
    L.append("    }")
    return out


EMITTERS: dict[FragmentType, Callable] = {
    FragmentType.COLOR: _color,
    FragmentType.BLENDER: _blender,
    FragmentType.CLAMP: _clamp,
    FragmentType.MATRIX: _matrix,
    FragmentType.RAMP: _ramp,
}


# --------------------------------------------------------------------------- the interface

#: MatcSurface's fixed members, always present (so an engine's binding code does
#: not change with the material), then one float per geometry layer read.
SURFACE_MEMBERS = (
    ("position", "vec3", "object-space position of the shaded point"),
    ("normal", "vec3", "unit surface normal, eye space (the side being shaded)"),
    ("view", "vec3", "unit vector from the point towards the viewer, eye space ((0, 0, 1) facing the camera)"),
)


@dataclass(frozen=True)
class SideFunction:
    material: str
    label: str
    side: str
    name: str
    same_as: Optional[str]      # the front's function when back links the same fragment


def _last_outputs(material: Material) -> list[tuple[int, Output]]:
    """One output per label, the last (renderers use only the last), in the
    order of their last appearance."""
    last: dict[str, tuple[int, Output]] = {}
    for i, o in material.outputs():
        last.pop(o.label, None)
        last[o.label] = (i, o)
    return list(last.values())


def _sides(program: Program):
    """(material, label, side, root, same_as_front) for every linked output side."""
    for m in program.materials:
        for _, o in _last_outputs(m):
            if o.front is not None:
                yield m, o.label, "front", o.front, False
            if o.back is not None:
                yield m, o.label, "back", o.back, o.back == o.front


def _functions(program: Program, alternative: str, keep=None):
    """([(SideFunction, code)], Needs) for every side (or those ``keep`` names)."""
    needs = Needs()
    out = []
    for m, label, side, root, same in _sides(program):
        name = function_name(m.name, label, side)
        if keep is not None and name not in keep:
            continue
        if same:
            front = function_name(m.name, label, "front")
            sf = SideFunction(m.name, label, side, name, front)
            code = f"vec3 {name}(MatcSurface s)\n{{\n    return {front}(s);\n}}\n"
        else:
            e = _Emit(m, needs, alternative)
            value = e.run(root)
            body = "\n".join(e.lines + [f"    return {value};"])
            sf = SideFunction(m.name, label, side, name, None)
            code = f"vec3 {name}(MatcSurface s)\n{{\n{body}\n}}\n"
        out.append((sf, code))
    return out, needs


def _surface_members(needs: Needs) -> list[tuple[str, str, str]]:
    members = list(SURFACE_MEMBERS)
    for layer in needs.layers:
        members.append((layer_field(layer), "vec3",
                        f"geometry layer {layer!r} (XYZ as is; a scalar layer in all three)"))
    return members


def _precise_define(version: str) -> str:
    if int(version) >= 400:
        return "#ifndef MATC_PRECISE\n#define MATC_PRECISE precise\n#endif\n"
    # GLSL 3.30 has no 'precise' (and glslang rejects it from ARB_gpu_shader5 there):
    # see matc-glsl(7) on fused multiply-adds.
    return "#ifndef MATC_PRECISE\n#define MATC_PRECISE\n#endif\n"


def _usage(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


def _chosen_sides(program: Program, form: str, material, output, side) -> list[str]:
    """Function names a complete shader calls: the asked side (and, for the
    fragment form, the other side of the same output where there is one)."""
    have = [(m.name, label, sd, same) for m, label, sd, _, same in _sides(program)
            if (material is None or m.name == material) and label == output]
    names = [n for n, _, sd, _ in have if sd == side]
    if not names:
        what = f"material '{material}'" if material else "the program"
        raise _usage(f"{what} has no {output!r} output with a {side} side to build a complete "
                     f"{form} shader from")
    mat = names[0]
    keep = []
    for n, label, sd, same in have:
        if n == mat and (sd == side or form == "fragment"):
            keep.append(function_name(n, label, sd))
            if same:
                keep.append(function_name(n, label, "front"))
    return mat, keep


def emit_glsl(program: Program, *, version: str = "450", form: str = "functions",
              material: Optional[str] = None, output: str = "color", side: str = "front",
              alternative: str = "a", source_name: Optional[str] = None,
              context=None) -> GlslResult:
    """GLSL for ``program``.  ``form``: ``functions`` (every output side of every
    material), ``fragment`` (a complete fragment shader drawing ``material``'s
    ``output``, front and back faces chosen by gl_FrontFacing) or ``compute`` (a
    complete compute shader baking ``material``'s ``output``/``side`` into an
    rgba32f image; GLSL 4.30 and later).  ``material`` defaults to the first
    that has the output.  ``alternative``: which path of every alternative
    fragment is emitted ("a" or "b").  Raises MatcError (E901) for requests
    that cannot be met."""
    if version not in VERSIONS:
        raise _usage(f"GLSL version {version} is not supported (use one of {', '.join(VERSIONS)})")
    if form not in FORMS:
        raise _usage(f"GLSL form {form!r} is not one of {', '.join(FORMS)}")
    if form == "compute" and int(version) < COMPUTE_MIN_VERSION:
        raise _usage(f"compute shaders need GLSL {COMPUTE_MIN_VERSION} or later; use "
                     f"--glsl-version 450, or --glsl-form fragment with {version}")
    if side not in ("front", "back"):
        raise _usage(f"side {side!r} is neither front nor back")
    if alternative not in ("a", "b"):
        raise _usage(f"alternative {alternative!r} is neither a nor b")
    names = [m.name for m in program.materials]
    if material is not None and material not in names:
        raise _usage(f"no material '{material}' (have: {', '.join(names) or 'none'})")
    keep, target = None, None
    if form != "functions":
        target, keep = _chosen_sides(program, form, material, output, side)
        program = Program(tuple(m for m in program.materials if m.name == target), program.source)
    functions, needs = _functions(program, alternative, keep)
    return _assemble(program, version, form, functions, needs, target, output, side,
                     alternative, source_name, context)


# --------------------------------------------------------------------------- assembly

_FRAG_OUT = "matc_frag_color"
_IMAGE = "matc_image"


def _struct(members) -> str:
    width = max(len(f"    {t} {n};") for n, t, _ in members)
    lines = [f"    {t} {n};".ljust(width) + f"  // {what}" for n, t, what in members]
    return "struct MatcSurface\n{\n" + "\n".join(lines) + "\n};\n"


def _fragment_main(version, members, functions, target, output):
    loc = int(version) >= 410       # explicit input locations: GLSL 4.10 (separate shader objects)
    decls, inputs, assigns = [], [], []
    for k, (n, t, _) in enumerate(members):
        var = f"matc_in_{n}"
        decls.append((f"layout(location = {k}) " if loc else "") + f"in {t} {var};")
        inputs.append({"name": var, "type": t, "member": n, "location": k if loc else None})
        assigns.append(f"    s.{n} = {var};")
    by_side = {sf.side: sf.name for sf, _ in functions if sf.label == output}
    body = ["void main()", "{", "    MatcSurface s;", *assigns]
    def draw(side):
        return f"{_FRAG_OUT} = vec4({by_side[side]}(s), 1.0);"
    if len(by_side) == 2:
        body += ["    if (gl_FrontFacing)", f"        {draw('front')}", "    else", f"        {draw('back')}"]
    else:
        (side,) = by_side
        body += [f"    if ({'!' if side == 'front' else ''}gl_FrontFacing)",
                 "        discard;   // the side the output does not link is invisible",
                 f"    {draw(side)}"]
    body.append("}")
    src = "\n".join(decls) + f"\nlayout(location = 0) out vec4 {_FRAG_OUT};\n\n" + "\n".join(body) + "\n"
    info = {"inputs": inputs, "output": {"name": _FRAG_OUT, "type": "vec4", "location": 0},
            "draws": by_side}
    return src, info


def _points_main(members, functions):
    """Compute shader over a buffer of surfaces: the evaluator's contract (values
    at given points), used by matc.gl_engine and usable by any engine."""
    floats = [(n, 3 if t == "vec3" else 1) for n, t, _ in members]
    stride = sum(k for _, k in floats)
    reads, off = [], 0
    for n, k in floats:
        if k == 3:
            reads.append(f"    s.{n} = vec3(matc_points[b + {off}], matc_points[b + {off + 1}], "
                         f"matc_points[b + {off + 2}]);")
        else:
            reads.append(f"    s.{n} = matc_points[b + {off}];")
        off += k
    (sf, _), = functions
    src = f"""layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer MatcPoints {{ float matc_points[]; }};
layout(std430, binding = 1) writeonly buffer MatcValues {{ float matc_values[]; }};
uniform uint matc_count;

void main()
{{
    uint i = gl_GlobalInvocationID.x;
    if (i >= matc_count)
        return;
    uint b = i * {stride}u;
    MatcSurface s;
{chr(10).join(reads)}
    vec3 v = {sf.name}(s);
    matc_values[3u * i] = v.x;
    matc_values[3u * i + 1u] = v.y;
    matc_values[3u * i + 2u] = v.z;
}}
"""
    info = {"local_size": [64, 1, 1], "points": {"binding": 0, "stride_floats": stride,
                                                  "layout": [{"member": n, "floats": k} for n, k in floats]},
            "values": {"binding": 1, "floats_per_point": 3}, "count_uniform": "matc_count",
            "function": sf.name}
    return src, info


def _layer_expr(source, layer: str) -> str:
    """GLSL for a bake-context layer source (context.POINT_LAYERS or constants)."""
    if isinstance(source, tuple):
        return vec3_literal(source * 3 if len(source) == 1 else source)
    return {"u": "vec3(u)", "v": "vec3(v)", "x": "vec3(s.position.x)", "y": "vec3(s.position.y)",
            "z": "vec3(s.position.z)", "position": "s.position", "normal": "s.normal"}[source]


def _compute_main(members, functions, needs, context):
    """Compute shader baking one side into an image over the bake plane of
    matc.context (pixel (x, y) of W x H: u = (x + 0.5)/W, v = 1 - (y + 0.5)/H,
    position (u, v, 0)); normal and view are uniforms, layers come from the
    context's layer sources."""
    (sf, _), = functions
    layers = getattr(context, "layers", None)
    if layers is None:
        from ..context import DEFAULT_LAYERS as layers
    sets = []
    for layer in needs.layers:
        src = layers.get(layer)
        if src is None:
            raise MatcError([diag("E700", f"the material reads geometry layer {layer!r}, which the bake "
                                          f"context does not provide; give it with --layer {layer}=SOURCE")])
        sets.append(f"    s.{layer_field(layer)} = {_layer_expr(src, layer)};")
    normal = getattr(context, "normal", (0.0, 0.0, 1.0))
    view = getattr(context, "view", (0.0, 0.0, 1.0))
    lx, ly = LOCAL_SIZE
    src = f"""layout(local_size_x = {lx}, local_size_y = {ly}) in;
layout(rgba32f, binding = 0) uniform writeonly image2D {_IMAGE};
uniform vec3 matc_bake_normal = {vec3_literal(normal)};
uniform vec3 matc_bake_view = {vec3_literal(view)};

// The bake plane of matc.context: row 0 of the image is the top (v near 1).
MatcSurface matc_bake_surface(ivec2 p, ivec2 size)
{{
    MATC_PRECISE float u = (float(p.x) + 0.5) / float(size.x);
    MATC_PRECISE float v = 1.0 - (float(p.y) + 0.5) / float(size.y);
    MatcSurface s;
    s.position = vec3(u, v, 0.0);
    s.normal = matc_bake_normal;
    s.view = matc_bake_view;
{chr(10).join(sets)}
    return s;
}}

void main()
{{
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = imageSize({_IMAGE});
    if (p.x >= size.x || p.y >= size.y)
        return;
    imageStore({_IMAGE}, p, vec4({sf.name}(matc_bake_surface(p, size)), 1.0));
}}
"""
    info = {"local_size": [lx, ly, 1], "image": {"name": _IMAGE, "format": "rgba32f", "binding": 0,
                                                  "row0": "top"},
            "uniforms": [{"name": "matc_bake_normal", "type": "vec3", "default": list(normal)},
                         {"name": "matc_bake_view", "type": "vec3", "default": list(view)}],
            "function": sf.name}
    return src, info


def _assemble(program, version, form, functions, needs, target, output, side, alternative,
              source_name, context=None) -> GlslResult:
    from .. import __version__
    members = _surface_members(needs)
    parts = []
    complete = form != "functions"
    if complete:
        parts.append(f"#version {version} core\n")
    src_note = f" from {source_name}" if source_name else ""
    parts.append(f"// Generated by matc {__version__}{src_note}: GLSL {version} core, form {form}.\n"
                 "// Interface: matc-glsl(7); as JSON: matc compile --target glsl --interface-out.\n")
    parts.append(_precise_define(version))
    parts.append(_struct(members))
    if needs.uniforms:
        parts.append("".join(u["declaration"] + "\n" for u in needs.uniforms.values()))
    for name in HELPERS:           # fixed order: deterministic output
        if name in needs.helpers:
            parts.append(HELPERS[name].code)
    for sf, code in functions:
        parts.append(code)
    interface = {
        "matc_glsl_interface": INTERFACE_VERSION,
        "glsl_version": f"{version} core",
        "form": form,
        "alternative": alternative,
        "precise_macro": "MATC_PRECISE",
        "surface": {"struct": "MatcSurface",
                    "members": [{"name": n, "type": t, "meaning": w} for n, t, w in members]},
        "layers": [{"layer": layer, "member": layer_field(layer)} for layer in needs.layers],
        "uniforms": [{k: v for k, v in u.items() if k != "declaration"} for u in needs.uniforms.values()],
        "functions": [{"material": sf.material, "output": sf.label, "side": sf.side, "name": sf.name,
                       "returns": "vec3", "same_as": sf.same_as} for sf, _ in functions],
    }
    if form == "fragment":
        src, info = _fragment_main(version, members, functions, target, output)
        parts.append(src)
        interface["fragment"] = info
    elif form == "points":
        src, info = _points_main(members, [(sf, c) for sf, c in functions if sf.side == side])
        parts.append(src)
        interface["points"] = info
    elif form == "compute":
        src, info = _compute_main(members, [(sf, c) for sf, c in functions if sf.side == side], needs,
                                  context)
        parts.append(src)
        interface["compute"] = info
    return GlslResult("\n".join(parts), interface)


def interface_json(result: GlslResult) -> str:
    return json.dumps(result.interface, indent=2, sort_keys=False) + "\n"


def emit_glsl_cli(program: Program, *, version: str = "450", form: str = "functions",
                  interface_out: Optional[str] = None, **kw) -> bytes:
    """``matc compile --target glsl``: the source, writing the interface JSON to
    ``interface_out`` (atomically) when given."""
    res = emit_glsl(program, version=version, form=form, source_name=program.source, **kw)
    if interface_out:
        from ..atomic import write_atomic
        write_atomic(interface_out, interface_json(res).encode("utf-8"))
    return res.source.encode("utf-8")


# --------------------------------------------------------------------------- noise

def _noise_constants() -> dict:
    """The noise tables of matc/noise.py, read from its source: that module is
    the one definition, but importing it loads numpy, which ``matc compile``
    must not.  Only module-level assignments of literals (and arithmetic on
    them) are read."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(__file__).resolve().parent.parent / "noise.py").read_text("utf-8"))
    env: dict = {}

    def value(node):
        if isinstance(node, ast.BinOp):
            a, b = value(node.left), value(node.right)
            ops = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,
                   ast.Div: lambda: a / b}
            return ops[type(node.op)]()
        if isinstance(node, ast.Name):
            return env[node.id]
        return ast.literal_eval(node)

    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id.isupper()):
            try:
                env[node.targets[0].id] = value(node.value)
            except (ValueError, KeyError, TypeError, SyntaxError):
                pass    # a numpy expression (the module's private arrays)
    return env


def _int_array(name: str, values) -> str:
    rows = [", ".join(str(v) for v in values[i:i + 16]) for i in range(0, len(values), 16)]
    body = ",\n    ".join(rows)
    return f"const int {name}[{len(values)}] = int[{len(values)}](\n    {body});\n"


def _noise_helpers() -> dict[str, Helper]:
    k = _noise_constants()
    period = k["PERIOD"]
    assert period == len(k["PERM"]) == 256, "the GLSL noise masks with & 255"
    grads = [c for g in k["GRADIENTS"] for c in g]
    sx, sy, sz = k["POINT_JITTER_SALT"]
    P = float_literal(float(period))
    js = float_literal(k["POINT_JITTER_SCALE"])
    vs = float_literal(k["POINT_VALUE_SCALE"])
    common = (
        "// Noise tables: matc/noise.py (Perlin's improved-noise permutation and gradients).\n"
        + _int_array("matc_perm", k["PERM"]) + _int_array("matc_grad", grads) + f"""
// x mod {period} in [0, {period}), exactly, as noise.wrap: fmod by a power of two is
// x - {period} * trunc(x / {period}), every step exact (GLSL's mod() is not fmod).
float matc_wrap(float x)
{{
    MATC_PRECISE float r = x - {P} * trunc(x / {P});
    if (r < 0.0)
        r = r + {P};
    return r >= {P} ? 0.0 : r;
}}

int matc_hash3(int i, int j, int k)
{{
    return matc_perm[(matc_perm[(matc_perm[i & 255] + j) & 255] + k) & 255];
}}
""")
    perlin = """\
float matc_fade1(float t)
{
    MATC_PRECISE float r = t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    return r;
}

float matc_lerp1(float t, float a, float b)
{
    MATC_PRECISE float r = a + t * (b - a);
    return r;
}

float matc_corner(ivec3 c, vec3 f, int di, int dj, int dk)
{
    int g = (matc_hash3(c.x + di, c.y + dj, c.z + dk) & 15) * 3;
    MATC_PRECISE float r = float(matc_grad[g]) * (f.x - float(di))
                         + float(matc_grad[g + 1]) * (f.y - float(dj))
                         + float(matc_grad[g + 2]) * (f.z - float(dk));
    return r;
}

// Improved Perlin noise in [-1, 1], as noise.perlin; p already wrapped.
float matc_perlin(vec3 p)
{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl);
    MATC_PRECISE vec3 f = p - fl;
    float u = matc_fade1(f.x), v = matc_fade1(f.y), w = matc_fade1(f.z);
    float x0 = matc_lerp1(u, matc_corner(c, f, 0, 0, 0), matc_corner(c, f, 1, 0, 0));
    float x1 = matc_lerp1(u, matc_corner(c, f, 0, 1, 0), matc_corner(c, f, 1, 1, 0));
    float x2 = matc_lerp1(u, matc_corner(c, f, 0, 0, 1), matc_corner(c, f, 1, 0, 1));
    float x3 = matc_lerp1(u, matc_corner(c, f, 0, 1, 1), matc_corner(c, f, 1, 1, 1));
    float n = matc_lerp1(w, matc_lerp1(v, x0, x1), matc_lerp1(v, x2, x3));
    return clamp(n, -1.0, 1.0);
}
"""
    point = f"""\
// Cell noise in [0, 1], as noise.point: the value of the nearest jittered
// feature point of the 27 cells around p's (ties: the first, z then y then x).
float matc_point(vec3 p)
{{
    vec3 fl = floor(p);
    ivec3 c = ivec3(fl);
    MATC_PRECISE vec3 f = p - fl;
    float best = uintBitsToFloat(0x7f800000u);
    float value = 0.0;
    for (int dk = -1; dk <= 1; dk++)
        for (int dj = -1; dj <= 1; dj++)
            for (int di = -1; di <= 1; di++) {{
                int h = matc_hash3(c.x + di, c.y + dj, c.z + dk);
                MATC_PRECISE vec3 d = (vec3(float(di), float(dj), float(dk))
                    + vec3(float(matc_perm[(h + {sx}) & 255]), float(matc_perm[(h + {sy}) & 255]),
                           float(matc_perm[(h + {sz}) & 255])) * {js}) - f;
                MATC_PRECISE float dd = d.x * d.x + d.y * d.y + d.z * d.z;
                if (dd < best) {{
                    best = dd;
                    value = float(matc_perm[(h + {k['POINT_VALUE_SALT']}) & 255]) * {vs};
                }}
            }}
    return clamp(value, 0.0, 1.0);
}}
"""
    kinds = {}
    for kind, base, expr in ((0, "matc_perlin", "n * 0.5 + 0.5"), (1, "matc_perlin", "n"),
                             (2, "matc_point", "n"), (3, "matc_point", "n * 2.0 - 1.0")):
        kinds[f"matc_noise{kind}"] = Helper(f"""\
// Noise fragment type {kind}: NaN where a coordinate is not finite (no lattice cell).
vec3 matc_noise{kind}(vec3 p)
{{
    if (any(isnan(p)) || any(isinf(p)))
        return vec3({NAN});
    float n = {base}(vec3(matc_wrap(p.x), matc_wrap(p.y), matc_wrap(p.z)));
    MATC_PRECISE float r = {expr};
    return vec3(r);
}}
""", (base,))
    return {"matc_noise_common": Helper(common),
            "matc_perlin": Helper(perlin, ("matc_noise_common",)),
            "matc_point": Helper(point, ("matc_noise_common",)),
            **kinds}


HELPERS.update(_noise_helpers())


def _noise(e: _Emit, f) -> str:
    return e.local(f, f"{e.needs.helper(f'matc_noise{int(f.type)}')}({e.link(f.mapping)})")


EMITTERS[FragmentType.NOISE] = _noise


# --------------------------------------------------------------------------- the surface

def _view(e: _Emit, f) -> str:
    return "s.view"


EMITTERS[FragmentType.VIEW] = _view
