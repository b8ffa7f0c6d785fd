"""SARIF that GitHub code scanning accepts, and GitHub workflow commands.

The SARIF is validated against the official 2.1.0 schema (vendored in
tests/data, see its NOTICE) and by Microsoft's SARIF validator with its GitHub
rules (the npm package @microsoft/sarif-multitool, which .ci/run installs
into .ci/node_modules)."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote, urljoin, urlsplit

import pytest

from cli_support import matc
from matc.diagnostics import CODES, Diagnostic
from matc.ir.fragments import Span
from matc.report import format_github

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = json.loads((ROOT / "tests" / "data" / "sarif-schema-2.1.0.json").read_text())
NODE_PREFIX = ROOT / ".ci"

# Two findings and a warning: an undefined name, a layer typo, a division by zero.
FINDINGS = ('material m {\n'
            '    uv = geometry("map_U", "map_v", "")\n'
            '    output color(front: nowhere * uv / 0)\n'
            '}\n')
# RFC 3986: a URI reference holds only these characters, and % starts an escape.
URI_CHARS = re.compile(r"^(?:[A-Za-z0-9\-._~!$&'()*+,;=:@/?#]|%[0-9A-F]{2})*$")


@pytest.fixture
def project(tmp_path):
    """A checkout with a file whose name needs escaping, one in a folder, and
    one outside the checkout."""
    work = tmp_path / "checkout"
    (work / "sub dir").mkdir(parents=True)
    (work / "my file#1.mat").write_text(FINDINGS)
    (work / "sub dir" / "b.mat").write_text(FINDINGS)
    (tmp_path / "outside.mat").write_text(FINDINGS)
    return work


def _sarif(project, *files, input: bytes | None = None):
    r = matc("lint", "--format", "sarif", *files, cwd=project, input=input)
    return r, json.loads(r.stdout)


def _locations(doc):
    run = doc["runs"][0]
    for res in run["results"]:
        for loc in res["locations"] + res.get("relatedLocations", []):
            yield loc["physicalLocation"]["artifactLocation"]


def _resolve(doc, artifact) -> str:
    """The absolute URI a location names, as a SARIF consumer resolves it."""
    if "uriBaseId" not in artifact:
        return artifact["uri"]
    return urljoin(doc["runs"][0]["originalUriBaseIds"][artifact["uriBaseId"]]["uri"], artifact["uri"])


def _validate_schema(doc):
    import jsonschema
    jsonschema.Draft4Validator.check_schema(SCHEMA)
    jsonschema.validate(doc, SCHEMA, cls=jsonschema.Draft4Validator)


def test_sarif_follows_the_official_schema(project):
    r, doc = _sarif(project, "my file#1.mat", "sub dir/b.mat", "../outside.mat", "missing.mat", "sub dir", "-",
                    input=FINDINGS.encode())
    assert r.returncode == 2                     # an unreadable input is trouble
    _validate_schema(doc)
    assert doc["$schema"] == SCHEMA["id"]


def test_every_rule_has_what_github_requires():
    import matc.report
    every_code = [Diagnostic(code, "m", Span("a.mat", 1, 1, 1, 2)) for code in reversed(sorted(CODES))]
    doc = json.loads(matc.report.format_sarif(every_code))
    driver = doc["runs"][0]["tool"]["driver"]
    assert urlsplit(driver["informationUri"]).scheme and "example" not in driver["informationUri"]
    rules = driver["rules"]
    assert [rule["id"] for rule in rules] == sorted(CODES)
    for rule in rules:
        code = CODES[rule["id"]]
        assert rule["name"] == code.name
        assert rule["shortDescription"]["text"].lower() == code.name.replace("-", " ")
        assert rule["fullDescription"]["text"] == code.summary
        assert code.summary in rule["help"]["text"] and "exit" in rule["help"]["text"]
        assert code.code in rule["help"]["text"] and code.name in rule["help"]["text"]
        assert f"**{code.code} {code.name}**" in rule["help"]["markdown"]
        assert "matc-language(7)" in rule["help"]["text"]
        assert rule["helpUri"] == "man:matc-language(7)"
        assert rule["defaultConfiguration"]["level"] == str(code.severity)


def test_uris_are_percent_encoded_and_relative_to_srcroot(project):
    r, doc = _sarif(project, "my file#1.mat", "./sub dir/../sub dir/b.mat", project / "sub dir" / "b.mat",
                    "../outside.mat")
    assert r.returncode == 1
    bases = doc["runs"][0]["originalUriBaseIds"]
    assert bases["%SRCROOT%"]["uri"] == project.resolve().as_uri() + "/"
    artifacts = list(_locations(doc))
    uris = {a["uri"] for a in artifacts}
    assert uris == {"my%20file%231.mat", "sub%20dir/b.mat", (project.parent / "outside.mat").resolve().as_uri()}
    for a in artifacts:
        assert URI_CHARS.match(a["uri"]), a
        absolute = _resolve(doc, a)
        assert a.get("uriBaseId") == ("%SRCROOT%" if "outside" not in a["uri"] else None)
        assert Path(unquote(urlsplit(absolute).path)).read_text() == FINDINGS
    # The same file however it was spelled: one URI.
    assert sum(1 for a in artifacts if a["uri"] == "sub%20dir/b.mat") == 2 * sum(
        1 for a in artifacts if a["uri"] == "my%20file%231.mat")


@pytest.mark.skipif(sys.platform == "win32" or sys.platform == "darwin",
                    reason="needs a file system that takes names that are not UTF-8")
def test_a_name_that_is_not_utf8_is_encoded_as_its_bytes(project):
    name = b"caf\xe9.mat"
    (project / os.fsdecode(name)).write_text(FINDINGS)
    r = matc("lint", "--format", "sarif", name, cwd=project)
    doc = json.loads(r.stdout)
    assert {a["uri"] for a in _locations(doc)} == {"caf%E9.mat"}
    _validate_schema(doc)


def test_stdin_is_a_valid_uri_under_its_own_base(project):
    r, doc = _sarif(project, "-", input=FINDINGS.encode())
    assert r.returncode == 1
    artifacts = list(_locations(doc))
    assert artifacts and all(a == {"uri": "stdin", "uriBaseId": "STDIN"} for a in artifacts)
    assert "<" not in json.dumps(doc["runs"][0]["results"])
    assert "standard input" in doc["runs"][0]["originalUriBaseIds"]["STDIN"]["description"]["text"].lower()


def test_read_failures_are_tool_execution_notifications(project):
    r, doc = _sarif(project, "missing.mat", "sub dir/gone.mat", "my file#1.mat")   # a directory would be walked
    assert r.returncode == 2
    run = doc["runs"][0]
    assert {res["ruleId"] for res in run["results"]} <= set(CODES) - {"E112"}
    assert all(res["locations"] for res in run["results"])
    invocation, = run["invocations"]
    assert invocation["executionSuccessful"] is False
    notes = invocation["toolExecutionNotifications"]
    assert [n["associatedRule"]["id"] for n in notes] == ["E112", "E112"]
    assert all(n["level"] == "error" for n in notes)
    assert "missing.mat" in notes[0]["message"]["text"] and "sub dir" in notes[1]["message"]["text"]
    for n in notes:
        assert run["tool"]["driver"]["rules"][n["associatedRule"]["index"]]["id"] == "E112"
    for res in run["results"]:
        assert run["tool"]["driver"]["rules"][res["ruleIndex"]]["id"] == res["ruleId"]
    # A clean run says its execution succeeded.
    (project / "ok.mat").write_text("material ok { output color(front: rgb(1, 0, 0)) }\n")
    clean = _sarif(project, "ok.mat")[1]["runs"][0]
    assert clean["invocations"] == [{"executionSuccessful": True}] and clean["results"] == []
    assert clean["tool"]["driver"]["rules"] == []         # a report grows with its findings


def _multitool() -> str:
    """The validator's binary (bin.js runs it through a shell, which would
    split file names), as .ci/run installs it."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: Microsoft's SARIF validator (npm @microsoft/sarif-multitool) "
                    "needs it; .ci/run installs both")
    r = subprocess.run([node, "-p", "require('@microsoft/sarif-multitool')"], capture_output=True, text=True,
                       cwd=NODE_PREFIX, timeout=60)
    assert r.returncode == 0, ("@microsoft/sarif-multitool is not installed in .ci/node_modules: run .ci/run's "
                               "npm install step:\n" + r.stderr)
    return r.stdout.strip()


@pytest.mark.node
@pytest.mark.slow
def test_microsofts_validator_with_github_rules_finds_no_error(project, tmp_path):
    """The GitHub rules (GHxxxx) and the SARIF rules (SARIFxxxx, the schema's
    and the spec's): "Gh;Sarif", because version 5.7.0's option parser
    refuses a --rule-kind of one value.  Its exit status is 0 whatever it
    finds, so its own log is read."""
    tool = _multitool()
    r, doc = _sarif(project, "my file#1.mat", "sub dir/b.mat", "../outside.mat", "missing.mat", "-",
                    input=FINDINGS.encode())
    assert doc["runs"][0]["results"] and doc["runs"][0]["invocations"][0]["toolExecutionNotifications"]
    log = tmp_path / "matc.sarif"
    log.write_bytes(r.stdout)
    out = tmp_path / "validation.sarif"
    v = subprocess.run([tool, "validate", "--rule-kind", "Gh;Sarif", "--log", "ForceOverwrite", "-o", out, log],
                       capture_output=True, text=True, timeout=300)
    assert v.returncode == 0, v.stdout + v.stderr
    findings = [res for run in json.loads(out.read_text())["runs"] for res in run.get("results", [])]
    errors = [f"{f['ruleId']}: {f['message'].get('text', f['message'])}" for f in findings
              if f.get("level", "warning") == "error"]
    assert errors == [], "\n".join(errors)


@pytest.mark.node
@pytest.mark.slow
def test_the_validator_is_strict_enough_to_fail_the_old_report(tmp_path):
    """What the validator said of matc's earlier SARIF (no fullDescription or
    help, a file name as a raw URI) it still says: the check above can fail."""
    tool = _multitool()
    bad = {"$schema": SCHEMA["id"], "version": "2.1.0", "runs": [{
        "tool": {"driver": {"name": "matc", "rules": [{"id": "E104", "shortDescription": {"text": "x"}}]}},
        "results": [{"ruleId": "E104", "ruleIndex": 0, "level": "error", "message": {"text": "m"},
                     "locations": [{"physicalLocation": {"artifactLocation": {"uri": "my file#1.mat"},
                                                         "region": {"startLine": 1}}}]}]}]}
    log = tmp_path / "bad.sarif"
    log.write_text(json.dumps(bad))
    out = tmp_path / "validation.sarif"
    subprocess.run([tool, "validate", "--rule-kind", "Gh;Sarif", "--log", "ForceOverwrite", "-o", out, log],
                   capture_output=True, timeout=300)
    ids = {res["ruleId"] for run in json.loads(out.read_text())["runs"] for res in run.get("results", [])
           if res.get("level", "warning") == "error"}
    assert {"GH2012", "SARIF1002"} <= ids, ids


# --------------------------------------------------------------------------- --format github

def test_github_commands_escape_per_the_workflow_rules():
    span = Span("dir/a,b:c%d.mat", 3, 5, 3, 9)
    out = format_github([Diagnostic("E104", "50% of 'x': a, b", span)])
    assert out == ("::error file=dir/a%2Cb%3Ac%25d.mat,line=3,col=5,endLine=3,endColumn=9,"
                   "title=E104 undefined-name::50%25 of 'x': a, b\n")


def test_github_commands_for_a_real_file(project):
    r = matc("lint", "--format", "github", "my file#1.mat", "missing.mat", cwd=project)
    assert r.returncode == 2
    lines = r.stdout.decode().splitlines()
    assert any(line.startswith("::error file=my file#1.mat,line=3,col=") and "[" not in line for line in lines)
    assert any(line.startswith("::error title=E112 read-error::cannot read missing.mat") for line in lines)
    assert all(re.match(r"^::(error|warning|notice) [^\n]*::\S", line) for line in lines), lines


def test_github_names_files_from_the_checkout_root(project):
    """However a path was spelled, an annotation names the file as GitHub
    matches it: relative to the working directory (the checkout), normalised;
    standard input annotates no file."""
    r = matc("lint", "--format", "github", "./sub dir/../my file#1.mat", project / "sub dir" / "b.mat", "-",
             cwd=project, input=FINDINGS.encode())
    files = [re.match(r"^::\w+ (?:file=([^,]*),)?", line).group(1) for line in r.stdout.decode().splitlines()]
    assert set(files) == {"my file#1.mat", "sub dir/b.mat", None}, files
    assert all(not line.startswith(("::error line", "::warning line")) for line in r.stdout.decode().splitlines())


@pytest.mark.skipif(sys.platform == "win32", reason="a working directory in use cannot be removed there")
def test_a_removed_working_directory_still_makes_a_report(tmp_path, monkeypatch):
    import matc.report
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    diags = [Diagnostic("E104", "m", Span("a b.mat", 1, 1, 1, 2)), Diagnostic("E104", "m", Span("/x.mat", 1, 1, 1, 2))]
    doc = json.loads(matc.report.format_sarif(diags))
    run = doc["runs"][0]
    assert "uri" not in run["originalUriBaseIds"]["%SRCROOT%"]
    assert [a["uri"] for a in _locations(doc)] == ["a%20b.mat", "file:///x.mat"]
    _validate_schema(doc)
    assert "file=a b.mat," in matc.report.format_github(diags)
