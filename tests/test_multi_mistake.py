"""Every finding in one run: each file of tests/corpus/multi/ holds several
independent mistakes and lists, in ``# expect: CODE LINE:COL`` comments, every
diagnostic one ``matc lint`` run must report for it, and nothing else.

One lint run checks the whole corpus (as CI would run it); each file is
then compared on its own, so a failure names the file and what differs.
"""
from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

import pytest

import cli_support

ROOT = Path(__file__).resolve().parent.parent
CORPUS = Path(__file__).resolve().parent / "corpus" / "multi"
FILES = sorted(CORPUS.glob("*.mat"))
EXPECT = re.compile(r"#\s*expect:\s*([EWN]\d{3})\s+(\d+):(\d+)\s*$")


def expected(path: Path) -> Counter:
    return Counter((m[1], int(m[2]), int(m[3]))
                   for line in path.read_text(encoding="utf-8").splitlines()
                   if (m := EXPECT.search(line)))


@pytest.fixture(scope="module")
def reported() -> dict[str, Counter]:
    run = cli_support.matc("lint", "--format", "json", "--fail-on", "never", *FILES, text=True)
    assert run.returncode == 0, run.stderr
    got: dict[str, Counter] = {}
    for d in json.loads(run.stdout)["diagnostics"]:
        loc = d["location"]
        got.setdefault(Path(loc["file"]).name, Counter())[(d["code"], loc["line"], loc["column"])] += 1
    return got


def test_the_corpus_has_20_files_of_several_mistakes_each():
    assert len(FILES) >= 20
    for f in FILES:
        assert sum(expected(f).values()) >= 3, f.name


@pytest.mark.parametrize("path", FILES, ids=[f.name for f in FILES])
def test_one_run_reports_every_expected_diagnostic_and_nothing_else(path, reported):
    want, got = expected(path), reported.get(path.name, Counter())
    missing, extra = want - got, got - want
    assert not missing and not extra, f"{path.name}: missing {sorted(missing)}, unexpected {sorted(extra)}"
