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


def problems(name: str, value, limit: int = 100) -> Iterator[Problem]:
    """How ``value`` breaks the schema ``matc/data/NAME``, at most ``limit`` problems."""
    if _accepted_at_once(name, value):
        return
    n = 0
    for e in validator(name).iter_errors(value):
        e = _deepest(e)
        at = tuple(e.absolute_path)
        if e.validator == "additionalProperties" and isinstance(e.instance, dict):
            allowed = e.schema.get("properties", {})
            found = [Problem((*at, k), "unknown-key", k, e.schema, True) for k in e.instance if k not in allowed]
        elif e.validator == "required" and isinstance(e.instance, dict):
            found = [Problem(at, "missing-key", k, e.schema) for k in e.validator_value if k not in e.instance]
        elif "propertyNames" in e.relative_schema_path:
            found = [Problem((*at, e.instance), "value", e.instance, e.schema)]   # said at its value
        else:
            found = [Problem(at, "value", e.instance, e.schema)]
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
