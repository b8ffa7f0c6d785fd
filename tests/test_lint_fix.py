"""matc lint --fix / --diff and matc.project.fixes: the fixes findings carry, applied
as the command line and the language server's code actions apply them."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

import cli_support
import matc
from matc.project.fixes import Edit, apply_edits, fix_source, fixes_for

ROOT = Path(__file__).resolve().parent.parent
BROKEN = """material m {
    uv = geometry("map_u", "map_v", "")
    unused = rgb(1, 0, 0)  # goes, with its line
    n = noise(perlni, uv)
    l = light(direct_and_ambeint, falof: 0.1)
    output colr(front: n * l * tnt)
    tint = 1
}
"""
FIXED = """material m {
    uv = geometry("map_u", "map_v", "")
    n = noise(perlin, uv)
    l = light(direct_and_ambient, falloff: 0.1)
    output color(front: n * l * tint)
    tint = 1
}
"""


def run(*args, cwd=None):
    return cli_support.matc(*args, cwd=cwd, text=True)


def lint_of(path: str):
    return lambda text: matc.lint(matc.Source(text, path)).diagnostics


def test_fix_source_applies_every_fix_round_after_round():
    new, made = fix_source(BROKEN, "m.mat", lint_of("m.mat"))
    assert new == FIXED
    assert {f.diagnostic.code for f in made} == {"E111", "E107", "W405", "E104", "W401"}
    assert matc.lint(matc.Source(new, "m.mat")).diagnostics == []


def test_removing_an_unused_binding_compiles_to_the_same_bytes():
    text = "material m {\n    a = rgb(1, 0, 0)\n    b = a * 2\n    output color(front: view())\n}\n"
    new, made = fix_source(text, "u.mat", lint_of("u.mat"))
    assert new == "material m {\n    output color(front: view())\n}\n"
    assert [f.title for f in made] == ["Remove unused binding 'b'", "Remove unused binding 'a'"]
    assert matc.compile(matc.Source(text, "u.mat")).output == matc.compile(matc.Source(new, "u.mat")).output


def test_a_binding_sharing_its_line_goes_alone():
    text = "material m { a = 1 output color(front: view()) }\n"
    new, _ = fix_source(text, "s.mat", lint_of("s.mat"))
    assert new == "material m { output color(front: view()) }\n"


def test_a_suggestion_without_a_single_word_to_replace_is_no_fix():
    # W402's map_w is as close to map_u as to map_v: lint suggests nothing, so nothing is fixed
    text = 'material m { output color(front: geometry("map_w", "", "")) }\n'
    assert fixes_for(lint_of("w.mat")(text), text, "w.mat") == []


def test_overlapping_edits_keep_the_first():
    assert apply_edits("abcdef", [Edit(1, 3, "X"), Edit(2, 4, "Y"), Edit(5, 6, "Z")]) == "aXdeZ"


def test_the_stdlib_needs_no_fix():
    for p in sorted((ROOT / "matc" / "data" / "stdlib_materials").glob("*.mat")):
        text = p.read_text(encoding="utf-8")
        assert fix_source(text, str(p), lint_of(str(p)))[0] == text, p.name


@pytest.mark.slow
def test_cli_diff_changes_nothing_and_fix_rewrites(tmp_path):
    f = tmp_path / "m.mat"
    f.write_text(BROKEN)
    r = run("lint", "--diff", str(f))
    assert r.returncode == 1 and "-    n = noise(perlni, uv)" in r.stdout and "+    n = noise(perlin, uv)" in r.stdout
    assert f.read_text() == BROKEN
    r = run("lint", "--fix", str(f))
    assert r.returncode == 0, r.stderr
    assert f.read_text() == FIXED
    assert "fixed 6 findings" in r.stderr and "no findings" in r.stderr
    r = run("lint", "--diff", str(f))
    assert (r.returncode, r.stdout) == (0, "")


@pytest.mark.parametrize("extra, shown", [
    ('    a = animation("\x00")\n', False),         # fuzz fix #8059 (seed 1): a raw NUL reached stdout
    ('    a = animation("\x1b[2J")\n', False),
    ("", True),
])
def test_a_diff_holding_a_control_character_is_named_not_printed(tmp_path, extra, shown):
    f = tmp_path / "m.mat"
    f.write_bytes(('material m {\n    uv = geometry("map_vv", "map_v", "")\n' + extra
                   + "    output color(front: uv)\n}\n").encode())
    r = cli_support.matc("lint", "--diff", f)         # bytes: what reaches the terminal
    assert r.returncode == 1
    assert not re.search(rb"[\x00-\x08\x0b-\x1f\x7f]", r.stdout), r.stdout
    assert (b'+    uv = geometry("map_v", "map_v", "")' in r.stdout) == shown
    assert (b"diff not shown: it holds the control character U+00" in r.stdout) == (not shown)


def test_a_crlf_file_diffs_with_its_line_ends(tmp_path):
    f = tmp_path / "m.mat"
    f.write_bytes(b'material m {\r\n    uv = geometry("map_vv", "map_v", "")\r\n    output color(front: uv)\r\n}\r\n')
    r = cli_support.matc("lint", "--diff", f)         # bytes: what reaches the terminal
    assert r.returncode == 1 and b'+    uv = geometry("map_v", "map_v", "")\r\n' in r.stdout


def test_cli_fix_reports_what_is_left(tmp_path):
    f = tmp_path / "left.mat"
    f.write_text("material m {\n    output color(front: zzzzzz)\n}\n")
    r = run("lint", "--fix", str(f))
    assert r.returncode == 1 and "[E104]" in r.stdout
    assert f.read_text() == "material m {\n    output color(front: zzzzzz)\n}\n"


def test_a_fix_replaces_exactly_the_word_it_is_about():
    # the message quotes the fragment ('uv') and the layer ('map_vv'): only the layer is replaced
    text = 'material m {\n    uv = geometry("uv", "map_vv", "")\n    output color(front: uv)\n}\n'
    new, made = fix_source(text, "g.mat", lint_of("g.mat"))
    assert new == 'material m {\n    uv = geometry("uv", "map_v", "")\n    output color(front: uv)\n}\n'
    assert [f.title for f in made] == ["Replace 'map_vv' with 'map_v'"]


def test_every_suggestion_carries_the_span_of_its_word():
    diags = lint_of("m.mat")(BROKEN)
    lines = BROKEN.split("\n")
    got = set()
    for d in diags:
        if d.replacement is not None:
            r = d.replacement.span
            assert r.line == r.end_line
            got.add((d.code, lines[r.line - 1][r.col - 1:r.end_col - 1], d.replacement.text))
    assert got == {("E111", "perlni", "perlin"), ("E111", "direct_and_ambeint", "direct_and_ambient"),
                   ("E107", "falof", "falloff"), ("W405", "colr", "color"), ("E104", "tnt", "tint")}


def test_fix_refuses_to_overwrite_an_edit_saved_while_it_ran(tmp_path, monkeypatch):
    import matc.commands.lint_fix as lint_fix
    f = tmp_path / "big.mat"
    f.write_text(BROKEN)
    real = lint_fix.fix_source

    def saved_meanwhile(text, path, lint):
        with open(f, "a", encoding="utf-8") as out:      # an editor saves between the read and the write
            out.write("# added while fixing\n")
        return real(text, path, lint)

    monkeypatch.setattr(lint_fix, "fix_source", saved_meanwhile)
    changed, trouble = lint_fix.fix_files([str(f)], show_diff=False)
    assert f.read_text() == BROKEN + "# added while fixing\n"
    assert [d.code for d in trouble] == ["E900"] and "changed while matc was working on it" in trouble[0].message
    assert matc.exit_status(trouble) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.mat"]        # no temporary file left


UNUSED = "material m {\n    x = 1\n    output color(front: view())\n}\n"
DROPPED = "material m {\n    output color(front: view())\n}\n"


@pytest.mark.slow
def test_fix_and_diff_take_the_command_line(tmp_path):
    f = tmp_path / "f.mat"
    f.write_text(UNUSED)
    r = run("lint", "--diff", "--ignore", "W401", str(f))
    assert (r.returncode, r.stdout) == (0, ""), r.stdout + r.stderr
    r = run("lint", "--fix", "--select", "W402", str(f))
    assert r.returncode == 0 and f.read_text() == UNUSED
    (tmp_path / "other.toml").write_text('ignore = ["W401"]\n')
    r = run("lint", "--fix", "--config", str(tmp_path / "other.toml"), str(f))
    assert r.returncode == 0 and f.read_text() == UNUSED


@pytest.mark.slow
def test_fix_and_diff_take_the_files_configuration_from_any_directory(tmp_path):
    cf = tmp_path / "cf"
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "lib.mat").write_text("fn grey() = rgb(0.5, 0.5, 0.5)\n")
    cf.mkdir()
    (cf / "matc.toml").write_text('ignore = ["W401"]\nimport-path = ["../shared"]\n')
    f = cf / "f.mat"
    # Without lib.mat found through import-path, 'grey' is an error and no unused binding would go.
    f.write_text('import "lib.mat"\n\nmaterial m {\n    x = 1\n    y = 2\n    output color(front: grey() * y)\n}\n')
    outs = {run("lint", "--diff", str(f), cwd=cwd).stdout for cwd in (cf, tmp_path, ROOT)}
    assert outs == {""}
    (cf / "matc.toml").write_text('import-path = ["../shared"]\n')
    outs = {(r.returncode, r.stdout) for r in (run("lint", "--diff", str(f), cwd=cwd) for cwd in (cf, tmp_path, ROOT))}
    assert len(outs) == 1 and "-    x = 1" in next(iter(outs))[1]


def test_fix_and_diff_walk_directories_and_take_any_case_of_mat(tmp_path):
    (tmp_path / "sub").mkdir()
    for name in ("a.mat", "sub/B.MAT"):
        (tmp_path / name).write_text(UNUSED)
    (tmp_path / "data.json").write_text("{}\n")
    r = run("lint", "--diff", str(tmp_path))
    assert r.returncode == 1 and "B.MAT (fixed)" in r.stdout and "a.mat (fixed)" in r.stdout
    r = run("lint", "--fix", str(tmp_path))
    assert [(tmp_path / n).read_text() for n in ("a.mat", "sub/B.MAT")] == [DROPPED, DROPPED], r.stderr
    assert (tmp_path / "data.json").read_text() == "{}\n"


@pytest.mark.slow
def test_fixing_files_that_import_each_other_is_done_in_one_run(tmp_path):
    # a's unused binding waits while a's lint sees b's misspelt noise type (an error); fixed as
    # one set, a is linted with b as fixed, so a second run has nothing left to do.
    a, b = tmp_path / "a.mat", tmp_path / "b.mat"
    a.write_text('import "b.mat"\n\nfn shade(c) = c * 2\n\nmaterial a {\n    unused = rgb(1, 0, 0)\n'
                 '    output color(front: tint(view()))\n}\n')
    b.write_text('import "a.mat"\n\nfn tint(c) = c * noise(perlni, c)\n\nmaterial b {\n    k = 1\n'
                 '    output color(front: tint(shade(view())))\n}\n')
    diff = run("lint", "--diff", str(a), str(b))
    assert diff.returncode == 1 and "-    unused = rgb(1, 0, 0)" in diff.stdout
    run("lint", "--fix", str(a), str(b))
    assert "unused" not in a.read_text() and "perlin," in b.read_text() and "k = 1" not in b.read_text()
    again = run("lint", "--diff", str(a), str(b))
    assert (again.returncode, again.stdout) == (0, ""), again.stdout
