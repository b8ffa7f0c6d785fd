"""The GLSL back-end: each output side of each material as a self-contained
GLSL function, plus the helpers it needs (emitted once) and a documented
interface (``MatcSurface`` and the scene uniforms), also as JSON.

What a fragment computes is defined by ``matc.semantics.rules`` and the evaluator;
this module only writes the same arithmetic down in GLSL, in the same order,
so that a float32 GPU gets the float32 evaluator's answer:

* constants are float32 literals that round-trip exactly (NaN, inf, -0.0 and
  subnormals as ``uintBitsToFloat``: GLSL has no literal for them, and drivers
  may flush subnormal literals);
* locals are ``MATC_PRECISE`` (``precise`` from GLSL 4.00), so the driver
  cannot fuse ``a*b + c`` into an fma that rounds once and so moves the
  overflow threshold;
* helpers spell out what GLSL's built-ins leave open (``min`` with NaN, the
  sign of zero) and what compilers fold wrongly (``x / 0.0`` to 0.0);
* a constant subgraph is the folder's value as a literal, at -O0 too.

Forms: ``functions`` (to paste into an engine's shader), ``fragment`` (a
complete fragment shader) and ``compute`` (a complete compute shader baking
one output side into an image).  See matc-glsl(7).
"""
from __future__ import annotations

import json
import math
import re
import struct
from typing import Callable, NamedTuple, Optional

from matc.diagnostics import MatcError, diag
from matc.display import display
from matc.ir.fragments import (Blender, BlendType, Clamp, Color, Fragment, FragmentType, Material, Matrix,
                  Output, Program, Ramp, RampType, refs)
from matc.passes.fold import known_constants
from matc.semantics.rules import BLEND_OPS, CLAMP_GLSL, matrix_rows

VERSIONS = ("330", "450")
FORMS = ("functions", "fragment", "compute", "points")
INTERFACE_VERSION = 1
#: compute shaders need GLSL 4.30 (glslang refuses them before 4.20 even with extensions)
COMPUTE_MIN_VERSION = 430
LOCAL_SIZE = (8, 8)


class GlslResult(NamedTuple):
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


def _f32(bits: int):
    from fractions import Fraction
    return Fraction(struct.unpack("<f", struct.pack("<I", bits))[0])


def _nearest_float32_exact(d, f: float) -> bool:
    """Whether the decimal ``d`` lies strictly inside the rounding interval of the
    finite, non-zero float32 ``f``, so that every correct parser (strtof, or
    strtod and then a cast) reads ``d`` as ``f``."""
    from fractions import Fraction
    bits = float32_bits(abs(f))
    mag, d = Fraction(abs(f)), abs(d)
    below = _f32(bits - 1)
    above = _f32(bits + 1) if bits < 0x7F7FFFFF else mag + (mag - below)   # FLT_MAX: same spacing
    return (below + mag) / 2 < d < (above + mag) / 2 and (d > 0) == (f != 0)


def _fraction(text: str):
    from fractions import Fraction
    return Fraction(text)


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
        if to_float32(float(s)) == f and _nearest_float32_exact(_fraction(s), f):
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


def comment_text(s: str) -> str:
    """Text from an input (a binding or layer name, a file name) as a GLSL
    comment may hold it: printable ASCII on one line (a newline shows as
    ``\\n``, so no name can end the comment and become shader code)."""
    return display(s).encode("ascii", "backslashreplace").decode("ascii")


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

class Helper(NamedTuple):
    code: str
    deps: tuple = ()


NAN = "uintBitsToFloat(0x7fc00000u)"

_BASE_HELPERS: dict[str, Helper] = {
    "matc_fade": Helper("""\
// Blender FADE: A*c + B*(1 - c), but exactly A where c == 1 and exactly B where
// c == 0, so that an inf or NaN on the input faded out does not leak (inf * 0).
vec3 matc_fade(vec3 a, vec3 b, vec3 c)
{
    MATC_PRECISE vec3 m = a * c + b * (1.0 - c);
    return mix(mix(m, b, equal(c, vec3(0.0))), a, equal(c, vec3(1.0)));
}
"""),
    "matc_divide": Helper("""\
// Blender DIVIDE: IEEE 754 division.  Compilers fold a division by a constant
// 0.0, or of one, to 0.0 (Mesa does, in precise code too); here x / 0 is a
// signed infinity, 0 / x a signed zero, 0 / 0 and inf / inf NaN, and NaN
// propagates.  Only finite, non-zero operands reach the driver's division.
float matc_divide1(float a, float b)
{
    uint sign = (floatBitsToUint(a) ^ floatBitsToUint(b)) & 0x80000000u;
    if (isnan(a) || isnan(b) || (a == 0.0 && b == 0.0) || (isinf(a) && isinf(b)))
        return uintBitsToFloat(0x7fc00000u);
    if (b == 0.0 || isinf(a))
        return uintBitsToFloat(sign | 0x7f800000u);
    if (a == 0.0 || isinf(b))
        return uintBitsToFloat(sign);
    MATC_PRECISE float q = a / b;
    return q;
}
vec3 matc_divide(vec3 a, vec3 b)
{
    return vec3(matc_divide1(a.x, b.x), matc_divide1(a.y, b.y), matc_divide1(a.z, b.z));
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

class Needs:
    """Everything the emitted functions read, collected while emitting, so that
    only that is declared."""

    def __init__(self):
        self.helpers: dict = {}         # name -> None (an ordered set)
        self.layers: dict = {}          # layer name -> None
        self.uniforms: dict = {}        # uniform name -> declaration and interface entry
        self.bitmaps: dict = {}         # bitmap node id -> None

    def helper(self, name: str) -> str:
        for d in helpers()[name].deps:
            self.helper(d)
        self.helpers.setdefault(name, None)
        return name


class _Emit:
    """The body of one side's function: one precise local per fragment, in
    dependency order, constants written where they are used."""

    def __init__(self, material: Material, needs: Needs, context):
        self.m = material
        self.needs = needs
        self.context = context
        self.current = None     # the fragment id being emitted
        self.lines: list[str] = []
        self.expr: dict[int, str] = {}
        self.n = 0

    def link(self, ref) -> str:
        return "vec3(0.0)" if ref is None else self.expr[ref]

    def local(self, frag: Fragment, value: Optional[str]) -> str:
        name = f"t{self.n}"
        self.n += 1
        note = f"   // {comment_text(frag.name)}" if frag.name else ""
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
            if state.get(i) == 2:
                continue
            frag = self.m.fragments.get(i)
            # The pipeline's checks make these impossible; an API caller gets a
            # diagnostic, not a traceback.
            if frag is None:
                raise MatcError([diag("E206", f"link to fragment {i}, which does not exist")])
            if isinstance(frag, Output):
                raise MatcError([diag("E211", "a link to an output fragment", frag.span)])
            state[i] = 1
            stack.append((i, True))
            for r in reversed(self.inputs(i, frag)):
                if state.get(r) == 1:
                    raise MatcError([diag("E300", f"fragment {r} depends on itself",
                                          self.m.fragments[r].span)])
                if not state.get(r):
                    stack.append((r, False))
        return out

    def inputs(self, fid: int, frag: Fragment) -> list:
        """The links whose values ``frag`` reads, as evaluate.reads: a non-fade
        blender ignores its control, an alternative reads only its chosen path."""
        if isinstance(frag, Blender) and frag.type != BlendType.FADE:
            return [r for r in (frag.data_a, frag.data_b) if r is not None]
        if frag.TYPE == FragmentType.ALTERNATIVE:
            chosen = chosen_path(frag, fid, self.context)
            return [] if chosen is None else [chosen]
        if isinstance(frag, Matrix) and not any(matrix_rows(frag)):
            return []
        return list(refs(frag))

    def run(self, root: int) -> str:
        # Every fragment whose value the folder knows (a constant subgraph, at
        # -O0 too) is written as that value, float64 rounded once, exactly as
        # the evaluator takes it: -O0 and -O1 give the same shader values.
        consts = known_constants(self.m)
        for i in self.order(root):
            frag = self.m.fragments[i]
            self.current = i
            if i in consts:
                self.expr[i] = vec3_literal(consts[i])
                continue
            self.expr[i] = EMITTERS[frag.TYPE](self, frag)
        return self.expr[root]


# --------------------------------------------------------------------------- per fragment type

def _color(e: _Emit, f: Color) -> str:
    return vec3_literal(f.rgb)


def _blender(e: _Emit, f: Blender) -> str:
    op = BLEND_OPS[f.type]
    if op.glsl.startswith("matc_"):
        e.needs.helper(op.glsl.split("(", 1)[0])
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
        elif pos32[k + 1] == math.inf or pos32[k] == -math.inf:
            # semantics.ramp_weight: an infinite end leaves the finite end's colour
            body = f"{out} = {c0 if pos32[k + 1] == math.inf else c1};"
        else:
            t = f"(v - {p0}) / ({p1} - {p0})"
            body = f"MATC_PRECISE float t = {t}; "
            if f.type == RampType.SMOOTH:
                body += "t = t * t * (3.0 - 2.0 * t); "
            # semantics.ramp_mix: a weight of exactly 0 or 1 selects
            body += f"{out} = t == 0.0 ? {c0} : t == 1.0 ? {c1} : {c0} * (1.0 - t) + {c1} * t;"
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
#: not change with the material), then one vec3 per geometry layer read.
SURFACE_MEMBERS = (
    ("position", "vec3", "surface position (the evaluator's points['position'])"),
    ("normal", "vec3", "unit shading normal of the side being shaded (flipped on back faces)"),
    ("eye", "vec3", "unit vector from the point towards the viewer"),
    ("view", "vec3", "the shading normal in eye space, (0, 0, 1) facing the camera: the view fragment"),
)


class SideFunction(NamedTuple):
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


def _functions(program: Program, context, keep=None):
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
            e = _Emit(m, needs, context)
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
                        f"geometry layer '{comment_text(layer)}' (XYZ as is; a scalar layer in all three)"))
    return members


def _precise_define(version: str) -> str:
    if int(version) >= 400:
        return "#ifndef MATC_PRECISE\n#define MATC_PRECISE precise\n#endif\n"
    # GLSL 3.30 has no 'precise' (and glslang rejects it from ARB_gpu_shader5 there):
    # see matc-glsl(7) on fused multiply-adds.
    return "#ifndef MATC_PRECISE\n#define MATC_PRECISE\n#endif\n"


def _usage(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


def _chosen_sides(program: Program, form: str, material, output, side) -> tuple[str, list[str]]:
    """(material, function names) of a complete shader: the asked side, or for
    the fragment form both sides of the output (whichever it links)."""
    have = [(m.name, label, sd, same) for m, label, sd, _, same in _sides(program)
            if (material is None or m.name == material) and label == output]
    names = [n for n, _, sd, _ in have if sd == side or form == "fragment"]
    if not names:
        what = f"material '{material}'" if material else "the program"
        which = "a linked side" if form == "fragment" else f"a {side} side"
        raise _usage(f"{what} has no {output!r} output with {which} to build a complete "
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
              alternative: Optional[str] = None, source_name: Optional[str] = None,
              context=None) -> GlslResult:
    """GLSL for ``program``.  ``form``: ``functions`` (every output side of every
    material), ``fragment`` (a complete fragment shader drawing ``material``'s
    ``output``, front and back faces chosen by gl_FrontFacing), ``compute`` (a
    complete compute shader baking ``material``'s ``output``/``side`` into an
    rgba32f image) or ``points`` (a compute shader over a buffer of surfaces);
    the last two need GLSL 4.30.  ``material`` defaults to the first that has
    the output.  ``context`` (a matc.runtime.context.BakeContext, default the default
    one) gives the uniforms' initial values, the compute form's layer sources
    and which path each alternative takes; ``alternative`` ("a" or "b")
    overrides its choice for every alternative.  Raises MatcError (E901) for
    requests that cannot be met, E700 for a layer the compute form's context
    lacks."""
    if version not in VERSIONS:
        raise _usage(f"GLSL version {version} is not supported (use one of {', '.join(VERSIONS)})")
    if form not in FORMS:
        raise _usage(f"GLSL form {form!r} is not one of {', '.join(FORMS)}")
    if form in ("compute", "points") and int(version) < COMPUTE_MIN_VERSION:
        raise _usage(f"compute shaders need GLSL {COMPUTE_MIN_VERSION} or later; use "
                     f"--glsl-version 450, or --glsl-form fragment with {version}")
    if side not in ("front", "back"):
        raise _usage(f"side {side!r} is neither front nor back")
    if alternative not in (None, "a", "b"):
        raise _usage(f"alternative {alternative!r} is neither a nor b")
    names = [m.name for m in program.materials]
    if material is not None and material not in names:
        raise _usage(f"no material '{material}' (have: {', '.join(names) or 'none'})")
    context = _scene(context)
    if alternative is not None:
        context = context.replace(alternative=alternative)
    keep, target = None, None
    if form != "functions":
        target, keep = _chosen_sides(program, form, material, output, side)
        # The first material of that name: a JSON or byte-stream input may hold
        # several of one name, and a complete shader draws one.
        program = Program(tuple(m for m in program.materials if m.name == target)[:1], program.source)
    functions, needs = _functions(program, context, keep)
    return _assemble(version, form, functions, needs, output, side, source_name, context)


# --------------------------------------------------------------------------- assembly

_FRAG_OUT = "matc_frag_color"
_IMAGE = "matc_image"


def _struct(members) -> str:
    width = max(len(f"    {t} {n};") for n, t, _ in members)
    lines = [f"    {t} {n};".ljust(width) + f"  // {what}" for n, t, what in members]
    return "struct MatcSurface\n{\n" + "\n".join(lines) + "\n};\n"


def _fragment_main(version, members, functions, output):
    loc = int(version) >= 410       # explicit input locations: GLSL 4.10 (separate shader objects)
    decls, inputs, assigns = [], [], []
    for k, (n, t, _) in enumerate(members):
        var = f"matc_in_{n}"
        decls.append((f"layout(location = {k}) " if loc else "") + f"in {t} {var};")
        inputs.append({"name": var, "type": t, "member": n, "location": k if loc else None})
        if n in ("normal", "view"):
            # the side being shaded: a back face is shaded with the flipped normal
            assigns.append(f"    s.{n} = gl_FrontFacing ? {var} : -{var};")
        else:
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
    at given points), used by matc.runtime.gl_engine and usable by any engine."""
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


def bake_directions(context, side: str):
    """(normal, eye, view) of the bake plane, as evaluate.plane_points computes
    them (float64, then float32 in the shader): on the back side the plane is
    seen from behind, so normal and eye are flipped."""
    from matc.runtime.context import eye_frame, normalize
    normal = normalize(context.normal, "normal")
    eye = normalize(context.view, "view direction")
    if side == "back":
        normal = tuple(-c for c in normal)
        eye = tuple(-c for c in eye)
    axes = eye_frame(eye, context.up)
    view = tuple(sum(normal[i] * axis[i] for i in range(3)) for axis in axes)
    return normal, eye, view


def _compute_main(members, functions, needs, context, side):
    """Compute shader baking one side into an image over the bake plane of
    evaluate.plane_points (pixel (x, y) of W x H: u = (x + 0.5)/W, v = 1 - (y +
    0.5)/H, position (u, v, 0)), one sample per pixel; layers come from the
    context's layer sources, normal, eye and view are uniforms."""
    (sf, _), = functions
    sets = []
    for layer in needs.layers:
        src = context.layers.get(layer)
        if src is None:
            raise MatcError([diag("E700", f"the material reads geometry layer '{layer}', which the bake "
                                          f"context lacks; give it a source in a scene file (--scene), "
                                          f"e.g. \"layers\": {{\"{layer}\": \"u\"}}")])
        sets.append(f"    s.{layer_field(layer)} = {_layer_expr(src, layer)};")
    normal, eye, view = bake_directions(context, side)
    lx, ly = LOCAL_SIZE
    uniforms = [("matc_bake_normal", normal), ("matc_bake_eye", eye), ("matc_bake_view", view)]
    decls = "".join(f"uniform vec3 {n} = {_const('vec3', v)};\n" for n, v in uniforms)
    src = f"""layout(local_size_x = {lx}, local_size_y = {ly}) in;
layout(rgba32f, binding = 0) uniform writeonly image2D {_IMAGE};
{decls}
// The bake plane of evaluate.plane_points; row 0 of the image is the top (v near 1).
MatcSurface matc_bake_surface(ivec2 p, ivec2 size)
{{
    MATC_PRECISE float u = (float(p.x) + 0.5) / float(size.x);
    MATC_PRECISE float v = (float(size.y - p.y) - 0.5) / float(size.y);
    MatcSurface s;
    s.position = vec3(u, v, 0.0);
    s.normal = matc_bake_normal;
    s.eye = matc_bake_eye;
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
            "uniforms": [{"name": n, "type": "vec3", "value": list(v)} for n, v in uniforms],
            "side": side, "function": sf.name}
    return src, info


def _assemble(version, form, functions, needs, output, side, source_name, context) -> GlslResult:
    from matc import __version__
    members = _surface_members(needs)
    parts = []
    complete = form != "functions"
    if complete:
        parts.append(f"#version {version} core\n")
    # Only the base name, as printable ASCII: the header does not depend on where
    # the input lies, and no file name can break the comment or the shader.
    base = comment_text(source_name.replace("\\", "/").rsplit("/", 1)[-1]) if source_name else ""
    src_note = f" from {base}" if base else ""
    parts.append(f"// Generated by matc {__version__}{src_note}: GLSL {version} core, form {form}.\n"
                 "// Interface: matc-glsl(7); as JSON: matc compile --target glsl --interface-out.\n")
    parts.append(_precise_define(version))
    parts.append(_struct(members))
    if needs.uniforms:
        parts.append("".join(u["declaration"] + "\n" for u in needs.uniforms.values()))
    for name, helper in helpers().items():     # fixed order: deterministic output
        if name in needs.helpers:
            parts.append(helper.code)
    for sf, code in functions:
        parts.append(code)
    interface = {
        "matc_glsl_interface": INTERFACE_VERSION,
        "glsl_version": f"{version} core",
        "form": form,
        "alternative": context.alternative,
        "precise_macro": "MATC_PRECISE",
        "surface": {"struct": "MatcSurface",
                    "members": [{"name": n, "type": t, "meaning": w} for n, t, w in members]},
        "layers": [{"layer": layer, "member": layer_field(layer)} for layer in needs.layers],
        "uniforms": [{k: v for k, v in u.items() if k != "declaration"} for u in needs.uniforms.values()],
        "functions": [{"material": sf.material, "output": sf.label, "side": sf.side, "name": sf.name,
                       "returns": "vec3", "same_as": sf.same_as} for sf, _ in functions],
    }
    if form == "fragment":
        src, info = _fragment_main(version, members, functions, output)
        parts.append(src)
        interface["fragment"] = info
    elif form == "points":
        src, info = _points_main(members, [(sf, c) for sf, c in functions if sf.side == side])
        parts.append(src)
        interface["points"] = info
    elif form == "compute":
        src, info = _compute_main(members, [(sf, c) for sf, c in functions if sf.side == side], needs,
                                  context, side)
        parts.append(src)
        interface["compute"] = info
    return GlslResult("\n".join(parts), interface)


#: JSON Schema (draft 2020-12) of the interface JSON, version INTERFACE_VERSION;
#: matc-glsl(7) says what each key means.
_NAME = {"type": "string", "pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}
INTERFACE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "matc GLSL interface",
    "type": "object",
    "required": ["matc_glsl_interface", "glsl_version", "form", "alternative", "precise_macro",
                 "surface", "layers", "uniforms", "functions"],
    "properties": {
        "matc_glsl_interface": {"const": INTERFACE_VERSION},
        "glsl_version": {"enum": [f"{v} core" for v in VERSIONS]},
        "form": {"enum": list(FORMS)},
        "alternative": {"enum": ["a", "b"]},
        "precise_macro": {"const": "MATC_PRECISE"},
        "surface": {"type": "object", "required": ["struct", "members"], "properties": {
            "struct": {"const": "MatcSurface"},
            "members": {"type": "array", "minItems": 4, "items": {
                "type": "object", "required": ["name", "type", "meaning"],
                "properties": {"name": _NAME, "type": {"enum": ["vec3"]}, "meaning": {"type": "string"}}}}}},
        "layers": {"type": "array", "items": {"type": "object", "required": ["layer", "member"],
                                              "properties": {"layer": {"type": "string"}, "member": _NAME}}},
        "uniforms": {"type": "array", "items": {
            "type": "object", "required": ["name", "type", "array", "meaning", "value"],
            "properties": {"name": _NAME, "type": {"enum": ["int", "vec3", "vec4", "sampler2D"]},
                           "array": {"type": ["integer", "null"]}, "meaning": {"type": "string"},
                           "value": {"type": ["integer", "array", "null"]}}}},
        "functions": {"type": "array", "items": {
            "type": "object", "required": ["material", "output", "side", "name", "returns", "same_as"],
            "properties": {"material": {"type": "string"}, "output": {"type": "string"},
                           "side": {"enum": ["front", "back"]}, "name": _NAME, "returns": {"const": "vec3"},
                           "same_as": {"anyOf": [_NAME, {"type": "null"}]}}}},
        "fragment": {"type": "object", "required": ["inputs", "output", "draws"]},
        "compute": {"type": "object", "required": ["local_size", "image", "uniforms", "side", "function"]},
        "points": {"type": "object", "required": ["local_size", "points", "values", "count_uniform",
                                                  "function"]},
    },
    "additionalProperties": False,
}

def interface_json(result: GlslResult) -> str:
    from matc.display import json_safe
    return json_safe(json.dumps(result.interface, indent=2, sort_keys=False)) + "\n"


# --------------------------------------------------------------------------- noise

def _noise_constants() -> dict:
    """The noise tables of matc/semantics/noise.py, read from its source: that module is
    the one definition, but importing it loads numpy, which ``matc compile``
    must not.  Only module-level assignments of literals (and arithmetic on
    them) are read."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(__file__).resolve().parent.parent / "semantics" / "noise.py").read_text("utf-8"))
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
        "// Noise tables: matc/semantics/noise.py (Perlin's improved-noise permutation and gradients).\n"
        + _int_array("matc_perm", k["PERM"]) + _int_array("matc_grad", grads) + f"""
// fmod(x, {period}), in (-{period}, {period}), exactly, as noise.wrap: for a power of
// two it is x - {period} * trunc(x / {period}), every step exact (GLSL's mod() is not
// fmod: it rounds, and its result has the sign of y).
float matc_wrap(float x)
{{
    MATC_PRECISE float r = x - {P} * trunc(x / {P});
    return r;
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
    ivec3 c = ivec3(fl) & 255;      // noise._lattice: the cell, also for negative p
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
    ivec3 c = ivec3(fl) & 255;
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


def _scene_helpers() -> dict[str, Helper]:
    """GLSL for evaluate._Evaluator's light, environment and bitmap code, in
    the same operation order."""
    inv2pi, invpi, two3 = (float_literal(1.0 / (2.0 * math.pi)), float_literal(1.0 / math.pi),
                           float_literal(2.0 / 3.0))
    return {
        "matc_relu": Helper("""\
// np.maximum(x, 0): NaN propagates (GLSL's max() need not), +-0 gives +0.
float matc_relu(float x)
{
    return isnan(x) ? x : (x > 0.0 ? x : 0.0);
}
"""),
        "matc_relu3": Helper("""\
vec3 matc_relu3(vec3 x)
{
    return vec3(matc_relu(x.x), matc_relu(x.y), matc_relu(x.z));
}
""", ("matc_relu",)),
        "matc_dot": Helper("""\
// a.b summed left to right (dot() may be fused or reordered).
float matc_dot(vec3 a, vec3 b)
{
    MATC_PRECISE float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}
"""),
        "matc_lights": Helper("""\
// Light i seen from p: the unit direction towards it and its attenuation.
void matc_light_at(int i, vec3 p, out vec3 L, out float att)
{
    vec4 lv = matc_light_vector[i];
    if (lv.w == 0.0) {
        L = lv.xyz;
        att = 1.0;
        return;
    }
    MATC_PRECISE vec3 d = lv.xyz - p;
    MATC_PRECISE float d2 = matc_dot(d, d);
    MATC_PRECISE float inv = 1.0 / sqrt(d2);
    MATC_PRECISE vec3 dl = d * inv;
    MATC_PRECISE float a = 1.0 / d2;
    L = d2 > 0.0 ? dl : vec3(0.0);
    att = d2 > 0.0 ? a : 0.0;
}

// Direct light at normal n with normal falloff f: (1 - f) of a flat surface,
// max(0, n.L), and f of random normals over the hemisphere, (1 + n.L) / 4.
vec3 matc_direct(vec3 p, vec3 n, float f)
{
    MATC_PRECISE vec3 total = vec3(0.0);
    for (int i = 0; i < matc_light_count && i < 8; i++) {
        vec3 L;
        float att;
        matc_light_at(i, p, L, att);
        MATC_PRECISE float c = matc_dot(n, L);
        MATC_PRECISE float d = (1.0 - f) * matc_relu(c) + f * (1.0 + c) * 0.25;
        MATC_PRECISE float w = d * att;
        total = total + matc_light_color[i] * w;
    }
    return total;
}
""", ("matc_relu", "matc_dot")),
        "matc_sample4": Helper(f"""\
// Bitmap look-up at (u, v), as evaluate's sample: u rightwards, v upwards,
// repeat (v clamps when clamp_v), bilinear between texel centres or the
// nearest texel, texels fetched (so no driver filtering or wrap applies).
// Image row 0 is the top and sits at texel row 0.  NaN/inf coordinates: NaN.
vec4 matc_sample4(sampler2D img, float u, float v, bool filtered, bool clamp_v)
{{
    if (isnan(u) || isinf(u) || isnan(v) || isinf(v))
        return vec4({NAN});
    ivec2 size = textureSize(img, 0);
    int W = size.x, H = size.y;
    MATC_PRECISE float fu = u - floor(u);
    if (fu >= 1.0)
        fu = 0.0;
    MATC_PRECISE float fv;
    if (clamp_v) {{
        fv = clamp(v, 0.0, 1.0);
    }} else {{
        fv = v - floor(v);
        if (fv >= 1.0)
            fv = 0.0;
    }}
    if (!filtered) {{
        MATC_PRECISE float sx = fu * float(W), sy = fv * float(H);
        int ix = min(int(floor(sx)), W - 1);
        int iy = min(int(floor(sy)), H - 1);
        return texelFetch(img, ivec2(ix, H - 1 - iy), 0);
    }}
    MATC_PRECISE float x = fu * float(W) - 0.5;
    MATC_PRECISE float y = fv * float(H) - 0.5;
    float x0 = floor(x), y0 = floor(y);
    MATC_PRECISE float tx = x - x0;
    MATC_PRECISE float ty = y - y0;
    int ix0 = (int(x0) + W) % W;        // x0 >= -1: GLSL's % wants operands >= 0
    int ix1 = (ix0 + 1) % W;
    int iy0, iy1;
    if (clamp_v) {{
        iy0 = clamp(int(y0), 0, H - 1);
        iy1 = clamp(int(y0) + 1, 0, H - 1);
    }} else {{
        iy0 = (int(y0) + H) % H;
        iy1 = (iy0 + 1) % H;
    }}
    int r0 = H - 1 - iy0, r1 = H - 1 - iy1;
    MATC_PRECISE vec4 a = texelFetch(img, ivec2(ix0, r0), 0) * (1.0 - tx) + texelFetch(img, ivec2(ix1, r0), 0) * tx;
    MATC_PRECISE vec4 b = texelFetch(img, ivec2(ix0, r1), 0) * (1.0 - tx) + texelFetch(img, ivec2(ix1, r1), 0) * tx;
    MATC_PRECISE vec4 r = a * (1.0 - ty) + b * ty;
    return r;
}}

"""),
        "matc_sample": Helper(f"""\
// A texture fragment: components of the RGBA bitmap per channel (-1: none, 0).
vec3 matc_sample(sampler2D img, float u, float v, bool filtered, ivec3 comps)
{{
    if (isnan(u) || isinf(u) || isnan(v) || isinf(v))
        return vec3({NAN});
    vec4 t = matc_sample4(img, u, v, filtered, false);
    return vec3(comps.x < 0 ? 0.0 : t[comps.x], comps.y < 0 ? 0.0 : t[comps.y],
                comps.z < 0 ? 0.0 : t[comps.z]);
}}
""", ("matc_sample4",)),
        "matc_trig": Helper(f"""\
// atan2 and asin to about 2e-7 (Cephes' float kernels): GLSL's built-ins are
// only required to be within a few 1e-3 and are, on some drivers, which moves
// environment look-ups by a fraction of a texel.
float matc_atan1(float x)       // |x| <= 1
{{
    MATC_PRECISE float r;
    float off = 0.0;
    MATC_PRECISE float y = x;
    if (x > 0.41421356) {{
        y = (x - 1.0) / (x + 1.0);
        off = {float_literal(math.pi / 4)};
    }}
    MATC_PRECISE float z = y * y;
    r = (((0.0805374449538 * z - 0.138776856032) * z + 0.199777106478) * z - 0.333329491539) * z * y + y;
    return off + r;
}}

float matc_atan2(float y, float x)
{{
    float ax = abs(x), ay = abs(y);
    if (ax == 0.0 && ay == 0.0)
        return (floatBitsToInt(x) < 0 ? {float_literal(math.pi)} : 0.0) * (floatBitsToInt(y) < 0 ? -1.0 : 1.0);
    MATC_PRECISE float a = ay <= ax ? matc_atan1(ay / ax) : {float_literal(math.pi / 2)} - matc_atan1(ax / ay);
    if (x < 0.0)
        a = {float_literal(math.pi)} - a;
    return y < 0.0 || (y == 0.0 && floatBitsToInt(y) < 0) ? -a : a;
}}

float matc_asin(float x)
{{
    float ax = abs(x);
    MATC_PRECISE float z, t;
    bool big = ax > 0.5;
    if (big) {{
        z = 0.5 * (1.0 - ax);
        t = sqrt(z);
    }} else {{
        z = ax * ax;
        t = ax;
    }}
    MATC_PRECISE float r = ((((0.042163199048 * z + 0.024181311049) * z + 0.045470025998) * z
                            + 0.074953002686) * z + 0.16666752422) * z * t + t;
    if (big)
        r = {float_literal(math.pi / 2)} - 2.0 * r;
    return x < 0.0 ? -r : r;
}}
"""),
        "matc_environment": Helper(f"""\
// What the environment shows along unit direction d.
vec3 matc_environment(vec3 d)
{{
    if (matc_env_kind == 0)
        return matc_env_color;
    if (matc_env_kind == 1) {{
        MATC_PRECISE float t = (1.0 + d.z) * 0.5;
        MATC_PRECISE vec3 r = matc_env_ground + (matc_env_zenith - matc_env_ground) * t;
        return r;
    }}
    MATC_PRECISE float u = 0.5 + matc_atan2(d.y, d.x) * {inv2pi};
    MATC_PRECISE float v = 0.5 + matc_asin(clamp(d.z, -1.0, 1.0)) * {invpi};
    return matc_sample4(matc_env_image, u, v, true, true).rgb;
}}

""", ("matc_sample4", "matc_trig")),
        "matc_irradiance": Helper(f"""\
// Ambient light at normal n: the environment's cosine-weighted mean over the
// hemisphere (exact for uniform and sky; precomputed for an image).
vec3 matc_irradiance(vec3 n, float f)
{{
    if (matc_env_kind == 0)
        return matc_env_color;
    if (matc_env_kind == 1) {{
        MATC_PRECISE float nz = n.z * (1.0 - f * 0.5);
        MATC_PRECISE float t = (1.0 + nz * {two3}) * 0.5;
        MATC_PRECISE vec3 r = matc_env_ground + (matc_env_zenith - matc_env_ground) * t;
        return r;
    }}
    return matc_env_irradiance;
}}

"""),
        "matc_reflect": Helper("""\
// The view direction e mirrored about n.
vec3 matc_reflect(vec3 n, vec3 e)
{
    MATC_PRECISE float ne = matc_dot(n, e);
    MATC_PRECISE vec3 r = 2.0 * ne * n - e;
    return r;
}
""", ("matc_dot",)),
        "matc_refract": Helper("""\
// The view direction e refracted into the surface (eta = 1 / refraction index);
// mirrored instead on total internal reflection.
vec3 matc_refract(vec3 n, vec3 e, float eta)
{
    MATC_PRECISE float cosi = matc_dot(n, e);
    MATC_PRECISE float k = 1.0 - eta * eta * (1.0 - cosi * cosi);
    MATC_PRECISE float root = sqrt(matc_relu(k));
    MATC_PRECISE vec3 t = -eta * e + (eta * cosi - root) * n;
    MATC_PRECISE vec3 r = 2.0 * cosi * n - e;
    return k < 0.0 ? r : t;
}
""", ("matc_relu", "matc_dot")),
        "matc_volume": Helper("""\
// Volume: "wrap" lighting per channel, max(0, (n.L + c) / (1 + c)) per light.
vec3 matc_volume(vec3 p, vec3 n, vec3 wrap)
{
    MATC_PRECISE vec3 total = vec3(0.0);
    for (int i = 0; i < matc_light_count && i < 8; i++) {
        vec3 L;
        float att;
        matc_light_at(i, p, L, att);
        MATC_PRECISE float c = matc_dot(n, L);
        MATC_PRECISE vec3 w = matc_relu3((vec3(c) + wrap) / (1.0 + wrap));
        total = total + matc_light_color[i] * w * att;
    }
    return total;
}
""", ("matc_lights", "matc_relu3")),
    }



_HELPERS: dict[str, Helper] = {}


def helpers() -> dict[str, Helper]:
    """Every helper by name, in emission order (a helper after those it calls).
    Built on first use: the noise tables are read from noise.py's source."""
    if not _HELPERS:
        _HELPERS.update(_BASE_HELPERS)
        _HELPERS.update(_scene_helpers())
        _HELPERS.update(_noise_helpers())
    return _HELPERS


def _noise(e: _Emit, f) -> str:
    return e.local(f, f"{e.needs.helper(f'matc_noise{int(f.type)}')}({e.link(f.mapping)})")


EMITTERS[FragmentType.NOISE] = _noise


# --------------------------------------------------------------------------- the surface and the scene

MAX_LIGHTS = 8
ENV_KINDS = {"uniform": 0, "sky": 1, "image": 2}
#: bitmap layer names -> the component of the RGBA bitmap sampler they read
#: (evaluate.Image.channel's conventions; an engine binds a grey image, Y, as
#: R = G = B)
BITMAP_COMPONENTS = {"color_r": 0, "r": 0, "color_g": 1, "g": 1, "color_b": 2, "b": 2,
                     "color_a": 3, "alpha": 3, "a": 3, "y": 0}


def _scene(context):
    """The context the uniforms' defaults come from (matc.runtime.context, numpy-free)."""
    if context is None:
        from matc.runtime.context import BakeContext
        context = BakeContext()
    return context


def const_literal(x: float) -> str:
    """A float32 literal usable in a constant expression (uniform initialisers,
    where uintBitsToFloat is not allowed): like float_literal, with -0.0 as
    ``-0.0``, subnormals as decimals and infinities as an overflowing decimal.
    NaN has none: ``0.0``, and the interface says so (an engine sets it)."""
    f = to_float32(x)
    if f != f:
        return "0.0"
    if f in (math.inf, -math.inf):
        return "1e39" if f > 0 else "-1e39"
    if f == 0.0:
        return "-0.0" if math.copysign(1.0, f) < 0 else "0.0"
    lit = float_literal(f)
    if lit.startswith("uintBits"):       # subnormal
        for p in range(1, 10):
            lit = f"{f:.{p}g}"
            if to_float32(float(lit)) == f:
                break
        if "." not in lit and "e" not in lit:
            lit += ".0"
    return lit


def _const(gtype: str, value) -> str:
    if gtype == "int":
        return str(int(value))
    if gtype in ("vec3", "vec4"):
        return f"{gtype}({', '.join(const_literal(c) for c in value)})"
    raise AssertionError(gtype)


def _uniform(e: _Emit, name: str, gtype: str, meaning: str, value=None, array: int = 0):
    """Declare a uniform once.  ``value``: its value under the context the code
    is emitted for (a Python number, triple, or list of them for an array),
    written as the initialiser and kept in the interface, where an engine (and
    matc.runtime.gl_engine) reads what to set."""
    if name not in e.needs.uniforms:
        decl = f"uniform {gtype} {name}" + (f"[{array}]" if array else "")
        if value is not None:
            init = (f"{gtype}[{array}]({', '.join(_const(gtype, v) for v in value)})" if array
                    else _const(gtype, value))
            decl += f" = {init}"
        jv = value
        if array and value is not None:
            jv = [list(v) for v in value]
        elif isinstance(value, tuple):
            jv = list(value)
        e.needs.uniforms[name] = {"declaration": decl + ";", "name": name, "type": gtype,
                                  "array": array or None, "meaning": meaning, "value": jv}
    return name


def _lights_uniforms(e: _Emit):
    from matc.runtime.context import normalize
    ctx = _scene(e.context)
    if len(ctx.lights) > MAX_LIGHTS:
        raise _usage(f"the GLSL interface holds {MAX_LIGHTS} lights; the context has {len(ctx.lights)}")
    lights = list(ctx.lights)
    vecs, cols = [], []
    for li in lights:
        v = normalize(li.vector, "light direction") if li.kind == "directional" else li.vector
        vecs.append(tuple(float(c) for c in v) + (1.0 if li.kind == "point" else 0.0,))
        cols.append(tuple(float(c) for c in li.color))
    pad = MAX_LIGHTS - len(lights)
    vecs += [(0.0, 0.0, 0.0, 0.0)] * pad
    cols += [(0.0, 0.0, 0.0)] * pad
    _uniform(e, "matc_light_count", "int", f"how many of the lights are on (at most {MAX_LIGHTS})",
             len(lights))
    _uniform(e, "matc_light_vector", "vec4", "per light: xyz = unit direction towards a directional "
             "light (w = 0) or a point light's position (w = 1; attenuation 1/d^2)", vecs, MAX_LIGHTS)
    _uniform(e, "matc_light_color", "vec3", "per light: its colour", cols, MAX_LIGHTS)
    e.needs.helper("matc_lights")


def _env_uniforms(e: _Emit, image: bool):
    """The environment's uniforms; ``image``: also the sampler (only a look-up
    along a direction reads it; ambient light reads the precomputed mean)."""
    ctx = _scene(e.context)
    env = ctx.environment
    f3 = lambda v: tuple(float(c) for c in v)   # noqa: E731
    _uniform(e, "matc_env_kind", "int", "environment: 0 uniform colour, 1 sky gradient in z, "
             "2 equirectangular image (z up)", ENV_KINDS[env.kind])
    _uniform(e, "matc_env_color", "vec3", "uniform environment colour", f3(env.color))
    _uniform(e, "matc_env_zenith", "vec3", "sky colour straight up", f3(env.zenith))
    _uniform(e, "matc_env_ground", "vec3", "sky colour straight down", f3(env.ground))
    if image:
        _uniform(e, "matc_env_image", "sampler2D", "equirectangular environment: RGBA (grey as R = G = B), "
                 "row 0 (the top, +z) at texel row 0; any filter and wrap (texels are fetched)")
    _uniform(e, "matc_env_irradiance", "vec3", "image environment: its cosine-weighted mean (the "
             "ambient light it gives; matc.runtime.evaluate computes it)", (0.0, 0.0, 0.0))


def _irradiance(e: _Emit, normal: str, falloff: str) -> str:
    _env_uniforms(e, image=False)
    e.needs.helper("matc_irradiance")
    return f"matc_irradiance({normal}, {falloff})"


def _environment(e: _Emit, direction: str) -> str:
    _env_uniforms(e, image=True)
    e.needs.helper("matc_environment")
    return f"matc_environment({direction})"


def _falloff(frag) -> float:
    f = frag.normal_falloff
    return min(max(f, 0.0), 1.0) if f == f else 0.0


def _light(e: _Emit, f) -> str:
    from matc.ir.fragments import LightType as T
    k = f.type
    direct = k in (T.DIRECT, T.DIRECT_AND_AMBIENT, T.BACK_DIRECT, T.BACK_DIRECT_AND_AMBIENT)
    ambient = k in (T.AMBIENT, T.DIRECT_AND_AMBIENT, T.BACK_AMBIENT, T.BACK_DIRECT_AND_AMBIENT)
    back = k in (T.BACK_DIRECT, T.BACK_AMBIENT, T.BACK_DIRECT_AND_AMBIENT)
    n = "-s.normal" if back else "s.normal"
    fo = float_literal(_falloff(f))
    parts = []
    if direct:
        _lights_uniforms(e)
        parts.append(f"matc_direct(s.position, {n}, {fo})")
    if ambient:
        parts.append(_irradiance(e, n, fo))
    # evaluate starts from zeros and adds: 0 + x, which turns -0.0 into +0.0
    return e.local(f, " + ".join(["vec3(0.0)"] + parts))


def _rough(e: _Emit, f, sharp: str, diffuse_normal: str) -> str:
    fo = _falloff(f)
    if fo == 0:
        return sharp
    lf = float_literal(fo)
    return f"(1.0 - {lf}) * {sharp} + {lf} * {_irradiance(e, diffuse_normal, lf)}"


def _reflection(e: _Emit, f) -> str:
    e.needs.helper("matc_reflect")
    sharp = _environment(e, "matc_reflect(s.normal, s.eye)")
    return e.local(f, _rough(e, f, sharp, "s.normal"))


def _transparency(e: _Emit, f) -> str:
    ior = f.refraction_index
    eta = 1.0 / ior if (ior == ior and 0.0 < ior < math.inf) else 1.0
    e.needs.helper("matc_refract")
    sharp = _environment(e, f"matc_refract(s.normal, s.eye, {float_literal(eta)})")
    return e.local(f, _rough(e, f, sharp, "-s.normal"))


def _volume(e: _Emit, f) -> str:
    _lights_uniforms(e)
    wrap = [c if c == c and c > 0 else 0.0 for c in (f.col_r, f.col_g, f.col_b)]
    e.needs.helper("matc_volume")
    return e.local(f, f"matc_volume(s.position, s.normal, {vec3_literal(wrap)})")


def _view(e: _Emit, f) -> str:
    return "s.view"


def _geometry(e: _Emit, f) -> str:
    chans = []
    for i, layer in enumerate((f.layer_r, f.layer_g, f.layer_b)):
        if not layer:
            chans.append("0.0")
        else:
            e.needs.layers.setdefault(layer, None)
            chans.append(f"s.{layer_field(layer)}.{'xyz'[i]}")
    return e.local(f, f"vec3({', '.join(chans)})")


def bitmap_sampler(node: int) -> str:
    return f"matc_bitmap_{node}"


def _texture(e: _Emit, f) -> str:
    comps = []
    for layer in (f.layer_r, f.layer_g, f.layer_b):
        if not layer:
            comps.append(-1)
            continue
        c = BITMAP_COMPONENTS.get(layer.lower())
        if c is None:
            raise _usage(f"texture of bitmap node {f.bitmap} reads layer {layer!r}; the GLSL back-end "
                         f"reads the layers {', '.join(sorted(BITMAP_COMPONENTS))} of an RGBA bitmap")
        comps.append(c)
    name = _uniform(e, bitmap_sampler(f.bitmap), "sampler2D",
                    f"bitmap node {f.bitmap}: RGBA (grey images as R = G = B), row 0 at the top, bound "
                    f"as stored; any filter and wrap mode (the shader fetches texels itself)")
    e.needs.helper("matc_sample")
    e.needs.bitmaps.setdefault(f.bitmap, None)
    m = e.link(f.mapping)
    sel = ", ".join(str(c) for c in comps)
    return e.local(f, f"matc_sample({name}, {m}.x, {m}.y, {'true' if f.filtered else 'false'}, "
                      f"ivec3({sel}))")


def animation_uniform(label: str) -> str:
    return f"matc_animation_{mangle(label)}"


def _animation(e: _Emit, f) -> str:
    ctx = _scene(e.context)
    return _uniform(e, animation_uniform(f.label), "vec3", f"the value of animation {f.label!r}",
                    tuple(float(c) for c in ctx.animation(f.label)))


def chosen_path(frag, fid: int, context):
    """evaluate.chosen_path, without numpy: the context's choice for this
    alternative, or the other path when the chosen one is not linked."""
    pick = _scene(context).choice(fid, frag.name)
    first, second = (frag.alt_b, frag.alt_a) if pick == "b" else (frag.alt_a, frag.alt_b)
    return first if first is not None else second


def _alternative(e: _Emit, f) -> str:
    r = chosen_path(f, e.current, e.context)
    return "vec3(0.0)" if r is None else e.expr[r]


EMITTERS.update({
    FragmentType.LIGHT: _light, FragmentType.REFLECTION: _reflection,
    FragmentType.TRANSPARENCY: _transparency, FragmentType.VOLUME: _volume,
    FragmentType.VIEW: _view, FragmentType.GEOMETRY: _geometry, FragmentType.TEXTURE: _texture,
    FragmentType.ANIMATION: _animation, FragmentType.ALTERNATIVE: _alternative,
})
