"""GLSL names: identifiers made from material, output, layer and animation
names (injective, never reserved), and comments made from input text."""
from __future__ import annotations

import re

from matc.display import display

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


def bitmap_sampler(node: int) -> str:
    return f"matc_bitmap_{node}"


def animation_uniform(label: str) -> str:
    return f"matc_animation_{mangle(label)}"
