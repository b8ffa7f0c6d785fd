"""The front end beyond tests/fixtures/passes/lower.txt: parse trees, imports from
real directories, depth, and what a printout cannot compare."""


from matc.ir import fragments as ir
from matc.frontend.loader import load_source
from matc.frontend.parser import parse



def lower(src, path="t.mat"):
    r = load_source(src, path)
    return r.materials, r.diagnostics


def codes(diags):
    return [d.code for d in diags]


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


def test_unused_import_is_a_warning(tmp_path):
    (tmp_path / "h.mat").write_text("fn double(x) = x * 2\n")
    src = tmp_path / "a.mat"
    _, diags = lower('import "h.mat"\nmaterial m { output color(1) }\n', str(src))
    assert codes(diags) == ["W408"]


def test_deep_nesting_does_not_recurse_out():
    from matc.system.deep import run_deep
    src = "material m { output color(" + "(" * 10000 + "view()" + ")" * 10000 + " + " + \
          " + ".join(["1"] * 10000) + ") }"
    mats, diags = run_deep(lower, src)
    assert diags == [] and len(mats[0].fragments) > 20000


