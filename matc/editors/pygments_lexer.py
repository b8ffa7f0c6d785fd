"""A Pygments lexer for the matc material language, registered as the
``pygments.lexers`` entry point ``matc``: ``pygmentize -l matc``, Sphinx and
MkDocs highlight ``.mat`` code with it.  The built-in names and enum words
are matc's own (matc.frontend.builtins), so the two never disagree."""
from __future__ import annotations

from pygments.lexer import RegexLexer, bygroups, words
from pygments.token import Comment, Keyword, Name, Number, Operator, Punctuation, String, Text, Whitespace

from matc.frontend.builtins import BUILTINS, ENUM_WORDS

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"


class MatcLexer(RegexLexer):
    """The matc material language (matc/data/grammar/matc.lark)."""
    name = "matc"
    aliases = ["matc", "mat"]
    filenames = ["*.mat"]
    mimetypes = ["text/x-matc"]

    tokens = {
        "root": [
            (r"\s+", Whitespace),
            (r"#[0-9a-fA-F]{6}(?![0-9a-zA-Z_])", Number.Hex),
            (r"#.*?$", Comment.Single),
            (r'"', String.Double, "string"),
            (r"\b(import)\b", Keyword.Namespace),
            (rf"\b(fn)(\s+)({_NAME})", bygroups(Keyword.Declaration, Whitespace, Name.Function)),
            (rf"\b(material)(\s+)({_NAME})", bygroups(Keyword.Declaration, Whitespace, Name.Class)),
            (rf"\b(output)(\s+)({_NAME})", bygroups(Keyword, Whitespace, Name.Label)),
            (r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", Number.Float),
            (words(("inf", "nan"), prefix=r"\b", suffix=r"\b"), Number.Float),
            (words(("true", "false", "none"), prefix=r"\b", suffix=r"\b"), Keyword.Constant),
            (words(sorted(BUILTINS), prefix=r"\b", suffix=r"(?=\s*\()"), Name.Builtin),
            (rf"{_NAME}(?=\s*\()", Name.Function),
            (rf"({_NAME})(\s*)(:)(?!\s*[:=])", bygroups(Name.Attribute, Text, Punctuation)),
            (words(sorted({w for ws in ENUM_WORDS.values() for w in ws}), prefix=r"\b", suffix=r"\b"),
             Name.Constant),
            (_NAME, Name.Variable),
            (r"[-+*/=]", Operator),
            (r"[(){}\[\],:]", Punctuation),
        ],
        "string": [
            (r'\\["\\]', String.Escape),
            (r'"', String.Double, "#pop"),
            (r"\n", String.Double, "#pop"),         # an unterminated string ends with its line
            (r'[^"\\\n]+', String.Double),
            (r"\\", String.Double),
        ],
    }
