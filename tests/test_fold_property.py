"""The optimiser never changes what a material shows.

Over random acyclic graphs of every fragment type, with constants drawn from
NaN, +-inf, -0.0, denormals and the ends of the double range, every output's
value before ``run_pipeline`` equals its value after, bit for bit (NaN == NaN).

The reference evaluator below walks the graph on its own (an explicit stack, no
topological sort shared with the passes).  It takes the arithmetic from
``semantics.constant_value``, which is the definition of what fragments
compute; fragments that read the surface get a fixed "surface" value derived
from what they are and what flows into them, so a fragment and its folded or
merged copy agree, and any change to an input a surface fragment reads shows.

Set MATC_FOLD_EXAMPLES for a longer run (e.g. 20000).
"""
from __future__ import annotations

import functools
import hashlib
import math
import os
import struct

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from matc.ir import fragments as ir
from matc.diagnostics import has_errors
from matc.ir.fragments import (Alternative, Animation, Blender, BlendType, Clamp, Color, FragmentType, Geometry,
                     Light, LightType, Material, Matrix, Noise, NoiseType, Output, Ramp, RampChannel,
                     RampPoint, RampType, Reflection, Texture, Transparency, View, Volume)
from matc.passes import run_pipeline, validate
from matc.semantics.table import constant_value

EXAMPLES = int(os.environ.get("MATC_FOLD_EXAMPLES", "200"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

INF, NAN = math.inf, math.nan
SPECIALS = (NAN, INF, -INF, -0.0, 0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e308, -1e308,
            1e-308, 1.7976931348623157e308, 1.0, -1.0, 0.5, 2.0, 3.25, -7.5, 0.1, 1 / 3)
IDENTITY_COLORS = ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (-0.0, -0.0, -0.0), (INF, INF, INF),
                   (-INF, -INF, -INF), (NAN, NAN, NAN), (1.0, 0.0, 1.0), (0.0, -0.0, 0.0))


# --------------------------------------------------------------------------- bits

def bits(x: float) -> int:
    if x != x:
        return -1
    return struct.unpack("<q", struct.pack("<d", x))[0]


def triple_bits(v):
    return None if v is None else tuple(bits(c) for c in v)


# --------------------------------------------------------------------------- evaluator

# -0.0, 0.0, NaN and inf are over-represented: they are where identities break.
_SURFACE_POOL = SPECIALS + (0.25, 0.75, 12.0, -0.3) + (-0.0, 0.0, NAN, INF, -INF) * 4
SALTS = range(4)
_ARITHMETIC = {FragmentType.BLENDER, FragmentType.CLAMP, FragmentType.MATRIX, FragmentType.RAMP}


def _surface(frag, inputs, salt) -> tuple:
    """A fixed value for a surface-dependent fragment: a function of its own
    fields and of its inputs' values (not of graph ids)."""
    own = ir.fragment_key(ir.relink(frag, {r: None for r in ir.links(frag)}))
    seed = repr((salt, own, tuple(triple_bits(v) for v in inputs))).encode()
    h = hashlib.blake2b(seed, digest_size=6).digest()
    return tuple(_SURFACE_POOL[b % len(_SURFACE_POOL)] for b in h[:3])


def evaluate(material: Material, salt: int = 0) -> list:
    """For each output, in material order: (label, front bits, back bits).
    ``salt`` picks one of many fixed assignments of surface values."""
    frags = material.fragments
    value: dict[int, object] = {}
    for root in frags:
        stack = [root]
        while stack:
            fid = stack[-1]
            if fid in value:
                stack.pop()
                continue
            frag = frags[fid]
            todo = [r for r in ir.links(frag) if r not in value]
            if todo:
                stack.extend(todo)
                continue
            stack.pop()
            names = ir.link_fields(frag)
            ins = [None if getattr(frag, n) is None else value[getattr(frag, n)] for n in names]
            if isinstance(frag, Output):
                value[fid] = (frag.label, triple_bits(ins[0]), triple_bits(ins[1]))
            elif isinstance(frag, Color):
                value[fid] = frag.rgb
            elif frag.TYPE in _ARITHMETIC:
                value[fid] = constant_value(frag, {r: value[r] for r in ir.links(frag)})
            else:
                value[fid] = _surface(frag, ins, salt)
    return [value[fid] for fid, f in frags.items() if isinstance(f, Output)]


# --------------------------------------------------------------------------- graphs

floats = st.sampled_from(SPECIALS)
# Per operation, its identity constants and the near misses that are not.
_ZEROS = ((0.0,) * 3, (-0.0,) * 3, (-0.0, -0.0, 0.0), (0.0, -0.0, -0.0))
_ONES = ((1.0,) * 3, (1.0, 1.0, 0.0), (1.0, -1.0, 1.0), (1.0, 1.0, NAN))
_IDENTITY_CANDIDATES = ([(BlendType.ADD, c) for c in _ZEROS] + [(BlendType.SUBTRACT, c) for c in _ZEROS]
                        + [(BlendType.MULTIPLY, c) for c in _ONES] + [(BlendType.DIVIDE, c) for c in _ONES]
                        + [(BlendType.FADE, c) for c in _ZEROS + _ONES
                           + ((0.5,) * 3, (1.0, 0.0, 1.0), (-1.0,) * 3, (2.0,) * 3, (INF,) * 3, (NAN,) * 3)])
_CLAMP_LIMITS = ((INF,) * 3, (-INF,) * 3, (INF, INF, 0.0), (-INF, 1.0, -INF), (INF, NAN, INF), (NAN,) * 3,
                 (0.0,) * 3, (-0.0,) * 3, (1.0, -1.0, 0.5))
triples = st.one_of(st.sampled_from(IDENTITY_COLORS), st.tuples(floats, floats, floats))
names = st.sampled_from(["", "map_u", "map_v", "vertex", "color_r", "x"])


def _matrix_list():
    ident = list(ir.IDENTITY16)
    junk = ident[:3] + [NAN] + ident[4:7] + [INF] + ident[8:11] + [5.0] + [NAN] * 4
    neg_zero = [(-0.0 if x == 0.0 else x) for x in ident]

    def edit(i, x):
        m = list(ident)
        m[i] = x
        return tuple(m)
    near = [edit(5, 2.0), edit(4, NAN), edit(1, -0.0), edit(3, INF), edit(10, 0.0), edit(0, 0.0)]
    # a zero first row (that channel ignores the input) but not a zero matrix
    zero_but = [tuple(0.0 if i < 4 else x for i, x in enumerate(ident)), (0.0,) * 5 + (1.0,) + (0.0,) * 10]
    return [tuple(ident), tuple(junk), tuple(neg_zero), (0.0,) * 16] + near + zero_but


@functools.cache
def _matrices():
    return st.one_of(st.sampled_from(_matrix_list()),
                     st.tuples(*[st.sampled_from((0.0, -0.0, 1.0, -1.0, 0.5, 2.0, NAN, INF))] * 16))


@functools.cache
@st.composite
def _ramp_points(draw):
    # no ramp starts at +-inf (E208; the reference sender would drop the point)
    pos = sorted(set(draw(st.lists(st.sampled_from((-1.0, -0.0, 0.25, 0.5, 1.0, 2.0, INF)),
                                   min_size=1, max_size=5))))
    if pos[0] == INF:
        pos = [2.0, INF]
    return tuple(RampPoint(p, *draw(triples)) for p in pos)


# What valid_materials draws from, made once: a strategy made anew each time it is
# drawn from works out its properties and validates itself again (over a fifth of
# the drawing); the same objects draw the same values from the same choices.
_FIRST_KINDS = ["color", "geometry", "view", "light", "texture", "animation", "reflection", "transparency", "volume"]
_KINDS_FIRST = st.sampled_from(_FIRST_KINDS)
_KINDS_LINKED = st.sampled_from(_FIRST_KINDS + ["blender"] * 4 + ["clamp"] * 2
                                + ["matrix", "ramp", "noise", "alternative", "copy"]
                                + ["near-identity"] * 3 + ["clamp-chain"] * 2)
_LIGHT_TYPES = st.sampled_from(list(LightType))
_BLEND_TYPES = st.sampled_from(list(BlendType))
_CLAMP_LIMIT = st.one_of(triples, st.sampled_from(_CLAMP_LIMITS))
_RAMP_TYPES = st.sampled_from(list(RampType))
_RAMP_CHANNELS = st.sampled_from(list(RampChannel))
_NOISE_TYPES = st.sampled_from(list(NoiseType))


@st.composite
def valid_materials(draw, max_fragments: int = 24) -> Material:
    """A Material that passes validate(): required links always present, links
    only to earlier non-output fragments (a DAG), ids and order shuffled."""
    n = draw(st.integers(1, max_fragments))
    made: list = []

    def link():
        # mostly the last few fragments, so that chains form and outputs reach them
        lo = max(0, len(made) - 3) if draw(st.booleans()) else 0
        return draw(st.integers(lo, len(made) - 1))

    def maybe():
        return None if draw(st.booleans()) else link()

    for i in range(n):
        kind = draw(_KINDS_LINKED if made else _KINDS_FIRST)
        if kind == "color":
            f = Color(*draw(triples))
        elif kind == "geometry":
            f = Geometry(draw(names), draw(names), draw(names))
        elif kind == "view":
            f = View()
        elif kind == "light":
            f = Light(draw(_LIGHT_TYPES), draw(st.sampled_from((0.0, 0.5, 1.0))))
        elif kind == "texture":
            f = Texture(bitmap=draw(st.integers(0, 3)), layer_r="color_r", mapping=link()) if made \
                else Animation(label="t")
        elif kind == "animation":
            f = Animation(label=draw(st.sampled_from(["t", "time"])))
        elif kind == "reflection":
            f = Reflection(0.25)
        elif kind == "transparency":
            f = Transparency(0.0, draw(st.sampled_from((1.0, 1.33))))
        elif kind == "volume":
            f = Volume(0.0, *draw(triples))
        elif kind == "blender":
            t = draw(_BLEND_TYPES)
            control = link() if t == BlendType.FADE else maybe()
            f = Blender(t, link(), link(), control)
        elif kind == "clamp":
            limit = draw(_CLAMP_LIMIT)
            f = Clamp(draw(st.booleans()), *limit, data=link())
        elif kind == "matrix":
            f = Matrix(draw(_matrices()), link())
        elif kind == "ramp":
            f = Ramp(draw(_RAMP_TYPES), draw(_RAMP_CHANNELS),
                     link(), draw(_ramp_points()))
        elif kind == "noise":
            f = Noise(draw(_NOISE_TYPES), link())
        elif kind == "alternative":
            a, b = draw(st.sampled_from(((True, True), (True, False), (False, True))))
            f = Alternative(link() if a else None, link() if b else None)
        elif kind == "near-identity":
            # an identity candidate right next to its constant: the bitwise edge
            # cases (x + 0.0 with x = -0.0, ...) need exactly this shape
            op, c = draw(st.sampled_from(_IDENTITY_CANDIDATES))
            x = link()
            made.append(Color(*c))
            k = len(made) - 1
            if op == BlendType.FADE:
                f = Blender(op, x, link(), k) if draw(st.booleans()) else Blender(op, link(), x, k)
            else:
                f = Blender(op, x, k) if draw(st.booleans()) else Blender(op, k, x)
        elif kind == "clamp-chain":
            inner = Clamp(draw(st.booleans()), *draw(triples), data=link())
            made.append(inner)
            f = Clamp(draw(st.booleans()), *draw(triples), data=len(made) - 1)
        else:  # a copy of an earlier fragment, sometimes with its links re-drawn: food for merge
            f = made[link()]
            if draw(st.booleans()):
                f = ir.relink(f, {r: link() for r in ir.links(f)})
        made.append(f)
    n_inner = len(made)

    def link():  # noqa: F811 - outputs link only to the fragments above, never to each other
        lo = n_inner - 1 if draw(st.booleans()) else 0
        return draw(st.integers(lo, n_inner - 1))

    for k in range(draw(st.integers(1, 3))):
        label = draw(st.sampled_from(["color", "displacement", "audio", "color"]))
        front, back = draw(st.sampled_from(((True, True), (True, False), (False, True), (False, False))))
        # the first output always shows the last fragment, so that most of the graph is live
        first = n_inner - 1 if k == 0 else link()
        made.append(Output(label, first if front or k == 0 else None, link() if back else None))
    if draw(st.integers(0, 3)):
        # usually, more outputs show every fragment nothing uses yet, so that
        # nearly all of the graph is live and its values are compared
        used = {r for f in made for r in ir.links(f)}
        sinks = [i for i in range(n_inner) if i not in used]
        for j in range(0, len(sinks), 2):
            pair = sinks[j:j + 2]
            made.append(Output("color", pair[0], pair[-1] if len(pair) > 1 else None))
    # arbitrary distinct ids, and an order that is not topological
    ids = draw(st.lists(st.integers(-3, 10 ** 5), min_size=len(made), max_size=len(made), unique=True))
    order = draw(st.permutations(range(len(made)))) if draw(st.booleans()) else range(len(made))
    frags = {}
    for i in order:
        frags[ids[i]] = ir.relink(made[i], {j: ids[j] for j in range(len(made))})
    return Material("m", frags)


# --------------------------------------------------------------------------- properties

def keys(material: Material) -> list:
    return [(fid, ir.fragment_key(f)) for fid, f in material.fragments.items()]


def _assert_nothing_left_to_do(out: Material):
    """Fold, merge and prune are complete: a second look finds no work."""
    frags = out.fragments
    colors = {fid for fid, f in frags.items() if isinstance(f, Color)}
    for fid, f in frags.items():
        if isinstance(f, (Clamp, Matrix, Ramp)):
            assert next(iter(ir.links(f))) not in colors, f
        if isinstance(f, Blender):
            reads = [f.data_a, f.data_b] + ([f.control] if f.type == BlendType.FADE else [])
            assert not all(r in colors for r in reads), f
            if f.type == BlendType.MULTIPLY:
                assert all(frags[r].rgb != (1.0, 1.0, 1.0) for r in (f.data_a, f.data_b) if r in colors)
        if isinstance(f, Clamp):
            assert not (isinstance(frags[f.data], Clamp) and frags[f.data].min == f.min)
    non_outputs = [ir.fragment_key(f) for f in frags.values() if not isinstance(f, Output)]
    assert len(non_outputs) == len(set(non_outputs))
    reached = set()
    stack = [fid for fid, f in frags.items() if isinstance(f, Output)]
    while stack:
        fid = stack.pop()
        if fid not in reached:
            reached.add(fid)
            stack.extend(ir.links(frags[fid]))
    assert reached == set(frags)


@SETTINGS
@given(valid_materials())
@pytest.mark.slow
def test_pipeline_keeps_values_is_idempotent_and_complete(m):
    # one drawn graph, every property: drawing is most of the cost
    assert validate(m) == []
    out, diags = run_pipeline(m)
    assert not has_errors(diags)
    for salt in SALTS:
        assert evaluate(out, salt) == evaluate(m, salt)
    assert len(out.fragments) <= len(m.fragments)
    twice, _ = run_pipeline(out)
    assert keys(twice) == keys(out)
    _assert_nothing_left_to_do(out)


@settings(SETTINGS, max_examples=max(20, EXAMPLES // 5))
@given(valid_materials())
def test_on_pass_sees_every_pass_and_o0_keeps_the_graph(m):
    seen = []
    out, _ = run_pipeline(m, on_pass=lambda name, mat: seen.append((name, len(mat.fragments))))
    assert [s[0] for s in seen] == ["validate", "detect-cycles", "prune", "fold", "prune", "merge"]
    assert seen[-1][1] == len(out.fragments)
    o0, _ = run_pipeline(m, optimise=False)
    assert o0 == m and o0.checked


# Every identity candidate (and near miss) next to a surface value, under many
# surface assignments: deterministic, so that a wrong identity cannot hide
# behind the luck of the random graphs above.
_EXHAUSTIVE_SALTS = range(32)


def _same_everywhere(frags):
    m = Material("m", frags)
    assert validate(m) == []
    out, _ = run_pipeline(m)
    for salt in _EXHAUSTIVE_SALTS:
        assert evaluate(out, salt) == evaluate(m, salt), (frags, salt)


@pytest.mark.parametrize("op, c", _IDENTITY_CANDIDATES)
def test_every_blend_identity_candidate(op, c):
    surface = {1: Geometry("map_u", "map_v"), 2: View(), 3: Color(*c)}
    if op == BlendType.FADE:
        shapes = [(1, 2, 3), (3, 1, 2), (1, 3, 2)]
    else:
        shapes = [(1, 3, None), (3, 1, None), (3, 3, None)]
    for a, b, control in shapes:
        _same_everywhere({**surface, 4: Blender(op, a, b, control), 5: Output("color", 4)})


@pytest.mark.parametrize("is_min", [True, False])
@pytest.mark.parametrize("limit", _CLAMP_LIMITS)
def test_every_clamp_identity_and_chain(is_min, limit):
    base = {1: Light(LightType.DIRECT, 0.5), 2: Clamp(is_min, *limit, data=1)}
    _same_everywhere({**base, 9: Output("color", 2)})
    for inner_min in (True, False):
        for inner in _CLAMP_LIMITS[:6]:
            _same_everywhere({1: View(), 2: Clamp(inner_min, *inner, data=1), 3: Clamp(is_min, *limit, data=2),
                              9: Output("color", 3)})


@pytest.mark.parametrize("matrix", _matrix_list())
def test_every_matrix_candidate(matrix):
    _same_everywhere({1: Geometry("map_u", "map_v", "vertex"), 2: Matrix(matrix, 1), 9: Output("color", 2)})


@pytest.mark.slow
def test_shared_strategy_graphs_keep_their_values():
    # The suite-wide strategy draws graphs that mostly fail validation (random
    # missing links, NaN falloffs); the pipeline must leave those untouched and
    # keep the values of the ones that pass.
    strategies = pytest.importorskip("strategies")

    @settings(max_examples=max(30, EXAMPLES // 4), deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(strategies.materials(16))
    def check(m):
        out, diags = run_pipeline(m)
        if has_errors(diags):
            assert out is m
        else:
            for salt in SALTS:
                assert evaluate(out, salt) == evaluate(m, salt)
    check()


def test_evaluator_sees_a_changed_constant():
    # The property above is only as strong as the evaluator: it must notice when
    # a value changes, through arithmetic and through a surface fragment.
    def through_noise(c):
        return Material("m", {1: Color(c, 0.0, 0.0), 2: Noise(NoiseType.PERLIN_ZERO_TO_ONE, 1),
                              3: Output("color", 2)})

    def through_product(c):
        return Material("m", {1: Color(c, 0.0, 0.0), 2: Color(2.0, 2.0, 2.0),
                              3: Blender(BlendType.MULTIPLY, 1, 2), 4: Output("color", 3)})

    for graph in (through_noise, through_product):
        assert evaluate(graph(0.0)) != evaluate(graph(-0.0))
        assert evaluate(graph(NAN)) == evaluate(graph(-NAN))
        assert evaluate(graph(1.0)) != evaluate(graph(1.0 + 2 ** -52))
