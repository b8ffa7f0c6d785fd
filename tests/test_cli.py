"""End to end through the ``matc`` command: what a person or a CI job sees.

Runs are in-process (tests/cli_support.py: ``matc.cli.main(argv)`` with the
standard streams in memory), so they see the exit status, standard output and
standard error a user would, and catch anything that escapes as a traceback.
The few that need a real process (the console script, ``python -m matc``'s
exit statuses, hash seeds, start-up imports and time) run one."""
from __future__ import annotations

import json
import os
import random
import re
import sys
import time
from pathlib import Path

import pytest

import cli_support
import robust_support as rs
from cli_support import matc
from matc.diagnostics import CODES

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
GRAY = STDLIB / "plain_gray.mat"
MARBLE = STDLIB / "marble.mat"

GRAY_BYTES = (bytes.fromhex("44 00000000 0001 00" + "000000003fe00000" * 3)
              + bytes.fromhex("44 00000000 0002 0f 636f6c6f7200 0001 ffff"))

WARNINGS_ONLY = """\
# legal but suspicious: one finding per line 3-6
material warned {
    unused = rgb(1, 0, 0)
    g      = geometry("map_uu", "map_v", "")
    output color(front: g / rgb(0, 1, 1))
    output glow(front: g)
}
"""

WITH_ERROR = """\
material fine {
    output color(front: 0.5)
}

material broken {
    output color(front: undefined_thing + 1)
}
"""


def err(r) -> str:
    return r.stderr.decode("utf-8", errors="replace")


@pytest.fixture
def warned(tmp_path) -> Path:
    p = tmp_path / "warned.mat"
    p.write_text(WARNINGS_ONLY, encoding="utf-8")
    return p


@pytest.fixture
def broken(tmp_path) -> Path:
    p = tmp_path / "broken.mat"
    p.write_text(WITH_ERROR, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- compile

def test_compile_bytes_to_stdout():
    r = matc("compile", GRAY)
    assert r.returncode == 0, err(r)
    assert r.stdout == GRAY_BYTES
    assert r.stderr == b""


def test_compile_node_id_and_create_node():
    r = matc("compile", "--node-id", 5, "--create-node", GRAY)
    assert r.returncode == 0, err(r)
    # node_create(5, material, owner 0) first, then the same fragments for node 5.
    assert r.stdout.startswith(bytes.fromhex("0a 00000005 02 00"))
    assert r.stdout[7:12] == bytes.fromhex("44 00000005")


def test_compile_json_to_stdout():
    r = matc("compile", "-t", "json", GRAY)
    assert r.returncode == 0, err(r)
    doc = json.loads(r.stdout)
    assert "plain_gray" in json.dumps(doc)


@pytest.mark.parametrize("target", ["bytes", "json"])
def test_compile_to_output_file_matches_stdout(tmp_path, target):
    out = tmp_path / f"marble.{target}"
    r = matc("compile", "-t", target, "-o", out, MARBLE)
    assert r.returncode == 0, err(r)
    assert r.stdout == b""
    assert out.read_bytes() == matc("compile", "-t", target, MARBLE).stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name], "no temporary files left behind"


def test_dash_o_dash_is_stdout():
    r = matc("compile", "-o", "-", GRAY)
    assert r.returncode == 0 and r.stdout == GRAY_BYTES


def test_stdin_input_compiles_like_the_file():
    r = matc("compile", "-", input=GRAY.read_bytes())
    assert r.returncode == 0, err(r)
    assert r.stdout == GRAY_BYTES


def test_stdin_diagnostics_name_stdin():
    r = matc("lint", "-", input=b"material m {\n    output color(front: nope)\n}\n")
    assert r.returncode == 1
    assert re.search(r"^<stdin>:2:25: error: .* \[E104\]$", r.stdout.decode(), re.M), r.stdout


def test_stdin_can_import_from_the_stdlib():
    src = b'import "common.mat"\nmaterial m { output color(front: saturate(uv())) }\n'
    r = matc("compile", "-t", "json", "-", input=src)
    assert r.returncode == 0, err(r)
    assert b"map_u" in r.stdout


def test_optimisation_level_changes_the_graph_not_the_meaning(tmp_path):
    src = tmp_path / "fold.mat"
    src.write_text("material m { output color(front: (0.25 + 0.25) * light() * 1) }\n", encoding="utf-8")
    o0, o1 = matc("compile", "-O0", src), matc("compile", "-O", "1", src)
    assert o0.returncode == o1.returncode == 0
    assert o0.stdout.count(b"\x44\x00\x00\x00\x00") > o1.stdout.count(b"\x44\x00\x00\x00\x00")


def test_emit_ir_shows_every_pass():
    r = matc("compile", "--emit", "ir", GRAY)
    assert r.returncode == 0, err(r)
    text = r.stdout.decode()
    for name in ("input", "prune", "fold", "merge"):
        assert f";; plain_gray after {name}\n" in text
    # checks do not change the graph, so it is not printed again after them
    assert "after validate" not in text and "after detect-cycles" not in text


def test_material_selection():
    r = matc("compile", "-t", "json", "-m", "marble", MARBLE)
    assert r.returncode == 0
    r = matc("compile", "-m", "nothing_like_it", MARBLE)
    assert r.returncode == 2
    assert "E901" in err(r) and "marble" in err(r)


# --------------------------------------------------------------------------- exit codes

def test_exit_0_1_2(broken):
    assert matc("compile", GRAY).returncode == 0
    r = matc("compile", broken)
    assert r.returncode == 1
    assert r.stdout == b""
    assert re.search(r"broken\.mat:6:25: error: 'undefined_thing' is not defined .*\[E104\]", err(r))
    assert "nothing written" in err(r)
    for usage in (["compile"], ["compile", "--bogus", GRAY], ["compile", "-t", "pdf", GRAY],
                  ["compile", "-O", "7", GRAY], ["compile", "--node-id", "-1", GRAY],
                  ["lint", "--fail-on", "sometimes", GRAY], ["no-such-command"]):
        r = matc(*usage)
        assert r.returncode == 2, (usage, err(r))
        assert r.stdout == b""
        assert "Error" in err(r) or "error" in err(r)


@pytest.mark.slow
def test_the_program_exits_0_1_2(broken):
    """The statuses as a shell sees them, from a real process."""
    assert [cli_support.process(*args).returncode for args in (["compile", GRAY], ["compile", broken], ["compile"])] \
        == [0, 1, 2]


def test_the_console_script_runs():
    import shutil
    script = shutil.which("matc")
    if script is None:
        pytest.skip("the matc console script is not installed here")
    r = cli_support.process("compile", GRAY, program=(script,), env={"PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and r.stdout == GRAY_BYTES


def test_help_and_version_exit_0():
    for args in (["--help"], ["-h"], ["--version"], ["compile", "--help"], ["lint", "--help"]):
        r = matc(*args)
        assert r.returncode == 0, args
        assert r.stdout


def test_failed_compile_leaves_the_earlier_output_untouched(tmp_path, broken):
    out = tmp_path / "out.bin"
    assert matc("compile", "-o", out, GRAY).returncode == 0
    before = out.read_bytes()
    stamp = out.stat().st_mtime_ns
    r = matc("compile", "-o", out, broken)
    assert r.returncode == 1
    assert out.read_bytes() == before == GRAY_BYTES
    assert out.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out.bin", broken.name])


def test_a_failed_write_leaves_no_output(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    for out in (tmp_path / "no" / "such" / "dir" / "x.bin", blocker / "x.bin"):
        r = matc("compile", "-o", out, GRAY)
        assert r.returncode == 2, err(r)
        assert str(out) in err(r)
        assert len(err(r).strip().splitlines()) == 1, err(r)
        assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_unwritable_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        r = matc("compile", "-o", ro / "x.bin", GRAY)
        assert r.returncode == 2 and "x.bin" in err(r)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize("cmd", ["compile", "lint"])
def test_missing_file_and_directory_inputs(tmp_path, cmd):
    # lint walks a directory (tests/test_lint_walk.py); compile reads files only
    for path in (tmp_path / "missing.mat", tmp_path) if cmd == "compile" else (tmp_path / "missing.mat",):
        r = matc(cmd, path)
        assert r.returncode == 2, err(r)
        assert re.search(rf"cannot read {re.escape(str(path))}: .*\[E112\]", err(r) + r.stdout.decode())


# --------------------------------------------------------------------------- garbage in

def _garbage() -> list[tuple[str, bytes]]:
    rnd = random.Random(1234)
    noise = bytes(rnd.randrange(256) for _ in range(4000))
    return [
        ("random.mat", noise),
        ("random", noise),
        ("random.json", noise),
        ("random.bin", noise),
        ("random.vml", noise),
        ("empty.mat", b""),
        ("nul.mat", b"material m {\x00 output color(front: 1) }"),
        ("brackets.mat", b"}{)(][,,::==" * 50),
        ("keywords.mat", b"material material output output fn fn import import"),
        ("unicode.mat", "material ζ { output color(front: «1») }".encode("utf-8")),
        ("latin1.mat", "material m { output color(front: 1) } # caf\xe9".encode("latin-1")),
        ("unterminated.mat", b'import "common.mat\nmaterial m { output color(front: ramp(1) {'),
        ("json_garbage.json", b'{"format": "matc-graph", "materials": [{"fragments": {"1": [1, 2, 3]}}]}'),
        ("json_list.json", b"[1, 2, 3]"),
        ("bytes_truncated.bin", GRAY_BYTES[:-3]),
        ("bytes_bad_type.bin", bytes.fromhex("44 00000000 0001 63 00")),
        ("vml_bad.vml", b"<vml><node type='material' id='n1'><fragment"),
        ("long_line.mat", b"material m { output color(front: " + b"1 + " * 2000 + b") }"),
        ("huge_number.mat", b"material m { output color(front: 1" + b"0" * 400 + b") }"),
        ("name_too_long.mat", b'material m { output color(front: geometry("a_very_long_layer_name")) }'),
        ("cycle.mat", b"material m { a = b + 1\n b = a * 2\n output color(front: a) }"),
    ]


GARBAGE = _garbage()


@pytest.mark.parametrize("name, data", GARBAGE, ids=[g[0] for g in GARBAGE])
@pytest.mark.parametrize("cmd", ["compile", "lint"])
def test_garbage_gets_a_reason_not_a_traceback(tmp_path, cmd, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    r = matc(cmd, path)
    assert r.returncode in (0, 1, 2)
    report = err(r) + (r.stdout.decode("utf-8", errors="replace") if cmd == "lint" else "")
    assert "internal error" not in report
    if r.returncode != 0:
        assert re.search(r"(error: .*\[E\d{3}\]|^Error: )", report, re.M), report
        # Every error line carries a location or names the file.
        for line in report.splitlines():
            if ": error: " in line:
                assert line.startswith(str(path)) or line.startswith("matc: "), line


# --------------------------------------------------------------------------- determinism

@pytest.mark.slow
def test_output_is_identical_across_hash_seeds(warned):
    # One process a seed (the seed is fixed when the interpreter starts), four runs in it.
    files = [str(p) for p in sorted(STDLIB.glob("*.mat"))]
    runs = [["compile", *files], ["compile", "-t", "json", *files], ["lint", "-f", "sarif", str(warned)],
            ["compile", "--emit", "ir", str(MARBLE)]]
    script = ("import hashlib, json, sys; from cli_support import matc; "
              "print(json.dumps([[len(r.stdout), hashlib.sha256(r.stdout).hexdigest()] "
              "for r in (matc(*a) for a in json.loads(sys.argv[1]))]))")
    digests = []
    for seed in ("0", "1", "4242"):
        r = cli_support.process(json.dumps(runs), program=(sys.executable, "-c", script),
                                env={"PYTHONHASHSEED": seed, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])})
        assert r.returncode == 0, r.stderr.decode(errors="replace")
        digests.append(json.loads(r.stdout))
    assert all(size for size, _ in digests[0])
    assert digests[0] == digests[1] == digests[2]


# --------------------------------------------------------------------------- lint formats

TEXT_LINE = re.compile(r"^(?P<file>[^:\n]+):(?P<line>\d+):(?P<col>\d+): (?P<sev>error|warning|note): "
                       r"(?P<msg>.+?)(?: \[(?P<code>[EWN]\d{3})\])?$")


def test_lint_text_format(warned):
    r = matc("lint", warned)
    assert r.returncode == 0        # warnings only, default --fail-on error
    lines = r.stdout.decode().splitlines()
    heads = [(i, TEXT_LINE.match(l)) for i, l in enumerate(lines) if TEXT_LINE.match(l)]
    codes = [m["code"] for _, m in heads if m["code"]]
    assert codes == ["W401", "W402", "W404", "W405"]
    source = WARNINGS_ONLY.splitlines()
    for i, m in heads:
        assert m["file"] == str(warned)
        # The source line, then a caret under the column.
        assert lines[i + 1] == "    " + source[int(m["line"]) - 1]
        caret = lines[i + 2]
        assert caret.startswith("    ") and caret[4:].index("^") == int(m["col"]) - 1
    assert [int(m["line"]) for _, m in heads if m["code"]] == [3, 4, 5, 6]
    assert "4 warnings" in err(r)


def test_lint_json_format(warned, broken):
    r = matc("lint", "-f", "json", warned, broken)
    assert r.returncode == 1
    doc = json.loads(r.stdout)
    assert doc["format"] == "matc-diagnostics" and doc["version"] == 1
    diags = doc["diagnostics"]
    assert {d["code"] for d in diags} == {"W401", "W402", "W404", "W405", "E104"}
    for d in diags:
        assert d["rule"] == CODES[d["code"]].name
        assert d["severity"] in ("error", "warning", "note")
        loc = d["location"]
        assert loc["file"] in (str(warned), str(broken))
        assert loc["line"] >= 1 and loc["column"] >= 1
        assert (loc["end_line"], loc["end_column"]) >= (loc["line"], loc["column"])
        assert isinstance(d["notes"], list)
    assert doc["counts"]["error"] == 1 and doc["counts"]["warning"] == 4


# A structural subset of the SARIF 2.1.0 schema: what GitHub code scanning and
# other consumers read.  (The full schema is not shipped with jsonschema.)
SARIF_SCHEMA = {
    "type": "object",
    "required": ["version", "runs"],
    "properties": {
        "version": {"const": "2.1.0"},
        "$schema": {"type": "string"},
        "runs": {"type": "array", "minItems": 1, "items": {
            "type": "object",
            "required": ["tool", "results"],
            "properties": {
                "tool": {"type": "object", "required": ["driver"], "properties": {
                    "driver": {"type": "object", "required": ["name", "rules"], "properties": {
                        "name": {"type": "string"},
                        "version": {"type": "string"},
                        "rules": {"type": "array", "items": {
                            "type": "object", "required": ["id", "shortDescription"],
                            "properties": {
                                "id": {"type": "string"},
                                "name": {"type": "string"},
                                "shortDescription": {"type": "object", "required": ["text"],
                                                     "properties": {"text": {"type": "string"}}},
                                "defaultConfiguration": {"type": "object", "properties": {
                                    "level": {"enum": ["none", "note", "warning", "error"]}}},
                            }}},
                    }}}},
                "results": {"type": "array", "items": {
                    "type": "object",
                    "required": ["ruleId", "message", "level", "locations"],
                    "properties": {
                        "ruleId": {"type": "string"},
                        "ruleIndex": {"type": "integer", "minimum": 0},
                        "level": {"enum": ["none", "note", "warning", "error"]},
                        "message": {"type": "object", "required": ["text"],
                                    "properties": {"text": {"type": "string", "minLength": 1}}},
                        "locations": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/location"}},
                        "relatedLocations": {"type": "array", "items": {"$ref": "#/$defs/location"}},
                    }}},
            }}},
    },
    "$defs": {
        "location": {"type": "object", "required": ["physicalLocation"], "properties": {
            "physicalLocation": {"type": "object", "required": ["artifactLocation", "region"], "properties": {
                "artifactLocation": {"type": "object", "required": ["uri"],
                                     "properties": {"uri": {"type": "string", "minLength": 1}}},
                "region": {"type": "object", "required": ["startLine", "startColumn"], "properties": {
                    "startLine": {"type": "integer", "minimum": 1},
                    "startColumn": {"type": "integer", "minimum": 1},
                    "endLine": {"type": "integer", "minimum": 1},
                    "endColumn": {"type": "integer", "minimum": 1},
                }},
            }},
        }},
    },
}


def test_lint_sarif_format(warned, broken):
    import jsonschema

    r = matc("lint", "-f", "sarif", warned, broken)
    assert r.returncode == 1
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, SARIF_SCHEMA, cls=jsonschema.Draft202012Validator)
    run = doc["runs"][0]
    rules = run["tool"]["driver"]["rules"]
    ids = [rule["id"] for rule in rules]
    assert len(ids) == len(set(ids))
    assert set(ids) == {res["ruleId"] for res in run["results"]}      # the rules the run refers to
    for rule in rules:
        assert rule["name"] == CODES[rule["id"]].name
    results = run["results"]
    assert sorted(res["ruleId"] for res in results) == ["E104", "W401", "W402", "W404", "W405"]
    for res in results:
        if "ruleIndex" in res:
            assert rules[res["ruleIndex"]]["id"] == res["ruleId"]
        assert res["level"] == str(CODES[res["ruleId"]].severity)
        region = res["locations"][0]["physicalLocation"]["region"]
        uri = res["locations"][0]["physicalLocation"]["artifactLocation"]["uri"]
        assert uri.endswith(("warned.mat", "broken.mat"))
        if res["ruleId"] == "E104":
            assert (region["startLine"], region["startColumn"]) == (6, 25)
    # A clean run describes no rule and has no result.
    clean = json.loads(matc("lint", "-f", "sarif", GRAY).stdout)
    assert clean["runs"][0]["tool"]["driver"]["rules"] == []
    assert clean["runs"][0]["results"] == []


GITHUB_LINE = re.compile(r"^::(error|warning|notice) file=[^,:]+,line=\d+,col=\d+(,endLine=\d+,endColumn=\d+)?"
                         r",title=([EWN]\d{3}) [a-z0-9-]+::\S.*$")


def test_lint_github_format(warned, broken):
    r = matc("lint", "-f", "github", warned, broken)
    assert r.returncode == 1
    lines = r.stdout.decode().splitlines()
    assert len(lines) == 5
    for line in lines:
        m = GITHUB_LINE.match(line)
        assert m, line
        kind, code = m.group(1), m.group(3)
        assert kind == {"error": "error", "warning": "warning", "note": "notice"}[str(CODES[code].severity)]
    # '%' must be escaped in messages ('blender %3' -> 'blender %253').
    assert all("%" not in re.sub(r"%25|%0A|%0D", "", l.split("::", 2)[2]) for l in lines)


def test_lint_report_to_file(tmp_path, warned):
    out = tmp_path / "report.json"
    r = matc("lint", "-f", "json", "-o", out, warned)
    assert r.returncode == 0 and r.stdout == b""
    assert len(json.loads(out.read_text())["diagnostics"]) == 4


@pytest.mark.parametrize("fail_on, warned_rc, broken_rc, clean_rc", [
    ("error", 0, 1, 0),
    ("warning", 1, 1, 0),
    ("note", 1, 1, 0),
    ("never", 0, 0, 0),
])
def test_fail_on_levels(warned, broken, fail_on, warned_rc, broken_rc, clean_rc):
    assert matc("lint", "--fail-on", fail_on, warned).returncode == warned_rc
    assert matc("lint", "--fail-on", fail_on, broken).returncode == broken_rc
    assert matc("lint", "--fail-on", fail_on, GRAY).returncode == clean_rc


def test_lint_reports_every_error_not_just_the_first(tmp_path):
    p = tmp_path / "many.mat"
    p.write_text("material a { output color(front: x1) }\n"
                 "material b { output color(front: (1 + ) }\n"
                 "material c { output color(front: noise(wobbly, 1)) }\n", encoding="utf-8")
    r = matc("lint", "-f", "json", p)
    assert r.returncode == 1
    lines = sorted({d["location"]["line"] for d in json.loads(r.stdout)["diagnostics"]})
    assert lines == [1, 2, 3]


# --------------------------------------------------------------------------- deep input

def _deep_parens(n: int) -> bytes:
    return b"material m { output color(front: " + b"(" * n + b"0.5" + b")" * n + b") }\n"


def _long_sum(n: int) -> bytes:
    return (b'material m {\n    g = geometry("map_u", "map_v", "")\n    output color(front: '
            + b" + ".join([b"g"] * n) + b")\n}\n")


@pytest.mark.parametrize("name, source", [("parens", _deep_parens(10_000)), ("sum", _long_sum(10_000))],
                         ids=["10000-parens", "10000-term-sum"])
@pytest.mark.parametrize("cmd", ["compile", "lint"])
@pytest.mark.slow
def test_deep_input_compiles_or_is_refused_clearly(tmp_path, cmd, name, source):
    p = tmp_path / f"{name}.mat"
    p.write_bytes(source)
    r = matc(cmd, p)
    if r.returncode == 0:
        if cmd == "compile":
            assert r.stdout.startswith(b"\x44")
    else:
        assert r.returncode in (1, 2)
        assert re.search(r"E109|too deep|nested", err(r) + r.stdout.decode()), err(r)


def test_deep_input_beyond_the_limit_is_refused_with_e109(tmp_path):
    from matc.limits import MAX_NESTING as MAX_DEPTH

    p = tmp_path / "deeper.mat"
    p.write_bytes(_deep_parens(MAX_DEPTH + 10))
    r = matc("lint", "-f", "json", p)
    assert r.returncode in (1, 2)
    codes = {d["code"] for d in json.loads(r.stdout)["diagnostics"]} if r.stdout else set()
    assert "E109" in codes or "E109" in err(r), err(r)


# --------------------------------------------------------------------------- timing

def test_lint_one_file_wall_time(capsys):
    cli_support.process("lint", MARBLE)           # warm the page cache and the lint cache
    t0 = time.perf_counter()
    r = cli_support.process("lint", MARBLE)
    wall = time.perf_counter() - t0
    assert r.returncode == 0
    with capsys.disabled():
        print(f"\n[matc lint {MARBLE.name}: {wall * 1000:.0f} ms wall, process start included]")


TOON = ROOT / "matc" / "data" / "stdlib_materials" / "toon.mat"


@pytest.mark.parametrize("args", [["lint", "--no-cache", TOON], ["compile", TOON], ["compile", "-t", "json", TOON],
                                  ["lint", "--no-cache", MARBLE]],
                         ids=["lint", "compile-bytes", "compile-json", "lint-fitted"])
def test_lint_and_compile_do_not_import_numpy_or_oiio(args):
    """Start-up time: these paths must stay free of the heavy imports.  Only
    lowering a built-in to fitted ramps (marble's fract and smoothstep) loads
    numpy, which the fitting evaluates the exact function with."""
    r = cli_support.process(*args, program=(sys.executable, "-X", "importtime", "-m", "matc"))
    assert r.returncode == 0, r.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip().split(".")[0] for line in r.stderr.decode().splitlines()
                if line.startswith("import time:")}
    assert "OpenImageIO" not in imported
    assert ("numpy" in imported) == (args[-1] == MARBLE)
    assert "lark" in imported           # the check sees real imports


def test_atomic_output_gets_the_usual_file_mode(tmp_path):
    import os
    from matc.system.atomic import write_atomic
    out = tmp_path / "o.bin"
    write_atomic(str(out), b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert (out.stat().st_mode & 0o777) == (0o666 & ~umask)


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and /proc/self/status are Linux's")
@pytest.mark.slow
def test_running_out_of_memory_is_a_clear_error_naming_the_limit(tmp_path):
    # a 4096² preview's bands of samples (a few tens of MiB, matc-preview(1)): 16 MiB more than an 8² one's peak
    # is not enough (it held its whole image, 384 MiB, until it was written a band at a time)
    from robust_support import BOUNDED_ENV, run_subprocess, vm_peak

    def argv(n):
        return ["preview", str(STDLIB / "plain_gray.mat"), "-o", str(tmp_path / f"{n}.png"), "--size", str(n),
                "--samples", "1"]
    limit = vm_peak(argv(8)) + (16 << 20)
    r = run_subprocess(argv(4096), memory_bytes=limit, env=BOUNDED_ENV, timeout=300)
    err = r.err.decode()
    assert r.status == 2 and "internal error" not in err and "Traceback" not in err, err
    assert f"out of memory (this process may use {limit >> 20} MiB: RLIMIT_AS)" in err and "[E901]" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["8.png"]


# --------------------------------------------------------------------------- one run's state in one process; arguments no real command line can hold

def test_a_run_in_the_same_process_does_not_inherit_the_last_runs_inputs(tmp_path):
    """The inputs noted to refuse an output over one are per run: in one
    process (the fuzzer's worker, a test) a file read before is not an input
    of the next run, nor is a new file that got its inode number."""
    (tmp_path / "a.mat").write_text(rs.GOOD_MAT)
    (tmp_path / "b.mat").write_text(rs.GOOD_MAT)
    assert rs.run_inprocess(["lint", str(tmp_path / "a.mat")]).status == 0
    run = rs.run_inprocess(["compile", str(tmp_path / "b.mat"), "-t", "json", "-o", str(tmp_path / "a.mat")])
    assert run.status == 0, run.text


@pytest.mark.parametrize("argv", [["bake", "a\0b", "-o", "o.png"], ["lint", "ok.mat", "--scene", "s\0.json"],
                                  ["compile", "ok.mat", "-o", "out\0.json"]])
def test_an_argument_with_a_nul_character_is_a_usage_error(tmp_path, argv):
    """A real argv cannot hold NUL, but a caller in-process can pass one;
    os.stat raised ValueError inside click (fuzz_all --seed 4, cli #213)."""
    (tmp_path / "ok.mat").write_text(rs.GOOD_MAT)
    run = rs.run_guarded(cwd=tmp_path, argv=argv)
    rs.assert_kept(run)
    assert run.status == 2 and "NUL character" in run.text and "[E901]" in run.text, run.text
