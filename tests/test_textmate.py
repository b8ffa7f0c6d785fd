"""The TextMate grammar (editors/vscode/syntaxes/matc.tmLanguage.json),
tokenised as VS Code does: vscode-textmate and vscode-oniguruma under Node.js,
from the project-local editors/node (installed by .ci/run)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from matc.frontend.builtins import BUILTINS, ENUM_WORDS

ROOT = Path(__file__).resolve().parent.parent
GRAMMAR = ROOT / "editors" / "vscode" / "syntaxes" / "matc.tmLanguage.json"
MODULES = ROOT / "editors" / "node" / "node_modules"
NODE = shutil.which("node")

pytestmark = [pytest.mark.node, pytest.mark.skipif(NODE is None, reason="Node.js is not installed")]


def tokenise(docs: dict) -> dict:
    """name -> lines -> [(text, scopes)]."""
    if not (MODULES / "vscode-textmate").is_dir():
        pytest.fail("vscode-textmate is missing: run the npm install step of .ci/run")
    got = subprocess.run([NODE, str(ROOT / "tests" / "editors" / "tokenize.js")],
                         input=json.dumps({"grammar": str(GRAMMAR), "docs": docs}), capture_output=True,
                         text=True, env={**os.environ, "NODE_PATH": str(MODULES)}, timeout=120, check=True)
    return {name: [[(t["text"], t["scopes"]) for t in line] for line in lines]
            for name, lines in json.loads(got.stdout).items()}


def scopes_of(lines, text: str) -> list[list[str]]:
    """The scopes of every token whose text is ``text``."""
    return [s for line in lines for t, s in line if t == text]


def scope(lines, text: str) -> str:
    """The innermost scope of the first token ``text``."""
    found = scopes_of(lines, text)
    assert found, f"no token {text!r}"
    return found[0][-1]


TRICKY = {
    "colour_or_comment": '# a comment with #ffffff in it\nmaterial m { c = #a0B1c2  # trailing\n'
                         '    d = #a0b1c2x\n    output color(front: c) }\n',
    "numbers": "material n {\n    a = 1 + 2.5 - .5 * 1e3 / 1.5E-2\n    b = inf - nan + -inf\n"
               "    output color(front: a * b) }\n",
    "strings": 'material s {\n    g = geometry("map_u", "a \\"q\\" b", "")\n    bad = "unterminated\n'
               '    x = 1\n}\n',
    "functions": "fn tint(x,\n        c) = x * c   # params over two lines\n"
                 "material f { output color(front: tint(rgb(1, 0, 0), view())) }\n",
    "keywords": 'import "lib.mat"\nmaterial k {\n    r = ramp(noise(perlin_signed, view()), channel: red, '
                'mode: smooth) {\n        0: #000000\n        1: rgb(1, 1, 1)\n    }\n'
                '    t = texture(3, view(), filtered: false)\n    output displacement(front: r, back: t)\n}\n',
}


@pytest.fixture(scope="module")
def tricky():
    return tokenise(TRICKY)


def test_keywords_and_declarations(tricky):
    k = tricky["keywords"]
    assert scope(k, "import") == "keyword.control.import.matc"
    assert scope(k, "material") == "keyword.declaration.material.matc"
    assert scope(k, "k") == "entity.name.type.material.matc"
    assert scope(k, "output") == "keyword.other.output.matc"
    assert scope(k, "displacement") == "entity.name.tag.output-label.matc"
    assert scope(k, "r") == "entity.name.variable.binding.matc"
    assert scope(k, "channel") == "variable.parameter.named.matc"
    assert scope(k, "perlin_signed") == "constant.language.enum.matc"
    assert scope(k, "false") == "constant.language.matc"
    f = tricky["functions"]
    assert scope(f, "fn") == "keyword.declaration.function.matc"
    assert scope_of_first(f, 0, "tint") == "entity.name.function.matc"
    assert scope(f, "c") == "variable.parameter.matc"            # on the declaration's second line
    assert scopes_of(f, "tint")[-1][-1] == "entity.name.function.call.matc"
    assert scope(f, "rgb") == "support.function.builtin.matc"


def scope_of_first(lines, n: int, text: str) -> str:
    return next(s for t, s in lines[n] if t == text)[-1]


def test_numbers_including_inf_and_nan(tricky):
    n = tricky["numbers"]
    for text in ("1", "2.5", ".5", "1e3", "1.5E-2"):
        assert scope(n, text) == "constant.numeric.matc", text
    assert scope(n, "inf") == scope(n, "nan") == "constant.numeric.special.matc"
    assert scope(n, "-") == "keyword.operator.arithmetic.matc"


def test_colours_and_comments(tricky):
    c = tricky["colour_or_comment"]
    assert c[0][0][1][-1] == "punctuation.definition.comment.matc"
    assert all("comment.line.number-sign.matc" in s for _, s in c[0])     # a colour inside a comment is comment
    assert scope(c, "#a0B1c2") == "constant.other.color.rgb-value.hex.matc"
    assert "comment.line.number-sign.matc" in scopes_of(c, " trailing")[0]
    # seven characters after '#' make a comment, as the grammar's HEXCOLOR says
    assert "comment.line.number-sign.matc" in scopes_of(c, "a0b1c2x")[0]


def test_strings(tricky):
    s = tricky["strings"]
    assert scope(s, "map_u") == "string.quoted.double.matc"
    assert scope(s, '\\"') == "constant.character.escape.matc"
    # an unterminated string ends with its line; the next line is code again
    assert scope(s, "x") == "entity.name.variable.binding.matc"


def test_every_builtin_and_enum_word_has_its_scope():
    calls = "material e {\n" + "".join(f"    b{i} = {name}()\n" for i, name in enumerate(sorted(BUILTINS))) + "}\n"
    words = sorted({w for ws in ENUM_WORDS.values() for w in ws})
    # apart: a word can be both (linear() and the ramp type linear)
    enums = "material e {\n" + "".join(f"    w{i} = {w}\n" for i, w in enumerate(words)) + "}\n"
    got = tokenise({"calls": calls, "enums": enums})
    for name in BUILTINS:
        assert scope(got["calls"], name) == "support.function.builtin.matc", name
    for w in words:
        assert scope(got["enums"], w) == "constant.language.enum.matc", w


def test_every_stdlib_file_tokenises_with_known_scopes():
    files = sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))
    assert files
    got = tokenise({p.name: p.read_text(encoding="utf-8") for p in files})
    for name, lines in got.items():
        for line in lines:
            for text, scopes in line:
                # every token that is not blank has a scope beyond the file's
                if text.strip():
                    assert len(scopes) > 1, (name, text)
                    assert all(s.endswith(".matc") for s in scopes), (name, text, scopes)
