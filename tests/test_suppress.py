"""Inline suppression (# matc: ignore[CODE]), W990 and --statistics
(man/matc-lint.1, SUPPRESSION)."""
from __future__ import annotations

from pathlib import Path

from cli_support import matc

from matc import api
from matc.project.suppress import find_suppressions

ROOT = Path(__file__).resolve().parent.parent


def lint(tmp_path, text: str, name: str = "a.mat", **kw):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return api.lint(str(p), isolated=True, **kw)


def found(res) -> list[tuple[str, int, int]]:
    return [(d.code, d.span.line, d.span.col) for d in res.diagnostics]


TYPO = '    uv = geometry("map_U", "map_v", "")'       # W402 at col 10
UNUSED = "    x = 1"                                    # W401 at col 5


def material(*lines: str) -> str:
    return "material m {\n" + "\n".join(lines) + "\n    output color(front: uv)\n}\n"


def test_find_suppressions_reads_only_comments():
    text = ('a = "# matc: ignore[W401]"  # matc: ignore[W402, W401]\n'
            'c = #d9d9cc # matc: ignore[W404]\n'
            'd = 1 #matc:ignore\n')
    sups = find_suppressions(text, "f.mat")
    assert [(s.line, [c for c, _ in s.codes]) for s in sups] == [(1, ["W402", "W401"]), (2, ["W404"]), (3, [])]
    (_, w402), (_, w401) = sups[0].codes
    assert (w402.line, w402.col, w402.end_col) == (1, 44, 48) and text[w402.col - 1:w402.end_col - 1] == "W402"
    assert text[w401.col - 1:w401.end_col - 1] == "W401"
    assert sups[2].span.col == 7


def test_a_suppression_hides_its_codes_on_its_line_only(tmp_path):
    res = lint(tmp_path, material(TYPO + "  # matc: ignore[W402]", UNUSED))
    assert found(res) == [("W401", 3, 5)]
    res = lint(tmp_path, material(TYPO, UNUSED + "  # matc: ignore[W402]"))
    assert [c for c, *_ in found(res)] == ["W402", "W401", "W990"]


def test_several_codes_in_one_suppression(tmp_path):
    text = 'material m {\n    x = 1 / 0  # matc: ignore[W401,W404]\n    output color(front: rgb(1, 0, 0))\n}\n'
    assert found(lint(tmp_path, text)) == []


def test_unused_unknown_error_and_bare_suppressions_are_w990(tmp_path):
    res = lint(tmp_path, material(TYPO + "  # matc: ignore[W402, W404, X12, E104]", UNUSED + "  # matc: ignore"))
    got = [(d.code, d.span.line, d.span.col, d.message) for d in res.diagnostics]
    assert [g[:3] for g in got] == [("W990", 2, 63), ("W990", 2, 69), ("W990", 2, 74), ("W401", 3, 5),
                                    ("W990", 3, 12)]
    assert "nothing on this line is W404" in got[0][3]
    assert "'X12' is not a diagnostic code" in got[1][3]
    assert "E104 is an error, which cannot be suppressed" in got[2][3]
    assert "must name the codes" in got[4][3]


def test_a_bare_suppression_hides_nothing(tmp_path):
    res = lint(tmp_path, material(TYPO + "  # matc: ignore", UNUSED))
    assert [c for c, *_ in found(res)] == ["W402", "W990", "W401"]


def test_errors_cannot_be_suppressed_and_files_with_errors_get_no_w990(tmp_path):
    text = "material m {\n    output color(front: nowhere)  # matc: ignore[E104, W401]\n}\n"
    assert [c for c, *_ in found(lint(tmp_path, text))] == ["E104"]


def test_w990_follows_the_configuration(tmp_path):
    res = lint(tmp_path, material(TYPO + "  # matc: ignore[W404]"), ignore=["W990"])
    assert [c for c, *_ in found(res)] == ["W402"]


def test_a_suppressed_code_that_the_configuration_also_ignores_is_used(tmp_path):
    res = lint(tmp_path, material(TYPO + "  # matc: ignore[W402]"), ignore=["W402"])
    assert found(res) == []


def test_suppression_in_standard_input(tmp_path):
    r = matc("lint", "--isolated", "-", input=material(TYPO + "  # matc: ignore[W402]", UNUSED), cwd=tmp_path,
             text=True)
    assert r.returncode == 0 and "[W401]" in r.stdout and "W402" not in r.stdout, r.stdout


def test_statistics_counts_each_code(tmp_path):
    for name in ("a.mat", "b.mat"):
        (tmp_path / name).write_text(material(TYPO, UNUSED), encoding="utf-8")
    (tmp_path / "c.mat").write_text(material(TYPO), encoding="utf-8")
    env = {"MATC_NO_CACHE": "1"}
    r = matc("lint", "--isolated", "--statistics", "a.mat", "b.mat", "c.mat", text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "3\tW402\tlayer-name-typo\n2\tW401\tunused-binding\n"
    assert r.stderr == "matc lint: 5 warnings in 3 files\n"
    r = matc("lint", "--statistics", "-f", "json", "a.mat", text=True, cwd=tmp_path, env=env)
    assert r.returncode == 2 and "--statistics" in r.stderr
