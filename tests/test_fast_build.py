"""matc.frontend.fast_build: the tree built in the fast loop is the one Lark
and matc.frontend.parser._Build build (every node, field and span, the
comments, the diagnostics), on random texts made of the language's pieces;
its lexing for the formatter is Lark's; and the formatter's check by tokens
(parser.same_code) says yes only where the parse cannot differ."""
from __future__ import annotations

import random
from pathlib import Path

import pytest
from lark.exceptions import UnexpectedInput

import matc.frontend.parser as P
from matc.frontend.fast_parse import Unclean
from matc.frontend.format import format_parsed, format_source
from tests.test_incremental import parsed

ROOT = Path(__file__).resolve().parent.parent
TEXTS = [p.read_text(encoding="utf-8", errors="replace")
         for p in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))]

#: Expression pieces, most of them valid where they fall: the random texts
#: below are mostly clean, so the fast loop builds most of them.
ATOMS = ["1", "0.5", "2e-3", ".25", "#aBcDeF", '"s\\"q"', "x", "uv", "rgb(1, 0, 0)", "f()", "[1, 2,]", "[]",
         "light(direct_and_ambient, falloff: 0.1,)", "ramp(x) { 0: #000000 1: rgb(1,1,1) }",
         "ramp(x) { -2: inf (-1): 0.25 }", "ramp(x) { 0: rgb (1, 0, 0) }", "(x)", "- - x", "-(1)"]


def expr(rng: random.Random, depth: int = 0) -> str:
    if depth > 3 or rng.random() < 0.4:
        return rng.choice(ATOMS)
    kind = rng.randrange(4)
    if kind == 0:
        return f"{expr(rng, depth + 1)} {rng.choice('+-*/')} {expr(rng, depth + 1)}"
    if kind == 1:
        return f"({expr(rng, depth + 1)})"
    if kind == 2:
        args = [expr(rng, depth + 1) if rng.random() < 0.7 else f"k: {expr(rng, depth + 1)}" for _ in range(3)]
        return f"g({', '.join(args)}{rng.choice(['', ','])})"
    return "-" + expr(rng, depth + 1)


def program(rng: random.Random) -> str:
    out = ['import "common.mat"  # a comment'] if rng.random() < 0.5 else []
    out.append(f"fn f(a, b{rng.choice(['', ','])}) = {expr(rng)}")
    for k in range(rng.randint(1, 3)):
        members = [f"    b{i} = {expr(rng)}{rng.choice(['', '  # why'])}" for i in range(rng.randint(0, 4))]
        members.append(f"    output color(front: {expr(rng)})")
        out.append(f"material m{k} {{\n" + "\n".join(members) + "\n}")
    text = "\n\n".join(out) + "\n"
    if rng.random() < 0.3:              # a slip: the text goes to Lark and its recovery
        p = rng.randrange(len(text))
        text = text[:p] + rng.choice(["(", ")", "}", "=", ",", "@", '"', "material "]) + text[p:]
    return text


def both(text: str, first_line: int, monkeypatch):
    """(parse with the fast loop where it takes the text, whether it did; parse by Lark alone)."""
    took = []
    real = P.parse_clean

    def counted(*a):
        got = real(*a)
        took.append(1)
        return got
    monkeypatch.setattr(P, "parse_clean", counted)
    fast = parsed(*P.parse(text, "/x/a.mat", first_line))

    def refuse(*a):
        raise Unclean()
    monkeypatch.setattr(P, "parse_clean", refuse)
    lark = parsed(*P.parse(text, "/x/a.mat", first_line))
    monkeypatch.setattr(P, "parse_clean", real)
    return fast, bool(took), lark


@pytest.mark.parametrize("seed", range(3))
def test_the_fast_tree_is_lark_s_tree_on_random_programs(seed, monkeypatch):
    rng = random.Random(seed)
    fast_count = 0
    for _ in range(60):
        text = program(rng)
        fast, took, lark = both(text, rng.choice([1, 1, 12]), monkeypatch)
        assert fast == lark, text
        fast_count += took
    assert fast_count >= 30                 # most texts were the fast loop's


@pytest.mark.parametrize("make", [
    lambda n: "material m { a = " + "-" * (n - 1) + "b }",             # the brace and n - 1 minus signs
    # a name does not end a run of minus signs (the watch never sees a name)
    lambda n: "material m { a = - x " + "- " * (n - 2) + "y }",
    lambda n: "material m { a = " + "(" * (n - 1) + "1" + ")" * (n - 1) + " }"])
def test_the_nesting_limit_is_lark_s_at_its_edge(make, monkeypatch):
    # a limit of 40 in both (the watch and the fast loop read it from their
    # modules): the same code as at the real limit, at a thousandth of the cost
    import matc.frontend.fast_build as FB
    monkeypatch.setattr(P, "MAX_NESTING", 40)
    monkeypatch.setattr(FB, "MAX_NESTING", 40)
    for n in (39, 40, 41):
        fast, took, lark = both(make(n), 1, monkeypatch)
        assert fast == lark
        assert took == (n <= 40)            # the fast loop takes exactly what Lark finds no E109 in
        assert (n > 40) == any(code == "E109" for code, _, _ in fast[2])


#: Past a nesting limit of 12 (patched in): in brackets of every kind, minus
#: signs, a ramp block and its points, after comments, strings and a clean
#: declaration; a syntax error before the deep token or after it; a CRLF file.
TOO_DEEP = ["material m {\n  a = " + "(" * 13 + "1" + ")" * 13 + "\n}\n",
            "# c\nfn f(x) = x\nmaterial m {\n  a = " + "-" * 13 + "1\n}\n",
            'material m {\n  a = min(' + "[" * 12 + "1" + "]" * 12 + ")\n}\n",
            "material m {\n  a = ramp(x) { 0: " + "(" * 12 + "1" + ")" * 12 + " }\n}\n",
            "material m {\n  a = " + "ramp(" * 12 + "x" + ") { 0: 1 }" * 12 + "\n}\n",
            'material m {\n  s = "((((((((((((((("\n  a = ' + "- (" * 12 + "1" + ")" * 12 + "\n}\n",
            "material m {\n  a = = 1\n  b = " + "(" * 13 + "1" + ")" * 13 + "\n}\n",
            "material m {\n  b = " + "(" * 13 + "1" + ")" * 13 + "\n  a = = 1\n}\n",
            "material m {\r\n  b = " + "((" * 7 + "1" + "))" * 7 + "\r\n}\r\n"]


def test_too_deep_is_lark_s_e109_without_lark(monkeypatch):
    """The fast parse reports E109 itself where the tokens before the deep
    one parse cleanly, as Lark would report it (the same diagnostic, no
    tree), from any first line and whether or not it keeps the tokens; a
    syntax error before it is still Lark's to report."""
    import matc.frontend.fast_build as fb
    monkeypatch.setattr(fb, "MAX_NESTING", 12)
    monkeypatch.setattr(P, "MAX_NESTING", 12)
    lark_runs = []
    real_items = P._items

    def items(*a):
        lark_runs.append(1)
        return real_items(*a)
    monkeypatch.setattr(P, "_items", items)
    fast = []
    for t in TOO_DEEP:
        for first in (1, 7):
            kept: list = []
            got = P.parse(t, "/x/a.mat", first, kept)
            assert parsed(*got) == parsed(*P.parse(t, "/x/a.mat", first)) and kept == []
            assert "E109" in [d.code for d in got[1]], t
            fast.append((t, first, parsed(*got)))
    assert len(lark_runs) == 2 * 2          # only the text with an error before the deep token: two lines, kept or not

    def refuse(*a):
        raise Unclean()
    monkeypatch.setattr(P, "parse_clean", refuse)
    for t, first, got in fast:
        assert parsed(*P.parse(t, "/x/a.mat", first)) == got, t


def test_the_formatter_s_tokens_are_lark_s():
    lark = P._Parser().lark
    for text in TEXTS + ["material m {\r\n\ta = 1\r\n}  # end", "materialx = fnord"]:
        want = [(t.type, str(t), t.line, t.column, t.end_line, t.end_column) for t in lark.lex(text, dont_ignore=True)]
        assert P.lex_layout(text) == want


def test_the_formatter_s_code_tokens_are_its_tokens_but_white_space():
    rng = random.Random(5)
    texts = TEXTS + ["material m {\r\n\ta = 1\r\n}  # end\n\n  ", "materialx = fnord", "  \n# c\n\n",
                     "a\f=\t1 \n\n  # x  \n"] + [program(rng) for _ in range(40)]
    for text in texts:
        for line in (1, 7):
            try:
                want = [t for t in P.lex_layout(text, line) if t[0] != "WS"]
            except UnexpectedInput:     # a slip no terminal takes: refused the same way
                with pytest.raises(UnexpectedInput):
                    P.lex_layout(text, line, code=True)
                continue
            assert P.lex_layout(text, line, code=True) == want, text
    with P._in_use() as p:              # the fast lexer's, not Lark's (which lex_layout falls back to)
        from matc.frontend.fast_build import lex_code
        for text in TEXTS:
            assert lex_code(p, text) == [t for t in P.lex_layout(text) if t[0] != "WS"]


def test_same_code_only_where_the_parse_cannot_differ():
    text = "material m {\n  r = ramp(x) { -2: inf (-1): 0.25 }  # c\n  output color(front: f(1, 2))\n}\n"
    assert P.same_code(text, text.replace("  ", "    ").replace("\n", "\n\n"))
    assert not P.same_code(text, text.replace("inf (-1)", "inf(-1)"))     # a call now, not a point
    assert not P.same_code(text, text.replace("f(1, 2)", "f(1, 2,)"))
    assert not P.same_code(text, text.replace("# c", "# d"))
    assert not P.same_code(text, text.replace("{ -2", "{ @ -2"))


_COMMA_TEXT = ("fn f(a, b) = g(a, k: [1, 2]) * (b)\nmaterial m {\n  r = ramp(x) { -2: inf (-1): 0.25 }\n"
               "  e = h() + [] + (1)\n  output color(front: f(1, 2))\n}\n")


@pytest.mark.parametrize("old, new", [("f(a, b)", "f(a, b,)"), ("k: [1, 2]", "k: [1, 2,]"), ("2])", "2],)"),
                                      ("f(1, 2))", "f(1, 2,),)")])
def test_same_code_takes_trailing_commas_of_arguments_parameters_and_lists(old, new):
    other = _COMMA_TEXT.replace(old, new)
    assert P.same_code(_COMMA_TEXT, other, commas=True) and P.same_code(other, _COMMA_TEXT, commas=True)
    assert not P.same_code(_COMMA_TEXT, other)
    assert P.parse(other)[1] == []


@pytest.mark.parametrize("old, new", [
    ("(b)", "(b,)"), ("(1)", "(1,)"),                           # a grouping parenthesis
    ("inf (-1)", "inf (-1,)"),                                  # a ramp point's, after a name and a space
    ("h()", "h(,)"), ("[]", "[,]"),                             # nothing before the comma
    ("f(a, b)", "f(a, b,,)"), ("f(1, 2)", "f(1, 2, ,)"),        # two, or after one already there
    ("0.25 }", "0.25, }"), ("f(1, 2)", "f(1 2)"), ("f(1, 2)", "f(1, 2, 3)"), ("h()", "h(1)")])
def test_same_code_refuses_any_other_comma(old, new):
    other = _COMMA_TEXT.replace(old, new)
    assert other != _COMMA_TEXT
    assert not P.same_code(_COMMA_TEXT, other, commas=True) and not P.same_code(other, _COMMA_TEXT, commas=True)


def test_a_comma_same_code_takes_parses_to_the_same_tree():
    """A comma dropped before a random closing bracket (or two) of random
    texts: wherever same_code(commas=True) says yes (either way round), the
    parse is clean and the same tree; and it says yes and no often (a check
    that refused all would pass)."""
    from matc.frontend.format import _shape
    rng = random.Random(7)
    said_yes = said_no = 0
    for _ in range(400):
        text = program(rng)
        module, diags = P.parse(text)
        closers = [i for i, ch in enumerate(text) if ch in ")]}"]
        if diags or not closers:
            continue
        cut = sorted(set(rng.choice(closers) for _ in range(rng.choice([1, 1, 2]))))
        other = "".join(text[a:b] + ("," if b < len(text) else "")
                        for a, b in zip([0] + cut, cut + [len(text)]))
        yes = P.same_code(text, other, commas=True)
        assert P.same_code(other, text, commas=True) == yes
        if not yes:
            said_no += 1
            continue
        said_yes += 1
        module2, diags2 = P.parse(other)
        assert diags2 == [] and _shape(module.items, []) == _shape(module2.items, []), other
    assert said_yes > 20 and said_no > 20


@pytest.mark.parametrize("text", TEXTS[:6] + ["material m {\n      a   =  1 # c\n  output color(front: a)\n}"])
def test_the_layout_checked_by_tokens_is_the_layout_checked_by_its_tree(text):
    assert format_source(text) == format_parsed(text)[0]


def test_the_comment_hosts_sweep_is_the_scan_it_replaced():
    """CommentPlacement.hosts (one sweep) picks, for a comment at every
    place, the anchor the scan over all anchors picked: the deepest around
    it, the first of the deepest."""
    from matc.frontend.format import _Layout
    rng = random.Random(3)
    checked = 0
    for _ in range(120):
        text = "\n".join(line.replace(" + ", f" +  # c{rng.randrange(9)}\n ", 1) if rng.random() < 0.5 else line
                         for line in program(rng).split("\n"))
        module, diags = P.parse(text)
        if diags:
            continue
        lay = _Layout(text, module)
        lay.collect()
        inner = [(nxt - 1, nxt, c) for nxt, c in lay.comment_toks]

        def scan(prev, nxt):
            host = None
            for a in lay.anchors:
                if a.start <= prev and nxt <= a.end and (host is None or a.depth > host.depth):
                    host = a
            return host
        assert [id(a) for a in lay.hosts(inner)] == [id(scan(p, q)) for p, q, _ in inner], text
        checked += len(inner)
    assert checked > 100


def test_white_space_is_taken_with_the_next_token_only_where_lark_would_skip_it():
    from re import _parser as sre

    import matc.frontend.fast_build as FB
    P.parse("material m {}")
    with P._in_use() as p:
        P.parse_clean(p, "material m {}", "a.mat")
        assert p.fast.match_code is not p.fast.match        # this grammar's WS is taken so
    assert not FB._may_start(list(sre.parse(r"[A-Za-z_][A-Za-z0-9_]*")), " ")
    assert not FB._may_start(list(sre.parse(r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")), "\n")
    for pattern in (r"\s*x", r"[^a]", r" ", r"(?:a|\t)", r"\S?x"):     # could start with white space, or unsure
        assert any(FB._may_start(list(sre.parse(pattern)), c) for c in " \t")


def test_each_rules_child_filter_is_lark_s():
    """A reduction's filter, written out as code (fast_build._plan_code),
    keeps, splices and pads each rule's children as Lark's own filter does:
    the same list, and the same list object where Lark grows a child's in
    place (an empty one passed over), for every empty or not spliced child."""
    import copy
    import itertools
    from types import SimpleNamespace

    import matc.frontend.fast_build as FB
    from lark.parse_tree_builder import ChildFilterLALR, ChildFilterLALR_NoPlaceholders
    with P._in_use() as p:
        callbacks = p.lark.parser.parser.parser.callbacks
    checked = 0
    for rule, cb in callbacks.items():
        if type(cb) not in (ChildFilterLALR, ChildFilterLALR_NoPlaceholders):
            continue
        plan = ([(i, bool(e), (rest[0] if rest else 0)) for i, e, *rest in cb.to_include],
                getattr(cb, "append_none", 0) or 0)
        spliced = [i for i, e, _ in plan[0] if e]
        for fills in itertools.product([0, 2], repeat=len(spliced)):
            ours = [f"c{k}" for k in range(len(rule.expansion))]
            for i, n in zip(spliced, fills):
                ours[i] = FB._Inline(f"{i}.{j}" for j in range(n))
            theirs = [SimpleNamespace(children=FB._Inline(c)) if i in spliced else c for i, c in enumerate(ours)]
            lark = copy.copy(cb)
            lark.node_builder = lambda f: f
            want = lark(theirs)
            got = FB._with_plan(plan, lambda f, file: f, False)(list(ours), "a.mat")
            assert got == want, (rule, fills)
            assert [got is c for c in ours] == [want is getattr(c, "children", None) for c in theirs], (rule, fills)
            checked += 1
    assert checked > 30
