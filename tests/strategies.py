"""Hypothesis strategies for random fragment graphs, shared by the test suite.

``materials()`` draws acyclic Materials that the wire encoder accepts: every
field holds a value its wire kind can carry (strings of at most 15 UTF-8 bytes
without NUL, enumeration values the protocol defines, 1..46 ramp points with
strictly increasing positions), every link names a fragment of the graph, and
the last fragment drawn is an Output.  Values are *not* range-checked for
meaning (a normal_falloff may be NaN): pass ``floats=`` to narrow them.

Graph ids are arbitrary distinct integers and the mapping's order is sometimes
shuffled, so that consumers cannot rely on ids being 0..n-1 or on fragments
coming after their dependencies.

Import with ``from strategies import materials, extreme_floats`` (pytest puts
tests/ on sys.path).
"""
from __future__ import annotations

import functools
import math

from hypothesis import strategies as st

from matc.ir.fragments import (BOOL, ENUM, FRAGMENT_CLASSES, IDENTITY16, MATRIX16, NAME, NAME_MAX_BYTES,
                     NO_NODE, NODE, OUTPUT_LABELS, RAMP_MAX_POINTS, RAMP_POINTS, REAL, REF,
                     FragmentType, Material, Program, RampPoint, wire_fields)

SPECIAL_FLOATS = (
    0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf,
    5e-324, -5e-324,                    # smallest denormal
    2.225073858507201e-308,             # largest denormal
    2.2250738585072014e-308,            # smallest normal
    1e308, -1e308, 1.7976931348623157e308, -1.7976931348623157e308,
    1.0, -1.0, 0.5, 1 / 3, 0.1,
)

CONVENTIONAL_NAMES = ("", "color", "displacement", "audio", "vertex", "map_u", "map_v",
                      "color_r", "color_g", "color_b", "fifteen_bytes_x", "\u00e9" * 7 + "a")


# Why the memos below: a strategy object works out its properties (is it empty,
# what it may force, ...) and validates itself once, at its first draw.  Made
# anew for each fragment of each example, that was over a third of the suite's
# time drawing graphs; made once, the same objects draw the same values from
# the same choices (hypothesis's own draws are unchanged).


@functools.cache
def extreme_floats() -> st.SearchStrategy[float]:
    """Any double, with NaN (several payloads), +-inf, -0.0, denormals and the
    extremes of the range drawn often."""
    return st.one_of(st.sampled_from(SPECIAL_FLOATS),
                     st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))


def _cut_utf8(s: str) -> str:
    # Cut at NAME_MAX_BYTES bytes without splitting a character.
    return s.encode("utf-8")[:NAME_MAX_BYTES].decode("utf-8", errors="ignore")


@functools.cache
def wire_names() -> st.SearchStrategy[str]:
    """Strings a string16 field can carry: at most 15 UTF-8 bytes, no NUL."""
    text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"),
                   max_size=NAME_MAX_BYTES).map(_cut_utf8)
    return st.one_of(st.sampled_from(CONVENTIONAL_NAMES), text)


def _ramp_points(floats):
    positions = st.lists(floats.filter(lambda x: x == x), min_size=1, max_size=RAMP_MAX_POINTS,
                         unique_by=lambda x: x).map(sorted).filter(lambda ps: ps[0] > ps[0] - 1)
    # (a first position where p - 1 == p, +-inf included, is E208: see validate)
    return positions.flatmap(lambda ps: st.tuples(*[
        st.builds(RampPoint, st.just(p), floats, floats, floats) for p in ps]))


def _field_value(wf, floats, names, ref):
    k = wf.kind
    if k == REAL:
        return floats
    if k == ENUM:
        return st.sampled_from(list(wf.enum))
    if k == BOOL:
        return st.booleans()
    if k == NODE:
        return st.one_of(st.just(NO_NODE), st.integers(0, 0xFFFFFFFF))
    if k == NAME:
        return names
    if k == REF:
        return ref
    if k == MATRIX16:
        return st.one_of(st.just(IDENTITY16), st.tuples(*[floats] * 16))
    if k == RAMP_POINTS:
        return _ramp_points(floats)
    raise AssertionError(k)


def fragments(ftype: FragmentType, ref=st.none(), floats=None, names=None):
    """One fragment of type ``ftype`` whose links are drawn from ``ref``."""
    floats = extreme_floats() if floats is None else floats
    names = wire_names() if names is None else names
    cls = FRAGMENT_CLASSES[ftype]
    fields = _fields(ftype, floats, names)
    kwargs = {wf.name: ref if wf.kind == REF else fields[wf.name] for wf in wire_fields(cls)}
    return st.builds(cls, **kwargs)


@functools.lru_cache(maxsize=1024)
def _fields(ftype: FragmentType, floats, names) -> dict:
    """The strategies of ``ftype``'s fields other than its links (the caller's
    to add): one set for each type, floats and names (the key keeps those alive,
    so that an id is never another's)."""
    kwargs = {wf.name: _field_value(wf, floats, names, None) for wf in wire_fields(FRAGMENT_CLASSES[ftype])
              if wf.kind != REF}
    if ftype == FragmentType.OUTPUT:
        kwargs["label"] = st.one_of(st.sampled_from(OUTPUT_LABELS), names)
    return kwargs


#: Every fragment type, in FragmentType's order, as one strategy.
_TYPES = st.sampled_from(list(FragmentType))


@st.composite
def materials(draw, max_fragments: int = 12, *, floats=None, names=None,
              name=None) -> Material:
    """An acyclic Material with 1..max_fragments fragments, at least one Output."""
    n = draw(st.integers(1, max(1, max_fragments)))
    ids = draw(st.lists(st.integers(-5, 10 ** 6), min_size=n, max_size=n, unique=True))
    made = []
    for i in range(n):
        ref = st.none() if i == 0 else st.one_of(st.none(), st.sampled_from(ids[:i]))
        ftype = FragmentType.OUTPUT if i == n - 1 else draw(_TYPES)
        made.append(draw(fragments(ftype, ref, floats, names)))
    order = list(range(n))
    if draw(st.booleans()):
        order = draw(st.permutations(order))
    mname = draw(st.sampled_from(["m", "gray", "Shiny_2"])) if name is None else name
    return Material(mname, {ids[i]: made[i] for i in order})


@st.composite
def programs(draw, max_materials: int = 3, max_fragments: int = 8, **kw) -> Program:
    """A Program of 1..max_materials materials with distinct names."""
    k = draw(st.integers(1, max_materials))
    mats = [draw(materials(max_fragments, name=f"mat{i}", **kw)) for i in range(k)]
    return Program(tuple(mats))


__all__ = ["extreme_floats", "wire_names", "fragments", "materials", "programs",
           "SPECIAL_FLOATS"]
