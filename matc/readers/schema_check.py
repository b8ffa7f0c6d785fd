"""Checking decoded JSON against a shipped JSON Schema, and saying what is wrong
in words: the readers of matc-graph and scene files both use this.

``jsonschema`` finds the problems; this module picks, for each, the value that
is really wrong (inside a ``oneOf``/``anyOf``, the branch whose kind of value
the instance is) and words what the schema asks for there.  Callers give the
words of the schema parts they name themselves (by the part's identity).

``jsonschema`` takes about a millisecond a fragment, a minute and a half for a
graph of 30,000 (on the 2-core CI machine), so a document is first put to
``jsonschema_rs`` (the same schema, compiled; 0.25 s for those 30,000): only a
document it does not accept is walked by ``jsonschema``, which has the last
word (numbers beyond 64 bits, which jsonschema_rs refuses, are fine there).

A document it does not accept is walked by ``jsonschema`` only where
jsonschema_rs found something: the items of the arrays a caller names as
checked item by item (a graph's materials and fragments) that jsonschema_rs
accepts are left out of the walk, and the walk's paths are put back into the
whole document's numbering.  One wrong value among 30,000 fragments is then a
walk of one fragment, not a minute and a half; the problems are the same.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterator

DATA = Path(__file__).resolve().parent.parent / "data"


@dataclass(frozen=True)
class Problem:
    """One way a value breaks the schema: ``at`` is the path of keys and indices
    to the offending value, ``key`` whether the problem is the key itself (an
    unknown key) rather than its value.  A key the schema's propertyNames
    refuses is reported at its value, with ``detail`` the key."""
    at: tuple
    kind: str             # "unknown-key", "missing-key", "value"
    detail: object        # the key (unknown-key, missing-key) or the offending value
    schema: object        # the schema part the value fails
    key: bool = False


@lru_cache(maxsize=None)
def schema(name: str) -> dict:
    """The shipped schema ``matc/data/NAME`` (one object: callers name its parts
    by identity, and jsonschema's findings point at them)."""
    return json.loads((DATA / name).read_text(encoding="utf-8"))


@lru_cache(maxsize=None)
def validator(name: str):
    """jsonschema's validator of the shipped schema ``matc/data/NAME`` (imported
    only when a document has something to report)."""
    import jsonschema
    return jsonschema.Draft202012Validator(schema(name))


@lru_cache(maxsize=None)
def _fast(name: str):
    """jsonschema_rs's validator of the same schema, or None without it."""
    try:
        import jsonschema_rs
    except ImportError:
        return None
    return jsonschema_rs.validator_for(schema(name))


def _accepted_at_once(name: str, value) -> bool:
    fast = _fast(name)
    if fast is None:
        return False
    try:
        return fast.is_valid(value)
    except (ValueError, TypeError, OverflowError):
        return False


def _deepest(e):
    """Inside a oneOf/anyOf: the branch errors that are not just "the value is
    of another type"; if they all come from one branch, the most specific of
    them, else ``e`` itself."""
    while e.validator in ("oneOf", "anyOf") and e.context:
        same_place = list(e.absolute_path)
        real = [c for c in e.context if not (c.validator == "type" and list(c.absolute_path) == same_place)]
        branches = {c.relative_schema_path[0] for c in real}
        if len(branches) != 1:
            break
        e = min(real, key=lambda c: -len(c.absolute_path))
    return e


def _flagged(name: str, value, limit: int):
    """The paths jsonschema_rs finds a problem at, the first ``limit`` in
    document order; None where it cannot say (jsonschema then walks it all)."""
    fast = _fast(name)
    if fast is None:
        return None
    try:
        paths = {tuple(e.instance_path) for e in fast.iter_errors(value)}
    except (ValueError, TypeError, OverflowError):
        return None
    return sorted(paths, key=lambda at: [(isinstance(k, str), k) for k in at])[:limit]


def _kept(value, pattern: tuple, flagged: list, at: tuple = ()) -> list:
    """The arrays matching ``pattern`` (keys, "*" for every index) in
    ``value``, each as (its path, its items' indices some flagged path goes
    through): ``[(path, [i, ...]), ...]``."""
    if not pattern:
        if not isinstance(value, list):
            return []
        inside = {p[len(at)] for p in flagged if len(p) > len(at) and p[:len(at)] == at}
        return [(at, sorted(i for i in inside if isinstance(i, int)))]
    key, rest = pattern[0], pattern[1:]
    if key == "*":
        steps = list(enumerate(value)) if isinstance(value, list) else []
    else:
        steps = [(key, value[key])] if isinstance(value, dict) and key in value else []
    return [got for k, v in steps for got in _kept(v, rest, flagged, (*at, k))]


def _pruned(value, arrays: list):
    """(``value`` with each array of ``arrays`` holding only its kept items, a
    function putting a path of that document back into ``value``'s numbering)."""
    keep = dict(arrays)                     # an array's path in ``value`` -> the indices kept
    above = {path[:j] for path in keep for j in range(len(path))}

    def rebuilt(v, at: tuple):
        if at in keep and isinstance(v, list):
            return [rebuilt(v[i], (*at, i)) for i in keep[at]]
        if at in above and isinstance(v, dict):
            return {k: rebuilt(x, (*at, k)) for k, x in v.items()}
        if at in above and isinstance(v, list):
            return [rebuilt(x, (*at, i)) for i, x in enumerate(v)]
        return v                            # shared, not copied: the walk only reads

    def renumbered(at: tuple) -> tuple:
        out: list = []
        for k in at:
            kept = keep.get(tuple(out))
            out.append(kept[k] if kept is not None and isinstance(k, int) and 0 <= k < len(kept) else k)
        return tuple(out)
    return rebuilt(value, ()), renumbered


def _value_at(value, at: tuple):
    for k in at:
        value = value[k]
    return value


def problems(name: str, value, limit: int = 100, items_of: tuple = ()) -> Iterator[Problem]:
    """How ``value`` breaks the schema ``matc/data/NAME``, at most ``limit``
    problems.  ``items_of``: patterns of the paths of arrays the schema checks
    item by item (``items`` alone: no ``minItems``, ``uniqueItems`` or
    ``contains`` on the array), outer arrays first, e.g. ``(("materials",),
    ("materials", "*", "fragments"))``."""
    if _accepted_at_once(name, value):
        return
    walked, renumbered = value, (lambda at: at)
    flagged = _flagged(name, value, limit) if items_of else None
    if flagged is not None:
        arrays = [got for pattern in items_of for got in _kept(value, pattern, flagged)]
        walked, renumbered = _pruned(value, arrays)
    n = 0
    for e in validator(name).iter_errors(walked):
        e = _deepest(e)
        at, instance = renumbered(tuple(e.absolute_path)), e.instance
        if walked is not value and isinstance(instance, (dict, list)):
            instance = _value_at(value, at)         # the document's own, not its pruned copy
        if e.validator == "additionalProperties" and isinstance(instance, dict):
            allowed = e.schema.get("properties", {})
            found = [Problem((*at, k), "unknown-key", k, e.schema, True) for k in instance if k not in allowed]
        elif e.validator == "required" and isinstance(instance, dict):
            found = [Problem(at, "missing-key", k, e.schema) for k in e.validator_value if k not in instance]
        elif "propertyNames" in e.relative_schema_path:
            found = [Problem((*at, instance), "value", instance, e.schema)]   # said at its value
        else:
            found = [Problem(at, "value", instance, e.schema)]
        for p in found:
            yield p
            n += 1
            if n >= limit:
                return


_TYPE_WORDS = {"object": "an object", "array": "an array", "string": "a string", "boolean": "true or false",
               "integer": "an integer", "number": "a number", "null": "null"}


def words(sub, named: dict, root) -> str:
    """What schema part ``sub`` asks for, in words; ``named``: id(part) -> words
    for the parts the caller names; ``root``: the whole schema (for $ref)."""
    if id(sub) in named:
        return named[id(sub)]
    if not isinstance(sub, dict):
        return "nothing"            # the schema "false"
    if "const" in sub:
        return json.dumps(sub["const"])
    if "enum" in sub:
        return "one of " + ", ".join(json.dumps(x) for x in sub["enum"])
    for combined in ("anyOf", "oneOf"):
        if combined in sub:
            return " or ".join(words(s, named, root) for s in sub[combined])
    if "$ref" in sub:
        return words(resolve(root, sub["$ref"]), named, root)
    t = sub.get("type")
    if isinstance(t, list):
        return " or ".join(_TYPE_WORDS.get(x, x) for x in t)
    if t == "integer" and "minimum" in sub and "maximum" in sub:
        return f"an integer {sub['minimum']}..{sub['maximum']}"
    if t == "array" and isinstance(sub.get("items"), dict) and sub["items"].get("type") == "string":
        return "an array of strings"
    return _TYPE_WORDS.get(t, "a value of another kind")


def resolve(root, ref: str):
    node = root
    for part in ref.lstrip("#/").split("/"):
        node = node[part]
    return node
