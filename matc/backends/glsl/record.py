"""The recording namespace: matc.semantics' ``xp`` whose values are GLSL
expressions.  Running a fragment's meaning with it records each operation as
a node and prints it, in the order the meaning performs it, as one
``MATC_PRECISE`` local (so the driver can neither fuse ``a*b + c`` nor
reorder), so a float32 GPU performs the float32 evaluator's operations.

Operations on literals only are done here, in float32 (each operation in
float64 rounded once to float32 is the float32 result for + - * / and sqrt),
as numpy does on float32 scalars.  The scene's primitives (lights,
environment, bitmaps, noise) print calls of the library in ``lib/`` and
declare the uniforms they read; the scene's loops (lights) and branches
(the environment's kind) become GLSL blocks.
"""
from __future__ import annotations

import contextlib
import math

from matc.backends.glsl import scene
from matc.backends.glsl.dialect import GLSL
from matc.backends.glsl.literals import to_float32
from matc.backends.glsl.names import animation_uniform, bitmap_sampler, comment_text, layer_field
from matc.semantics.lighting import point_light
from matc.semantics.noise import UNTILED
from matc.semantics.xp import SCALAR

class Expr:
    """One recorded value: a GLSL name or literal of a kind (float, int, bool);
    ``value`` is the Python number of a literal, else None; ``sum``: an
    unpinned float sum or difference (dialect.pins)."""
    __slots__ = ("rec", "text", "kind", "value", "sum")
    __hash__ = object.__hash__

    def __init__(self, rec: "Recorder", text: str, kind: str, value=None):
        self.rec, self.text, self.kind, self.value, self.sum = rec, text, kind, value, False

    def __bool__(self):
        raise TypeError("a recorded GLSL value has no truth value: use xp.where")

    def __add__(self, o):
        return self.rec.binary("+", self, o)

    def __radd__(self, o):
        return self.rec.binary("+", o, self)

    def __sub__(self, o):
        return self.rec.binary("-", self, o)

    def __rsub__(self, o):
        return self.rec.binary("-", o, self)

    def __mul__(self, o):
        return self.rec.binary("*", self, o)

    def __rmul__(self, o):
        return self.rec.binary("*", o, self)

    def __neg__(self):
        if self.value is not None:
            return self.rec.lit(-self.value, self.kind)
        return self.rec.bind(f"-{self.text}", self.kind)

    def __lt__(self, o):
        return self.rec.binary("<", self, o)

    def __le__(self, o):
        return self.rec.binary("<=", self, o)

    def __gt__(self, o):
        return self.rec.binary(">", self, o)

    def __ge__(self, o):
        return self.rec.binary(">=", self, o)

    def __eq__(self, o):
        return self.rec.binary("==", self, o)

    def __and__(self, o):
        return self.rec.binary("&&", self, o)

    def __rand__(self, o):
        return self.rec.binary("&&", o, self)


_FOLD = {"%": lambda a, b: a % b, "+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
         "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
         ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "&&": lambda a, b: a and b}


class Recorder:
    """The ``xp`` namespace of one shader function: records into ``lines``."""

    def __init__(self, needs: scene.Needs, context, lang=GLSL):
        self.needs = needs
        self.context = context
        self.lang = lang                # how the text is spelt (matc.backends.glsl.dialect)
        self.lines: list[str] = []
        self.indent = "    "
        self.n = 0
        self.known: dict = {}           # (kind, text) -> the local holding it: one node per value
        self.literals: dict = {}        # (float, its sign) -> its literal (a ramp's look-ups print them often)

    # -- nodes ---------------------------------------------------------------
    @contextlib.contextmanager
    def block(self):
        """Lines inside ``{ }``: indented, and their locals out of scope after."""
        indent, known = self.indent, dict(self.known)
        self.indent += "    "
        try:
            yield
        finally:
            self.indent, self.known = indent, known

    def name(self, prefix: str) -> str:
        self.n += 1
        return f"{prefix}{self.n}"

    def lit(self, x, kind: str = "float") -> Expr:
        if kind == "bool" or isinstance(x, bool):
            return Expr(self, "true" if x else "false", "bool", bool(x))
        if kind == "int":
            return Expr(self, str(int(x)), "int", int(x))
        x = float(x)
        key = (x, math.copysign(1.0, x))        # -0.0 apart from 0.0; NaN never hits (NaN != NaN)
        got = self.literals.get(key)
        if got is None:
            f = to_float32(x)
            got = self.literals[key] = Expr(self, self.lang.float_literal(f), "float", f)
        return got

    def leaf(self, text: str, kind: str = "float") -> Expr:
        return Expr(self, text, kind)

    def value(self, x, like: str = "float") -> Expr:
        """``x`` as a node: a Python number is a literal (an int one where ``like`` is int)."""
        if isinstance(x, Expr):
            return x
        if isinstance(x, bool):
            return self.lit(x, "bool")
        return self.lit(x, "int" if like == "int" and isinstance(x, int) else "float")

    def bind(self, text: str, kind: str) -> Expr:
        """Print ``text`` as a new local of ``kind`` (or the local that already
        holds it: every operation is pure); its name."""
        got = self.known.get((kind, text))
        if got is not None:
            return got
        name = self.name(self.lang.prefix(kind))
        self.lines.append(f"{self.indent}{self.lang.local(kind, name, text)}")
        got = self.known[kind, text] = Expr(self, name, kind)
        return got

    def binary(self, op: str, a, b) -> Expr:
        kind_hint = a.kind if isinstance(a, Expr) else b.kind
        a, b = self.value(a, kind_hint), self.value(b, kind_hint)
        kind = "bool" if op in ("<", "<=", ">", ">=", "==", "&&") else a.kind
        if a.value is not None and b.value is not None:
            return self.lit(_FOLD[op](a.value, b.value), kind)
        text = f"{a.text} {op} {b.text}"
        if kind != "float":
            return self.bind(text, kind)
        text, helper = self.lang.arithmetic(op, a, b)
        if helper:
            self.needs.helper(helper)
        got = self.bind(text, kind)
        got.sum = op in "+-" and not (self.lang.exact and text.startswith(f"{self.lang.exact}("))
        return got

    def call(self, fn: str, *args, kind: str = "float", fold=None, helper: str = "") -> Expr:
        """``fn(args)``, or ``fold`` of literal arguments; ``helper``: the library
        file that defines ``fn``."""
        args = [self.value(a) for a in args]
        if fold is not None and all(a.value is not None for a in args):
            return self.lit(fold(*(a.value for a in args)), kind)
        if helper:
            self.needs.helper(helper)
        return self.bind(f"{fn}({', '.join(a.text for a in args)})", kind)

    def triple_text(self, t) -> str:
        """The text of a triple: ``v`` itself when it is ``v.x, v.y, v.z``."""
        if all(x.value is not None for x in t):
            return self.lang.vec3_literal([x.value for x in t])
        texts = [x.text for x in t]
        base = texts[0][:-2]
        if texts == [f"{base}.x", f"{base}.y", f"{base}.z"] and base.replace(".", "").replace("_", "").isalnum():
            return base
        return self.lang.vec3(texts)

    # -- arithmetic (matc.semantics.xp) ---------------------------------------
    def const(self, x) -> Expr:
        return self.lit(float(x))

    def div(self, a, b):
        return self.call("matc_divide", a, b, helper="divide", fold=SCALAR.div)

    def minimum(self, a, b):
        return self.call("matc_minimum", a, b, helper="minimum", fold=SCALAR.minimum)

    def maximum(self, a, b):
        return self.call("matc_maximum", a, b, helper="maximum", fold=SCALAR.maximum)

    def relu(self, a):
        return self.call("matc_relu", a, helper="relu", fold=SCALAR.relu)

    def sqrt(self, a):
        fn, helper = self.lang.sqrt()
        return self.call(fn, a, fold=SCALAR.sqrt, helper=helper)

    def isnan(self, a):
        fn, helper = self.lang.isnan()
        return self.call(fn, a, kind="bool", fold=SCALAR.isnan, helper=helper)

    def isfinite(self, a):
        a = self.value(a)
        if a.value is not None:
            return self.lit(math.isfinite(a.value), "bool")
        text, helper = self.lang.isfinite(a.text)
        if helper:
            self.needs.helper(helper)
        return self.bind(text, "bool")

    def floor(self, a):
        return self.call("floor", a, fold=lambda x: float(math.floor(x)) if math.isfinite(x) else x)

    def to_int(self, a):
        return self.call(self.lang.to_int(), a, kind="int", fold=int)

    def to_float(self, n):
        return self.call(self.lang.to_float(), self.value(n, "int"), fold=float)

    def imin(self, a, b):
        return self.call("min", self.value(a, "int"), self.value(b, "int"), kind="int", fold=min)

    def imod(self, a, b):
        return self.binary("%", self.value(a, "int"), self.value(b, "int"))

    def iclamp(self, a, low, high):
        return self.call("clamp", *(self.value(x, "int") for x in (a, low, high)), kind="int",
                         fold=lambda x, lo, hi: min(max(x, lo), hi))

    def where(self, cond, a, b):
        if not isinstance(cond, Expr) or cond.value is not None:
            return a if (cond if not isinstance(cond, Expr) else cond.value) else b
        kind = a.kind if isinstance(a, Expr) else b.kind if isinstance(b, Expr) else \
            "int" if isinstance(a, int) and isinstance(b, int) else "float"
        a, b = self.value(a, kind), self.value(b, kind)
        return self.bind(self.lang.select(cond.text, a.text, b.text), kind)

    def segment(self, v, positions):
        v = self.value(v)
        pos = [self.lit(p) for p in positions]
        if v.value is not None:
            return self.lit(SCALAR.segment(v.value, [p.value for p in pos]), "int")
        return choice(self, "int", "-1", [(f"({pos[i].text} <= {v.text} && {v.text} < {pos[i + 1].text})", str(i))
                                         for i in range(len(pos) - 1)])

    def take(self, seq, i):
        vals = [self.lit(x) for x in seq]
        if not isinstance(i, Expr) or i.value is not None:
            return vals[i if not isinstance(i, Expr) else i.value]
        if len({v.text for v in vals}) == 1:
            return vals[0]
        return choice(self, "float", vals[-1].text, [(f"{i.text} == {k}", vals[k].text) for k in range(len(vals) - 1)])


    # -- the scene -------------------------------------------------------------
    def surface(self, name: str):
        return tuple(self.leaf(f"s.{name}.{c}") for c in "xyz")

    def layer(self, name: str, channel: int):
        self.needs.layers.setdefault(name, None)
        return self.leaf(f"s.{layer_field(name)}.{'xyz'[channel]}")

    def sum_lights(self, lit):
        """A loop over the light uniforms, ``lit``'s operations in its body."""
        scene.light_uniforms(self.needs, self.context)
        acc = []
        # the sums start at a zero pinned where the text pins: a loop a driver unrolls
        # (WGSL's light count fixed, see Wgsl.count_loop) must not fold 0.0 + -0.0 to -0.0
        zero = f"{self.lang.exact}(0.0)" if self.lang.exact else "0.0"
        for _ in range(3):          # assigned in the loop: never shared with another value
            acc.append(self.leaf(self.name("s")))
            self.lines.append(f"{self.indent}{self.lang.mutable('float', acc[-1].text, zero)}")
        i = self.name("light")
        uni = self.lang.uniform
        opening, closing = self.lang.count_loop(i, f"{i} < {uni('matc_light_count')} && {i} < {scene.MAX_LIGHTS}")
        self.lines.extend(self.indent + line for line in opening)
        with self.block():
            vec = tuple(self.leaf(f"{uni('matc_light_vector')}[{i}].{c}") for c in "xyz")
            directional = self.leaf(f"{uni('matc_light_vector')}[{i}].w") == 0.0
            towards, att = point_light(self, vec, self.surface("position"))
            L = tuple(self.where(directional, vec[k], towards[k]) for k in range(3))
            att = self.where(directional, 1.0, att)
            term = lit(tuple(self.leaf(f"{uni('matc_light_color')}[{i}].{c}") for c in "xyz"), L, att)
            for a, t in zip(acc, term):
                self.lines.append(f"{self.indent}{a.text} = {a.text} + {self.value(t).text};")
        self.lines.extend(self.indent + line for line in closing)
        return tuple(acc)

    def by_environment(self, uniform, sky, image):
        """A branch on the environment uniform, each kind's operations in its block."""
        scene.environment_uniforms(self.needs, self.context, image=False)
        name = self.name("v")
        self.lines.append(f"{self.indent}{self.lang.mutable('vec3', name)}")
        for k, (kind, body) in enumerate((("uniform", uniform), ("sky", sky), ("image", image))):
            test = f"if ({self.lang.uniform('matc_env_kind')} == {scene.ENV_KINDS[kind]}) " if k < 2 else ""
            self.lines.append(f"{self.indent}{'else ' if k else ''}{test}{{")
            with self.block():
                self.lines.append(f"{self.indent}{name} = {self.triple_text([self.value(c) for c in body()])};")
            self.lines.append(f"{self.indent}}}")
        return tuple(self.leaf(f"{name}.{c}") for c in "xyz")

    def env_color(self):
        return tuple(self.leaf(f"{self.lang.uniform('matc_env_color')}.{c}") for c in "xyz")

    def env_zenith(self):
        return tuple(self.leaf(f"{self.lang.uniform('matc_env_zenith')}.{c}") for c in "xyz")

    def env_ground(self):
        return tuple(self.leaf(f"{self.lang.uniform('matc_env_ground')}.{c}") for c in "xyz")

    def env_bitmap(self):
        scene.environment_uniforms(self.needs, self.context, image=True)
        return "matc_env_image", (0, 1, 2)

    def env_irradiance(self):
        irradiance = self.lang.uniform("matc_env_irradiance")
        return tuple(tuple(self.leaf(f"{irradiance}[{i}].{c}") for c in "xyz") for i in range(9))

    def atan2(self, y, x):
        return self.call("matc_atan2", y, x, helper="trig")

    def asin(self, x):
        return self.call("matc_asin", x, helper="trig")

    def bitmap(self, frag):
        """The sampler of ``frag``'s bitmap node and the RGBA component each layer reads."""
        comps = []
        for layer in (frag.layer_r, frag.layer_g, frag.layer_b):
            if not layer:
                comps.append(None)
                continue
            c = scene.BITMAP_COMPONENTS.get(layer.lower())
            if c is None:
                raise scene.usage_error(
                    f"texture of bitmap node {frag.bitmap} reads layer {layer!r}; the GLSL back-end reads "
                    f"the layers {', '.join(sorted(scene.BITMAP_COMPONENTS))} of an RGBA bitmap")
            comps.append(c)
        name = scene.declare_uniform(
            self.needs, bitmap_sampler(frag.bitmap), "sampler2D",
            f"bitmap node {frag.bitmap}: RGBA (grey images as R = G = B), row 0 at the top, bound "
            f"as stored; any filter and wrap mode (the shader fetches texels itself)")
        self.needs.bitmaps.setdefault(frag.bitmap, None)
        return name, tuple(comps)

    def image_size(self, sampler: str):
        return tuple(self.leaf(self.lang.texture_size(sampler, c), "int") for c in "xy")

    def texel(self, sampler: str, channel: int, row, column):
        """Texels are fetched (no driver filtering or wrap applies); row 0 is the image's top."""
        row, column = self.value(row, "int"), self.value(column, "int")
        fetched = self.bind(self.lang.texel_fetch(sampler, column.text, row.text), "vec4")
        return self.leaf(f"{fetched.text}.{'xyzw'[channel]}")

    def noise(self, base: str, x, y, z, period: tuple = UNTILED):
        self.needs.helper("noise_at")
        cells = ", ".join(str(int(p)) for p in period)
        return self.bind(f"matc_noise_{base}({self.triple_text([self.value(c) for c in (x, y, z)])}, "
                         f"{self.lang.ivec3([cells])})", "float")

    def animation(self, label: str):
        name = scene.declare_uniform(self.needs, animation_uniform(label), "vec3",
                                     f"the value of animation {label!r}",
                                     tuple(float(c) for c in self.context.animation(label)))
        return tuple(self.leaf(f"{self.lang.uniform(name)}.{c}") for c in "xyz")

    # -- fragments -------------------------------------------------------------
    def fragment_local(self, value, note: str) -> tuple:
        """Bind one fragment's value as a vec3 local; literals stay literals
        (and keep their value in the local's components), and a value that is
        already one vec3 (the surface's view, a look-up) is not copied."""
        value = tuple(self.value(c) for c in value)
        text = self.triple_text(value)
        if all(c.value is not None for c in value) or not text.startswith(self.lang.vec3_type + "("):
            return value
        name = self.name("t")
        comment = f"   // {comment_text(note)}" if note else ""
        self.lines.append(f"{self.indent}{self.lang.local('vec3', name, text)}{comment}")
        return tuple(Expr(self, f"{name}.{a}", "float", c.value) for c, a in zip(value, "xyz"))


def choice(rec: Recorder, kind: str, otherwise: str, cases: list) -> Expr:
    """The value of the first of ``cases`` (condition, value) whose
    condition holds, else ``otherwise``: nested selects, or where the
    dialect says (chain_statements) and there are two cases or more, a
    local assigned once a case, last case first, so the first that holds
    is the one left."""
    if not rec.lang.chain_statements or len(cases) < 2:        # one select of plain operands is no branch
        text = otherwise
        for cond, value in reversed(cases):
            text = rec.lang.select(cond, value, text)
        return rec.bind(text, kind)
    key = (kind, " ".join(["choice", otherwise, *(f"{c} ? {v}" for c, v in cases)]))
    got = rec.known.get(key)
    if got is None:
        name = rec.name(rec.lang.prefix(kind))
        rec.lines.append(f"{rec.indent}{rec.lang.mutable(kind, name, otherwise)}")
        rec.lines += [f"{rec.indent}{name} = {rec.lang.select(c, v, name)};" for c, v in reversed(cases)]
        got = rec.known[key] = Expr(rec, name, kind)
    return got
