"""matc lint's configuration: [tool.matc] / matc.toml, found as ruff finds
its own, and the flags that beat it (man/matc-lint.1, CONFIGURATION)."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from cli_support import matc
from matc import api
from matc.project.config import Configs, Overrides, Settings, load_config
from matc.diagnostics import MatcError

ROOT = Path(__file__).resolve().parent.parent

# W402 at 2:10 (a layer typo), W401 at 3:5 (an unused binding)
WARNED = 'material m {\n    uv = geometry("map_U", "map_v", "")\n    x = 1\n    output color(front: uv)\n}\n'


def codes(res) -> list[str]:
    return [d.code for d in res.diagnostics]


def write(p: Path, text: str) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def cli(*args, cwd=None):
    return matc(*args, cwd=cwd, text=True, env={"NO_COLOR": None, "FORCE_COLOR": None, "MATC_NO_CACHE": "1"})


def _assert_e902_at(cfg: Path, line: int, col: int, words: str) -> None:
    with pytest.raises(MatcError) as e:
        load_config(str(cfg))
    d = e.value.diagnostics[0]
    assert d.code == "E902" and words in d.message, d.message
    assert (d.span.file, d.span.line, d.span.col) == (str(cfg), line, col)


def test_no_configuration_reports_everything(tmp_path):
    f = write(tmp_path / "a.mat", WARNED)
    assert codes(api.lint(str(f))) == ["W402", "W401"]


def test_pyproject_tool_matc_found_walking_up(tmp_path):
    write(tmp_path / "pyproject.toml", '[project]\nname = "x"\n\n[tool.matc]\nignore = ["W401"]\n')
    f = write(tmp_path / "deep" / "er" / "a.mat", WARNED)
    assert codes(api.lint(str(f))) == ["W402"]


def test_closest_configuration_wins_and_files_are_not_merged(tmp_path):
    write(tmp_path / "pyproject.toml", '[tool.matc]\nignore = ["W401"]\n')
    write(tmp_path / "sub" / "matc.toml", 'ignore = ["W402"]\n')
    outer = write(tmp_path / "a.mat", WARNED)
    inner = write(tmp_path / "sub" / "b.mat", WARNED)
    res = api.lint([str(outer), str(inner)])
    assert [(Path(d.span.file).name, d.code) for d in res.diagnostics] == [("a.mat", "W402"), ("b.mat", "W401")]


def test_matc_toml_beats_pyproject_in_the_same_directory(tmp_path):
    write(tmp_path / "pyproject.toml", '[tool.matc]\nignore = ["W401"]\n')
    write(tmp_path / "matc.toml", 'ignore = ["W402"]\n')
    assert codes(api.lint(str(write(tmp_path / "a.mat", WARNED)))) == ["W401"]


def test_pyproject_without_tool_matc_is_passed_over(tmp_path):
    write(tmp_path / "pyproject.toml", '[tool.matc]\nignore = ["W401"]\n')
    write(tmp_path / "sub" / "pyproject.toml", '[project]\nname = "not-about-matc"\n')
    assert codes(api.lint(str(write(tmp_path / "sub" / "a.mat", WARNED)))) == ["W402"]


def test_config_flag_and_isolated(tmp_path):
    write(tmp_path / "matc.toml", 'ignore = ["W401", "W402"]\n')
    other = write(tmp_path / "elsewhere" / "strict.toml", 'select = ["W401"]\n')   # any name but pyproject.toml
    f = write(tmp_path / "a.mat", WARNED)
    assert codes(api.lint(str(f))) == []
    assert codes(api.lint(str(f), config=str(other))) == ["W401"]
    assert codes(api.lint(str(f), isolated=True)) == ["W402", "W401"]


def test_select_replaces_and_ignore_adds(tmp_path):
    write(tmp_path / "matc.toml", 'select = ["W402"]\nignore = ["W401"]\n')
    f = write(tmp_path / "a.mat", WARNED)
    assert codes(api.lint(str(f))) == ["W402"]
    assert codes(api.lint(str(f), select=["W4"])) == ["W402"]          # the file's ignore still holds
    assert codes(api.lint(str(f), select=["ALL"], ignore=["W402"])) == []


def test_the_more_specific_selector_wins_and_ignore_wins_a_tie():
    s = Settings(select=("W402",), ignore=("W4",))
    assert s.reports("W402", "a.mat") and not s.reports("W401", "a.mat")
    s = Settings(select=("W4",), ignore=("W402",))
    assert not s.reports("W402", "a.mat") and s.reports("W401", "a.mat")
    assert not Settings(select=("W4",), ignore=("W4",)).reports("W401", "a.mat")
    assert Settings(select=("W402",), ignore=("ALL",)).reports("W402", "a.mat")


def test_errors_are_always_reported_and_cannot_be_configured_away(tmp_path):
    assert Settings(select=("W402",), ignore=("ALL",)).reports("E104", "a.mat")
    write(tmp_path / "matc.toml", 'ignore = ["E104"]\n')
    f = write(tmp_path / "a.mat", "material m {\n    output color(front: nowhere)\n}\n")
    res = api.lint(str(f))
    assert codes(res) == ["E902"] and res.exit_status() == 2
    assert "cannot be selected or ignored" in res.diagnostics[0].message


def test_per_file_ignores_by_name_and_by_path(tmp_path):
    write(tmp_path / "matc.toml", '[per-file-ignores]\n"gen_*.mat" = ["W401"]\n"tests/*" = ["W4"]\n')
    a = write(tmp_path / "gen_a.mat", WARNED)
    b = write(tmp_path / "tests" / "deep" / "b.mat", WARNED)
    c = write(tmp_path / "c.mat", WARNED)
    res = api.lint([str(a), str(b), str(c)])
    assert [(Path(d.span.file).name, d.code) for d in res.diagnostics] == [
        ("c.mat", "W402"), ("c.mat", "W401"), ("gen_a.mat", "W402")]


def test_fail_on_from_the_file_and_the_flag_beats_it(tmp_path):
    write(tmp_path / "matc.toml", 'fail-on = "warning"\n')
    f = write(tmp_path / "a.mat", WARNED)
    assert api.lint(str(f)).exit_status() == 1
    assert api.lint(str(f), fail_on="never").exit_status() == 0
    assert api.lint(str(f), isolated=True).exit_status() == 0
    r = cli("lint", f)
    assert r.returncode == 1, r.stderr
    assert cli("lint", "--fail-on", "error", f).returncode == 0


def test_fail_on_is_each_files_own(tmp_path):
    write(tmp_path / "strict" / "matc.toml", 'fail-on = "warning"\n')
    lax = write(tmp_path / "lax" / "a.mat", WARNED)
    strict = write(tmp_path / "strict" / "a.mat", WARNED)
    assert api.lint(str(lax)).exit_status() == 0
    assert api.lint([str(lax), str(strict)]).exit_status() == 1


def test_import_path_is_relative_to_the_configuration(tmp_path):
    write(tmp_path / "shared" / "lib.mat", "fn half(x) = x * 0.5\n")
    src = 'import "lib.mat"\nmaterial m {\n    output color(front: half(rgb(1, 1, 1)))\n}\n'
    f = write(tmp_path / "proj" / "src" / "a.mat", src)
    assert "E103" in codes(api.lint(str(f)))
    write(tmp_path / "proj" / "matc.toml", 'import-path = ["../shared"]\n')
    assert codes(api.lint(str(f))) == []


def test_an_editor_following_an_import_takes_the_files_import_path(tmp_path):
    # the front end reads no configuration: the language server asks project.config for the import path
    from matc.frontend.loader import resolve_import
    from matc.project.config import import_path_for
    lib = write(tmp_path / "shared" / "lib.mat", "fn half(x) = x * 0.5\n")
    f = write(tmp_path / "proj" / "a.mat", 'import "lib.mat"\n')
    assert import_path_for(str(f)) == () and resolve_import("lib.mat", str(f))[0] is None
    write(tmp_path / "proj" / "matc.toml", 'import-path = ["../shared"]\n')
    assert resolve_import("lib.mat", str(f), import_path_for(str(f)))[0].samefile(lib)
    write(tmp_path / "proj" / "matc.toml", 'import-path = "../shared"\n')      # broken: lint says E902
    assert import_path_for(str(f)) == ()


def test_compile_takes_the_import_path_too(tmp_path):
    write(tmp_path / "shared" / "lib.mat", "fn half(x) = x * 0.5\n")
    f = write(tmp_path / "proj" / "a.mat", 'import "lib.mat"\nmaterial m {\n    output color(front: half(rgb(1, 1, 1)))\n}\n')
    assert not api.compile(str(f)).ok
    write(tmp_path / "proj" / "matc.toml", 'import-path = ["../shared"]\n')
    assert api.compile(str(f), target="json").ok
    write(tmp_path / "proj" / "matc.toml", 'import-path = "../shared"\n')
    res = api.compile(str(f))
    assert [d.code for d in res.diagnostics] == ["E902"] and res.exit_status() == 2


# A value of the wrong kind is reported at the value; an unknown key at the key.
@pytest.mark.parametrize("text, line, col, words", [
    ('select = ["W401"\nignore = []\n', 2, 1, "not valid TOML"),
    ('select = ["W401"]\n\nfail_on = "warning"\n', 3, 1, "unknown key 'fail_on'"),
    ('ignore = ["W401"]\nselect = "W401"\n', 2, 10, "must be a list of strings"),
    ('select = ["W401", 1]\n', 1, 10, "'select' must be a list of strings, not one holding a number"),
    ('select = ["W9999"]\n', 1, 10, "not a warning or note code"),
    ('fail-on = "sometimes"\n', 1, 11, "must be one of"),
    ('fail-on = ["error"]\n', 1, 11, "'fail-on' must be one of error, warning, note, never, not an array"),
    ('\nfail-on   =  {a = 1}\n', 2, 14, "'fail-on' must be one of error, warning, note, never, not a table"),
    ('extend-exclude = 3\n', 1, 18, "'extend-exclude' must be a list of strings, not a number"),
    ('import-path = [true]\n', 1, 15, "'import-path' must be a list of strings, not one holding a boolean"),
    # fuzz config #6343 (seed 1): a NUL in a directory name was an internal ValueError
    ('import-path = ["lib", "a\\u0000b"]\n', 1, 15, "'import-path' holds a NUL character"),
    ('per-file-ignores = ["x"]\n', 1, 20, "'per-file-ignores' must be a table"),
    ('[per-file-ignores]\n  "*.mat" = "W401"\n', 2, 13, "must be a list of strings"),
    ('per-file-ignores = {"*.mat" = 3}\n', 1, 31, "per-file-ignores '*.mat' must be a list of strings"),
    pytest.param('approx-error = ' + "9" * 400 + '\n', 1, 16, "'approx-error': an approximation error must be a "
                 "number above 0", id="approx-error-400-digits"),
    pytest.param('approx-error = ' + "9" * 5000 + '\n', 1, 16, "a number too long to read",
                 id="approx-error-5000-digits"),
    ('approx-error = [1]\n', 1, 16, "'approx-error': an approximation error must be a number above 0"),
    ('approx-error = 1e400\n', 1, 16, "'approx-error': an approximation error must be a number above 0"),
])
def test_a_broken_configuration_is_e902_at_its_place(tmp_path, text, line, col, words):
    _assert_e902_at(write(tmp_path / "matc.toml", text), line, col, words)


@pytest.mark.parametrize("text, line, col, words", [
    # [tool.ruff]'s select is not the one at fault
    ('[tool.ruff]\nselect = ["E"]\n[tool.matc]\nselect = "W"\n', 4, 10, "'select' must be a list of strings"),
    ('[tool]\nmatc = {fail-on = 1}\n', 2, 19, "'fail-on' must be one of"),
    ('[tool]\nmatc.fail-on = ["x"]\n', 2, 16, "'fail-on' must be one of"),
    ('[tool]\nmatc = 3\n', 2, 8, "'tool.matc' must be a table"),
])
def test_a_broken_pyproject_is_e902_at_the_value_however_spelt(tmp_path, text, line, col, words):
    _assert_e902_at(write(tmp_path / "pyproject.toml", text), line, col, words)


@pytest.mark.parametrize("table", [
    '[tool.matc]\nignore = ["W401"]\n',
    '[tool."matc"]\nignore = ["W401"]\n',
    "[tool.'matc']\nignore = ['W401']\n",
    '[tool]\nmatc = {ignore = ["W401"]}\n',
    '[tool]\nmatc.ignore = ["W401"]\n',
    'tool.matc.ignore = ["W401"]\n',
    'tool = {matc = {ignore = ["W401"]}}\n',
])
def test_every_toml_spelling_of_tool_matc_is_read(tmp_path, table):
    write(tmp_path / "pyproject.toml", '[project]\nname = "x"\n' + table if table.startswith("[") else table)
    f = write(tmp_path / "a.mat", WARNED)
    assert codes(api.lint(str(f))) == ["W402"]


def test_a_type_error_in_the_configuration_exits_2_without_a_traceback(tmp_path):
    write(tmp_path / "matc.toml", 'fail-on = ["error"]\n')
    f = write(tmp_path / "a.mat", WARNED)
    for args in (("lint", f), ("compile", f, "-o", tmp_path / "out.bin")):
        r = cli(*args)
        assert r.returncode == 2, r.stderr
        out = r.stdout + r.stderr
        assert f"{tmp_path / 'matc.toml'}:1:11: error: 'fail-on' must be one of" in out, out
        assert "Traceback" not in out and "no .mat" not in out
    assert not (tmp_path / "out.bin").exists()


@pytest.mark.slow
def test_a_file_1100_directories_deep_finds_its_configuration(tmp_path):
    write(tmp_path / "matc.toml", 'ignore = ["W401"]\n')
    deep = tmp_path
    try:
        for _ in range(1100):           # os.makedirs recurses as deep as the tree
            deep = deep / "d"
            deep.mkdir()
        f = write(deep / "a.mat", WARNED)
        assert codes(api.lint(str(f))) == ["W402"]
        configs = Configs(Overrides())
        s = configs.for_path(str(f))
        assert s.source == str(tmp_path / "matc.toml") and s.ignore == ("W401",)
        assert configs.for_dir(str(deep.parent)) is s       # every directory on the way remembered
    finally:                            # shutil.rmtree (pytest's clean-up) recurses too
        (deep / "a.mat").unlink(missing_ok=True)
        while deep != tmp_path:
            deep.rmdir()
            deep = deep.parent


def test_a_broken_configuration_exits_2_with_file_line_col(tmp_path):
    write(tmp_path / "pyproject.toml", '[tool.matc]\nselect = ["W401"\n')
    f = write(tmp_path / "a.mat", WARNED)
    r = cli("lint", f)
    assert r.returncode == 2
    assert f"{tmp_path / 'pyproject.toml'}:3:1: error: not valid TOML" in r.stdout + r.stderr, r.stdout + r.stderr
    assert "[E902]" in r.stdout + r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_selector_flags_are_checked(tmp_path):
    f = write(tmp_path / "a.mat", WARNED)
    r = cli("lint", "--select", "E104", f)
    assert r.returncode == 2 and "errors, which cannot be selected" in r.stderr
    r = cli("lint", "--select", "W402,W401", "--ignore", "W401", f)
    assert r.returncode == 0 and "[W402]" in r.stdout and "[W401]" not in r.stdout
    assert cli("lint", "--config", tmp_path / "missing.toml", f).returncode == 2
    assert cli("lint", "--config", f, "--isolated", f).returncode == 2


def test_configs_are_read_once_per_directory(tmp_path):
    write(tmp_path / "matc.toml", 'ignore = ["W401"]\n')
    configs = Configs(Overrides())
    a = configs.for_path(str(tmp_path / "x" / "a.mat"))
    assert a.source == str(tmp_path / "matc.toml") and a is configs.for_path(str(tmp_path / "x" / "b.mat"))


# A material whose import is found only through its own configuration's import-path, with an
# unused binding that configuration ignores.
LIB = "fn grey() = rgb(0.5, 0.5, 0.5)\n"
USES_LIB = 'import "lib.mat"\n\nmaterial m {\n    x = 1\n    output color(front: grey())\n}\n'


def _project(tmp_path: Path) -> Path:
    write(tmp_path / "shared" / "lib.mat", LIB)
    write(tmp_path / "cf" / "matc.toml", 'ignore = ["W401"]\nimport-path = ["../shared"]\n')
    return write(tmp_path / "cf" / "f.mat", USES_LIB)


def _every_entry_point(f: Path):
    """What lint, compile, bake and the language server make of ``f``."""
    from matc.lsp.lint_worker import lint as lsp_lint      # what the server's lint processes run
    from matc.engines.bands import BakeSettings
    text = f.read_text()
    baked = api.bake_texture(str(f), settings=BakeSettings(width=2, height=2))
    return (codes(api.lint(str(f))), codes(api.lint(api.Source(text, str(f)))),
            api.compile(str(f)).output, api.compile(api.Source(text, str(f))).output,
            [d.code for d in lsp_lint(text, str(f))], codes(baked), baked.pixels.tolist())


def test_every_entry_point_takes_the_files_configuration_whatever_the_directory(tmp_path, monkeypatch):
    f = _project(tmp_path)
    got = []
    for cwd in (f.parent, tmp_path, ROOT):
        monkeypatch.chdir(cwd)
        got.append(_every_entry_point(f))
    assert got[0] == got[1] == got[2]
    lint, source_lint, output, source_output, lsp, bake, _ = got[0]
    assert lint == source_lint == lsp == [] and bake == [] and output is not None and output == source_output


@pytest.mark.slow
def test_the_command_line_gives_the_same_result_from_any_directory(tmp_path):
    f = _project(tmp_path)
    runs = [(cli("lint", "--format", "json", f, cwd=cwd).stdout, cli("compile", "-t", "json", f, cwd=cwd).stdout)
            for cwd in (f.parent, tmp_path, ROOT)]
    assert runs[0] == runs[1] == runs[2] and '"materials"' in runs[0][1]


@pytest.mark.parametrize("value, ok", [
    ("1/1024", True), ("0.001", True), ("1", True), ("1e-3", True), ("0", False), ("-1/1024", False),
    ("2", False), ("nan", False), ("inf", False), ("1/0", False),
    pytest.param("9" * 400, False, id="400-digits"), ("abc", False),
])
def test_approx_error_has_one_range_for_the_flag_and_the_file(tmp_path, value, ok):
    f = write(tmp_path / "a.mat", "material m {\n    output color(front: view())\n}\n")
    flag = cli("lint", "--isolated", "--approx-error", value, f)
    assert (flag.returncode == 0) == ok and "Traceback" not in flag.stderr, flag.stderr
    from matc.project.config import _toml
    as_number = _toml().loads(f"v = {value}")["v"] if re.fullmatch(r"-?[0-9.e-]+", value) else None
    for toml_value in [f'"{value}"'] + ([value] if as_number is not None else []):     # and as a TOML number
        write(tmp_path / "matc.toml", f"approx-error = {toml_value}\n")
        try:
            toml_ok = load_config(str(tmp_path / "matc.toml")) is not None
        except MatcError as e:
            toml_ok = False
            assert e.diagnostics[0].span.col == len("approx-error = ") + 1, e.diagnostics[0]
        assert toml_ok == ok, toml_value


def test_approx_error_default_is_applied_in_one_place():
    """The default (1/1024) is one constant, frontend/approximate.py's; the
    configuration resolves it for every configured run and load_source for
    the callers with no configuration; every other layer passes the value
    down (MaterialLowering takes it as a required argument)."""
    import inspect
    from matc.frontend.approximate import DEFAULT_APPROX_ERROR
    from matc.frontend.lower import MaterialLowering
    from matc.readers.dispatch import read_input
    naming = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "matc").rglob("*.py")
                    if "DEFAULT_APPROX_ERROR" in p.read_text(encoding="utf-8"))
    assert naming == ["matc/frontend/approximate.py", "matc/frontend/loader.py", "matc/project/config.py"]
    assert (inspect.signature(MaterialLowering).parameters["approx_error"].default
            is inspect.Parameter.empty)
    assert Settings().approx_error == DEFAULT_APPROX_ERROR == 1 / 1024
    wave = 'material m {\n    u = geometry("map_u", "map_u", "map_u")\n    output color(sin(u * 6))\n}\n'
    unset, given = (read_input("w.mat", data=wave.encode(), approx_error=e) for e in (None, DEFAULT_APPROX_ERROR))
    coarse = read_input("w.mat", data=wave.encode(), approx_error=1 / 16)
    assert unset.materials and repr(unset.materials) == repr(given.materials) != repr(coarse.materials)


@pytest.mark.parametrize("name, table", [("matc.toml", 'ignore = ["W402"]\n'),
                                         ("pyproject.toml", '[tool.matc]\nignore = ["W402"]\n')])
def test_a_configuration_saved_with_a_byte_order_mark_is_read(tmp_path, name, table):
    (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + table.encode())
    f = write(tmp_path / "a.mat", WARNED)
    assert "W402" not in codes(api.lint(str(f)))
    (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + table.replace('"W402"', "W402").encode())
    r = cli("lint", f)          # columns of line 1 count from after the mark
    assert r.returncode == 2 and f"{tmp_path / name}:{table.count(chr(10))}:11: error" in r.stdout, r.stdout


@pytest.mark.parametrize("kind", ["device", "fifo"])
def test_a_config_that_is_no_regular_file_is_refused_not_read(tmp_path, kind):
    """--config goes through the one bounded reader: /dev/zero used to be read
    until memory ran out, and a FIFO waited on for ever."""
    if kind == "fifo":
        cfg = tmp_path / "matc.toml"
        os.mkfifo(cfg)
    else:
        cfg = Path("/dev/zero")
    f = write(tmp_path / "a.mat", WARNED)
    r = cli("lint", "--config", cfg, f)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "[E902]" in r.stdout + r.stderr and "not a regular file" in r.stdout + r.stderr, r.stdout + r.stderr


def test_a_config_over_the_text_limit_is_e902(tmp_path):
    from matc.limits import MAX_TEXT_BYTES
    cfg = write(tmp_path / "matc.toml", 'select = ["W"]\n')
    os.truncate(cfg, MAX_TEXT_BYTES + 1)        # sparse: no 16 MiB written
    with pytest.raises(MatcError) as e:
        load_config(str(cfg))
    assert e.value.diagnostics[0].code == "E902" and "larger than" in e.value.diagnostics[0].message
