"""The front end beyond tests/fixtures/passes/lower.txt: parse trees, imports from
real directories, depth, what a printout cannot compare, and the LALR table
generated into the package."""
import dataclasses
import json
import os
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


def _parsed(text: str, file: str, first_line: int):
    """A parse as plain values: the tree with every span, the comments, the diagnostics."""
    module, diags = parse(text, file, first_line)
    return _shape(module), [(d.code, d.message, d.span) for d in diags]


def test_two_threads_parsing_two_files_get_each_its_own_parse():
    """Two library callers parsing on two threads at once (a clean file with comments, through the
    fast loop; a broken one from line 7, through Lark's recovery) each get exactly their
    single-threaded parse, spans' files and lines and the comments included: no parse reads
    another's builder, nesting, comments or first line."""
    import sys
    import threading
    std = ROOT / "matc" / "data" / "stdlib_materials"
    jobs = [((std / "marble.mat").read_text(encoding="utf-8"), "a.mat", 1),
            ("# broken\nmaterial m { x = (1 +  # here\n output color(x) }\n"
             + (std / "fabric.mat").read_text(encoding="utf-8"), "b.mat", 7)]
    want = [_parsed(*job) for job in jobs]
    assert want[0][0] != want[1][0] and want[1][1] and not want[0][1]      # two different parses, one broken
    assert all(len(shape[-1]) > 5 for shape, _ in want)                    # each with comments of its own
    start = threading.Barrier(len(jobs))
    got: list = [[] for _ in jobs]

    def run(k: int) -> None:
        start.wait(30)
        for _ in range(40):
            got[k].append(_parsed(*jobs[k]))
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)         # threads switch every few bytecodes: a shared parser state would show
    try:
        threads = [threading.Thread(target=run, args=(k,), daemon=True) for k in range(len(jobs))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(300)
    finally:
        sys.setswitchinterval(switch)
    assert not any(t.is_alive() for t in threads)
    for k, results in enumerate(got):
        assert len(results) == 40 and all(r == want[k] for r in results), jobs[k][1]


def test_unsaved_texts_are_the_blocks_own_not_another_threads(tmp_path):
    """lint --fix's texts of files not saved yet stand for those files inside its block, in its
    thread: another thread importing the same file meanwhile reads the disk, and the block's end
    puts back the texts of the block around it."""
    import threading
    from matc.frontend.loader import unsaved_texts
    (tmp_path / "lib.mat").write_text("fn tint(x) = x * 0.5\n")
    main = 'import "lib.mat"\nmaterial m { output color(tint(rgb(1, 1, 1))) }\n'
    path = str(tmp_path / "main.mat")

    def codes() -> list:
        return [d.code for d in lower(main, path)[1]]
    assert codes() == []
    real = os.path.realpath(tmp_path / "lib.mat")
    with unsaved_texts({real: "fn other(x) = x\n"}):
        inside = codes()
        seen: list = []
        t = threading.Thread(target=lambda: seen.append(codes()))
        t.start()
        t.join(60)
        with unsaved_texts({real: "fn tint(x) = x\n"}):
            nested = codes()
        after_nested = codes()
    assert inside and inside == after_nested            # tint is not in the unsaved lib.mat
    assert seen == [[]] and nested == [] and codes() == []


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
    from_table = P._Parser()
    assert from_table.lark.source_path == "<deserialized>"  # the table was used, not the grammar analysed
    analysed = P._Parser(analyse=True)
    assert analysed.lark.source_path != "<deserialized>"
    sources = [p.read_text(encoding="utf-8") for p in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat"))]
    sources += [p.read_text(encoding="utf-8") for p in sorted((ROOT / "tests" / "corpus" / "multi").glob("*.mat"))]
    sources += ["material m { output color(rgb(1, 2) x = ( }", "fn f(a, = a\nmaterial { [1, 2 }", "import 3"]
    for src in sources:
        monkeypatch.setattr(P, "_IDLE", [analysed])        # the one parser idle: the one parse() takes
        want = P.parse(src)
        monkeypatch.setattr(P, "_IDLE", [from_table])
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
