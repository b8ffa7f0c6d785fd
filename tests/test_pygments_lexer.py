"""The Pygments lexer: every stdlib file lexes without an error token and
round-trips, the token types are the ones documentation expects, and the
entry point is registered (so `pygmentize -l matc` finds it once installed)."""
from __future__ import annotations

from importlib.metadata import entry_points
from pathlib import Path

import pytest
from pygments.token import Comment, Error, Keyword, Name, Number, String

from matc.editors.pygments_lexer import MatcLexer

ROOT = Path(__file__).resolve().parent.parent


def tokens(text: str):
    return [(t, v) for t, v in MatcLexer().get_tokens(text) if v.strip()]


def test_stdlib_lexes_cleanly_and_round_trips():
    for p in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")):
        text = p.read_text(encoding="utf-8")
        got = list(MatcLexer().get_tokens(text))
        assert "".join(v for _, v in got) == text, p.name
        assert not [v for t, v in got if t in Error], p.name


def test_token_types():
    text = ('import "lib.mat"\nfn f(x) = x * 2\nmaterial m {\n    c = #a0b1c2  # note #ffffff\n'
            '    n = noise(perlin, view()) * inf + f(nan)\n    r = ramp(n, channel: red) { 0: c }\n'
            '    output color(front: n) }\n')
    got = dict((v, t) for t, v in reversed(tokens(text)))
    assert got["import"] in Keyword and got["material"] in Keyword and got["fn"] in Keyword
    assert got["m"] in Name.Class and got["color"] in Name.Label
    assert got["#a0b1c2"] in Number and got["# note #ffffff"] in Comment
    assert got["inf"] in Number and got["nan"] in Number and got["2"] in Number
    assert got["noise"] in Name.Builtin and got["f"] in Name.Function
    assert got["perlin"] in Name.Constant and got["channel"] in Name.Attribute
    assert got["lib.mat"] in String


def test_entry_point_is_declared_and_found():
    import tomllib
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["pygments.lexers"]
    assert declared == {"matc": "matc.editors.pygments_lexer:MatcLexer"}
    if not any(ep.name == "matc" for ep in entry_points(group="pygments.lexers")):
        pytest.skip("the installed matc was installed before its lexer entry point: pip install -e .")
    from pygments.lexers import get_lexer_by_name
    assert type(get_lexer_by_name("matc")).__name__ == "MatcLexer"
