"""The semantics package: one meaning per fragment type, and every namespace
that realises it provides what the meanings use."""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Generic, Protocol

from matc.backends.glsl.record import Recorder
from matc.passes.tiling import ShapeMath
from matc.semantics.numpy_xp import NumpyMath
from matc.semantics.interval import IntervalMath
from matc.ir.fragments import (Alternative, Blender, BlendType, Clamp, Color, FragmentType, Geometry, Material,
                               Matrix, Noise, Output, Texture)
from matc.passes.validate import validate
from matc.engines.evaluate import _Evaluator
from matc.semantics.table import (MEANINGS, affine_in, bitmap_node, geometry_layers, identity_input,
                                  required_links)
from matc.semantics.xp import Arithmetic, Namespace, ScalarMath, Scene

SEMANTICS = Path(__file__).resolve().parent.parent / "matc" / "semantics"
#: what the folder's meanings use: the fragments it folds
FOLDED = ("arithmetic.py", "ramp.py")


def _used(files) -> set:
    names = set()
    for path in files:
        names |= set(re.findall(r"(?<![\w.])xp\.(\w+)", path.read_text()))
    return names


def test_every_fragment_type_has_one_meaning():
    assert set(MEANINGS) == set(FragmentType)
    for t, meaning in MEANINGS.items():
        assert (meaning.value is None) == (t == FragmentType.OUTPUT), t


def _members(protocol) -> set:
    """The methods a Protocol declares, its bases' included."""
    return {n for k in protocol.__mro__ if k not in (object, Protocol, Generic)
            for n in vars(k) if not n.startswith("_")}


def _own_methods(cls) -> set:
    """The public methods ``cls`` and its matc bases define."""
    return {n for k in cls.__mro__ if k.__module__.startswith("matc.")
            for n, v in vars(k).items() if not n.startswith("_") and callable(getattr(cls, n, None))}


#: Every namespace the meanings are realised in, and the layer of the contract it implements.
NAMESPACES = {ScalarMath: Arithmetic, NumpyMath: Arithmetic, ShapeMath: Scene, IntervalMath: Namespace,
              _Evaluator: Namespace, Recorder: Namespace}


def test_the_contract_is_what_the_meanings_use():
    used = _used(SEMANTICS.glob("*.py"))
    assert {"div", "where", "sum_lights", "texel", "by_environment", "noise"} <= used   # the scan sees them
    assert _members(Namespace) == used
    assert _members(Arithmetic) >= _used(SEMANTICS / f for f in FOLDED)
    assert _members(Arithmetic) < _members(Scene) < _members(Namespace)


def test_every_namespace_implements_its_layer_of_the_contract():
    for cls, protocol in NAMESPACES.items():
        missing = sorted(_members(protocol) - _own_methods(cls))
        assert not missing, (cls.__name__, missing)


def test_no_namespace_keeps_a_method_nothing_calls():
    # A method outside the contract must be the namespace's own helper: some
    # code of matc calls it (env_mean, once in two namespaces, was called by none).
    source = "\n".join(p.read_text(encoding="utf-8") for p in (SEMANTICS.parent).rglob("*.py"))
    calls = set(re.findall(r"\.(\w+)\b(?!\s*=)", source)) | set(re.findall(r"getattr\([^,]+, \"(\w+)\"", source))
    for cls, protocol in NAMESPACES.items():
        stale = sorted(n for n in _own_methods(cls) - _members(Namespace) if n not in calls)
        assert not stale, (cls.__name__, stale)


def test_folded_meanings_read_no_scene():
    for t, meaning in MEANINGS.items():
        if meaning.constant:
            assert meaning.value.__module__.rsplit(".", 1)[1] + ".py" in FOLDED, t


# --------------------------------------------------------------------------- per-type facts, read from the table

def test_the_language_s_operators_are_the_blend_table_s():
    from matc.backends.decompile import _OPS
    from matc.frontend.builtins import BLEND_SYMBOLS
    from matc.semantics.arithmetic import BLEND_OPS
    assert BLEND_SYMBOLS == {"+": "ADD", "-": "SUBTRACT", "*": "MULTIPLY", "/": "DIVIDE"}
    assert {t: op for t, (op, _) in _OPS.items()} == {t: o.operator for t, o in BLEND_OPS.items() if o.operator}
    assert [t for t, o in BLEND_OPS.items() if o.operator is None] == [BlendType.FADE]


def test_required_links_are_what_validate_and_decompile_ask_for():
    from matc.backends.decompile import _required
    fade, add = Blender(BlendType.FADE), Blender(BlendType.ADD)
    assert required_links(fade) == ("data_a", "data_b", "control") == _required(fade)
    assert required_links(add) == ("data_a", "data_b") == _required(add)
    assert required_links(Blender(type=17)) == ("data_a", "data_b")     # no blend type: no control read
    assert required_links(Noise()) == required_links(Texture()) == ("mapping",)
    assert required_links(Clamp()) == ("data",)
    assert required_links(Alternative()) == () and _required(Alternative()) == ("alt_a", "alt_b")
    assert required_links("not a fragment") == ()
    m = Material("m", {1: Blender(BlendType.FADE, data_a=None, data_b=None, control=None),
                       2: Output(front=1)})
    assert [d.code for d in validate(m)].count("E210") == 3


def test_identities_are_exact_and_the_table_s():
    one, pzero, nzero = (1.0,) * 3, (0.0,) * 3, (-0.0,) * 3
    consts = {10: one, 11: pzero, 12: nzero}

    def through(frag):
        return identity_input(frag, consts.get)
    assert through(Blender(BlendType.MULTIPLY, 1, 10)) == 1 and through(Blender(BlendType.MULTIPLY, 10, 2)) == 2
    assert through(Blender(BlendType.DIVIDE, 1, 10)) == 1 and through(Blender(BlendType.DIVIDE, 10, 2)) is None
    assert through(Blender(BlendType.SUBTRACT, 1, 11)) == 1 and through(Blender(BlendType.SUBTRACT, 1, 12)) is None
    assert through(Blender(BlendType.ADD, 1, 12)) == 1 and through(Blender(BlendType.ADD, 1, 11)) is None
    assert through(Blender(BlendType.FADE, 1, 2, 10)) == 1 and through(Blender(BlendType.FADE, 1, 2, 12)) == 2
    assert through(Clamp(True, math.inf, math.inf, math.inf, 5)) == 5
    assert through(Clamp(False, math.inf, math.inf, math.inf, 5)) is None
    assert through(Matrix(data=5)) == 5 and through(Color(1.0, 1.0, 1.0)) is None


def test_affine_and_lighting_facts():
    from matc.run.maps import VARIANTS
    lit = {t for t, m in MEANINGS.items() if m.lighting}
    assert lit == {FragmentType.LIGHT, FragmentType.VOLUME, FragmentType.REFLECTION, FragmentType.TRANSPARENCY}
    for variant in VARIANTS.values():        # an albedo map replaces every lighting fragment
        assert {cls.TYPE for cls in variant} == lit
    assert {t for t, m in MEANINGS.items() if m.reads_environment} == lit - {FragmentType.VOLUME}
    mul = Blender(BlendType.MULTIPLY, 1, 2)
    assert affine_in(mul, {"data_a"}) and not affine_in(mul, {"data_a", "data_b"})
    assert affine_in(Blender(BlendType.FADE, 1, 2, 3), {"data_a", "data_b"})
    assert not affine_in(Blender(BlendType.FADE, 1, 2, 3), {"control"})
    assert not affine_in(Blender(BlendType.DIVIDE, 1, 2), {"data_b"}) and affine_in(Matrix(data=1), {"data"})
    assert not affine_in(Clamp(data=1), {"data"})


def test_what_a_fragment_reads_from_the_scene():
    assert geometry_layers(Geometry("a", "", "b")) == ("a", "b") and geometry_layers(Texture(3, "a")) == ()
    assert bitmap_node(Texture(3)) == 3 and bitmap_node(Geometry("a")) is None and bitmap_node(None) is None
