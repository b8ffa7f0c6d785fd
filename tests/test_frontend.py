"""The front end beyond tests/fixtures/passes/lower.txt: parse trees, imports from
real directories, depth, what a printout cannot compare, and the LALR table
generated into the package."""
import dataclasses
import json
from pathlib import Path

import pytest

from matc.ir import fragments as ir
from matc.frontend import parser as P, parser_table
from matc.frontend.loader import load_source
from matc.frontend.parser import parse

ROOT = Path(__file__).resolve().parent.parent


def lower(src, path="t.mat"):
    r = load_source(src, path)
    return r.materials, r.diagnostics


def test_bindings_are_declarations_order_does_not_matter():
    a, _ = lower("material m { output color(x) x = y * 2 y = view() }")
    b, _ = lower("material m { y = view() x = y * 2 output color(x) }")
    ka = sorted(ir.fragment_key(f) for f in a[0].fragments.values())
    kb = sorted(ir.fragment_key(f) for f in b[0].fragments.values())
    assert ka == kb


def test_a_missing_import_has_a_code_and_a_span():
    # here, not in lower.txt: the message names the stdlib directory, which is where the checkout is
    _, diags = lower('import "no-such-file.mat"\nmaterial m { output color(1) }')
    (d,) = diags
    assert d.code == "E103" and (d.span.file, d.span.line, d.span.col) == ("t.mat", 1, 8)


def test_comments_are_collected():
    module, _ = parse("# one\nmaterial m { # two\n output color(1) }\n")
    assert [c.text for c in module.comments] == ["# one", "# two"]


def test_import_from_stdlib_dir(tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "helpers.mat").write_text("fn double(x) = x * 2\n")
    monkeypatch.setenv("MATC_PATH", str(lib))
    src = tmp_path / "a.mat"
    src.write_text('import "helpers.mat"\nmaterial m { output color(double(view())) }\n')
    (m,), diags = lower(src.read_text(), str(src))
    assert diags == []


def test_unused_import_is_a_warning(tmp_path, codes):
    (tmp_path / "h.mat").write_text("fn double(x) = x * 2\n")
    src = tmp_path / "a.mat"
    _, diags = lower('import "h.mat"\nmaterial m { output color(1) }\n', str(src))
    assert codes(diags) == ["W408"]


@pytest.mark.slow
def test_deep_nesting_does_not_recurse_out():
    from matc.system.deep import run_deep
    src = "material m { output color(" + "(" * 10000 + "view()" + ")" * 10000 + " + " + \
          " + ".join(["1"] * 10000) + ") }"
    mats, diags = run_deep(lower, src)
    assert diags == [] and len(mats[0].fragments) > 20000




# --------------------------------------------------------------------------- the LALR table in the package

def _shape(x):
    """A syntax tree as plain values, to compare two parses (the nodes have no __eq__)."""
    if dataclasses.is_dataclass(x):
        return (type(x).__name__, *(_shape(getattr(x, f.name)) for f in dataclasses.fields(x)))
    if isinstance(x, (list, tuple)):
        return [_shape(v) for v in x]
    return x


def test_the_packaged_lalr_table_is_the_grammars():
    import lark
    table = json.loads(parser_table.TABLE_PATH.read_text(encoding="utf-8"))
    text = P.grammar_path().read_text(encoding="utf-8")
    assert table["grammar"] == text, "matc/data/grammar/matc.lark changed: run python -m matc.frontend.parser_table"
    assert '"frontend/lalr_table.json"' in (ROOT / "pyproject.toml").read_text()     # installed with matc
    if table["lark"] != lark.__version__:
        pytest.skip(f"the table is Lark {table['lark']}'s, this is Lark {lark.__version__}: matc analyses the "
                    "grammar at each start until python -m matc.frontend.parser_table is run")
    assert parser_table.table_json(text) == parser_table.TABLE_PATH.read_text(encoding="utf-8")


def test_the_table_parses_as_the_grammar_analysed_afresh(monkeypatch):
    import lark
    if json.loads(parser_table.TABLE_PATH.read_text(encoding="utf-8"))["lark"] != lark.__version__:
        pytest.skip("the table is another Lark's")
    from_table = P._parser()
    assert from_table.source_path == "<deserialized>"       # the table was used, not the grammar analysed
    monkeypatch.setattr(P, "_from_table", lambda text, kw: None)
    monkeypatch.setattr(P, "_PARSER", None)
    analysed = P._parser()
    assert analysed.source_path != "<deserialized>"
    sources = [p.read_text(encoding="utf-8") for p in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))]
    sources += [p.read_text(encoding="utf-8") for p in sorted((ROOT / "tests" / "corpus" / "multi").glob("*.mat"))]
    sources += ["material m { output color(rgb(1, 2) x = ( }", "fn f(a, = a\nmaterial { [1, 2 }", "import 3"]
    for src in sources:
        monkeypatch.setattr(P, "_PARSER", analysed)
        want = P.parse(src)
        monkeypatch.setattr(P, "_PARSER", from_table)
        got = P.parse(src)
        assert (_shape(got[0]), got[1]) == (_shape(want[0]), want[1]), src


@pytest.mark.parametrize("spoil", ["grammar", "lark", "garbage", "missing"])
def test_a_table_not_of_this_grammar_and_lark_is_not_used(tmp_path, monkeypatch, spoil):
    table = json.loads(parser_table.TABLE_PATH.read_text(encoding="utf-8"))
    if spoil in ("grammar", "lark"):
        table[spoil] += " "
    fake = tmp_path / "lalr_table.json"
    if spoil != "missing":
        fake.write_text("{not json" if spoil == "garbage" else json.dumps(table), encoding="utf-8")
    monkeypatch.setattr(P, "TABLE_PATH", fake)
    assert P._from_table(P.grammar_path().read_text(encoding="utf-8"), {}) is None
