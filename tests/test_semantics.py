"""The semantics package: one meaning per fragment type, and every namespace
that realises it provides what the meanings use."""
from __future__ import annotations

import re
from pathlib import Path

from matc.backends.glsl.record import Recorder
from matc.ir.fragments import FragmentType
from matc.engines.evaluate import _Evaluator
from matc.semantics.table import MEANINGS
from matc.semantics.xp import ScalarMath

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


def test_every_namespace_provides_what_the_meanings_use():
    used = _used(SEMANTICS.glob("*.py"))
    assert {"div", "where", "sum_lights", "texel", "by_environment", "noise"} <= used   # the scan sees them
    for cls in (_Evaluator, Recorder):
        missing = sorted(n for n in used if not hasattr(cls, n))
        assert not missing, (cls.__name__, missing)
    missing = sorted(n for n in _used(SEMANTICS / f for f in FOLDED) if not hasattr(ScalarMath, n))
    assert not missing, missing


def test_folded_meanings_read_no_scene():
    for t, meaning in MEANINGS.items():
        if meaning.constant:
            assert meaning.value.__module__.rsplit(".", 1)[1] + ".py" in FOLDED, t
