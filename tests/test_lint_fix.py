"""matc lint --fix / --diff and matc.project.fixes: the fixes findings carry, applied
as the command line and the language server's code actions apply them."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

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
    return subprocess.run([sys.executable, "-m", "matc", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)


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
    for p in sorted((ROOT / "stdlib_materials").glob("*.mat")):
        text = p.read_text(encoding="utf-8")
        assert fix_source(text, str(p), lint_of(str(p)))[0] == text, p.name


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


def test_cli_fix_reports_what_is_left(tmp_path):
    f = tmp_path / "left.mat"
    f.write_text("material m {\n    output color(front: zzzzzz)\n}\n")
    r = run("lint", "--fix", str(f))
    assert r.returncode == 1 and "[E104]" in r.stdout
    assert f.read_text() == "material m {\n    output color(front: zzzzzz)\n}\n"
