"""matc lint DIR (walking, excludes, symlinks), NO_COLOR/FORCE_COLOR, the
summary's place and the lint cache (man/matc-lint.1: DIRECTORIES, CACHE,
ENVIRONMENT)."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import cli_support
from matc import api
from matc.project import cache as lint_cache
from matc.project.config import Configs, Overrides
from matc.project.walk import walk_dir

ROOT = Path(__file__).resolve().parent.parent
WARNED = 'material m {\n    uv = geometry("map_U", "map_v", "")\n    output color(front: uv)\n}\n'
CLEAN = "material c {\n    output color(front: rgb(1, 0, 0))\n}\n"


def write(p: Path, text: str = CLEAN) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def cli(*args, cwd, env_extra=None, merge=False):
    """``matc ARGS`` in-process with a cache of the run's own in ``cwd``, to
    look into; ``merge``: a real process with stderr on stdout, for their order."""
    env = {"NO_COLOR": None, "FORCE_COLOR": None, "MATC_NO_CACHE": None,
           "MATC_CACHE_DIR": str(Path(cwd) / ".matc_cache"), **(env_extra or {})}
    if merge:
        return cli_support.process(*args, cwd=cwd, env=env, stderr=subprocess.STDOUT, text=True)
    return cli_support.matc(*args, cwd=cwd, env=env, text=True)


@pytest.fixture
def tree(tmp_path):
    t = tmp_path / "proj"
    for rel in ("b.mat", "a.MAT", "z.vml", "sub/c.json", "sub/deeper/d.bin", ".hidden/h.mat", ".h.mat",
                "node_modules/n.mat", "notes.txt", "sub/e.mat.orig"):
        write(t / rel)
    return t


def rel(paths, top):
    return [Path(p).relative_to(top).as_posix() for p in paths]


def test_a_walk_takes_inputs_by_extension_in_a_fixed_order(tree):
    errors = []
    got = walk_dir(str(tree), Configs(Overrides(isolated=True)), errors)
    assert rel(got, tree) == ["a.MAT", "b.mat", "z.vml", "sub/c.json", "sub/deeper/d.bin"] and errors == []


def test_excludes_from_the_configuration_and_the_flag(tree):
    write(tree / "matc.toml", 'extend-exclude = ["deeper", "z.*"]\n')
    assert rel(walk_dir(str(tree), Configs(), []), tree) == ["a.MAT", "b.mat", "sub/c.json"]
    got = walk_dir(str(tree), Configs(Overrides(exclude=("sub/c.json",))), [])
    assert rel(got, tree) == ["a.MAT", "b.mat"]
    write(tree / "matc.toml", 'exclude = []\n')      # replaces the defaults: node_modules is walked
    assert "node_modules/n.mat" in rel(walk_dir(str(tree), Configs(), []), tree)


def test_a_directory_named_on_the_command_line_is_walked_though_excluded(tmp_path):
    write(tmp_path / "build" / "x.mat")
    write(tmp_path / "build" / "dist" / "y.mat")
    got = walk_dir(str(tmp_path / "build"), Configs(Overrides(isolated=True)), [])
    assert rel(got, tmp_path) == ["build/x.mat"]


def test_a_nested_configuration_excludes_below_itself(tree):
    write(tree / "sub" / "matc.toml", 'extend-exclude = ["*.json"]\n')
    assert rel(walk_dir(str(tree), Configs(), []), tree) == ["a.MAT", "b.mat", "z.vml", "sub/deeper/d.bin"]


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links here")
def test_symlinked_directories_are_not_followed(tree, tmp_path):
    outside = write(tmp_path / "outside" / "o.mat").parent
    os.symlink(outside, tree / "link")
    os.symlink(tree, tree / "sub" / "loop")
    os.symlink(outside / "o.mat", tree / "sub" / "f.mat")
    got = rel(walk_dir(str(tree), Configs(Overrides(isolated=True)), []), tree)
    assert got == ["a.MAT", "b.mat", "z.vml", "sub/c.json", "sub/f.mat", "sub/deeper/d.bin"]


def test_a_tree_deeper_than_pythons_recursion_limit_is_walked(tmp_path):
    # fuzz config #140 (seed 1): os.walk recursed once per level (Python 3.11),
    # so 1,200 nested directories were an internal RecursionError
    deep = tmp_path
    for _ in range(1200):       # one level at a time: mkdir(parents=True) recurses too
        deep = deep / "d"
        deep.mkdir()
    write(deep / "m.mat")
    write(tmp_path / "a.mat")
    found = walk_dir(str(tmp_path), Configs(Overrides()), errors := [])
    assert errors == []
    assert [Path(p).name for p in found] == ["a.mat", "m.mat"]
    assert len(Path(found[1]).relative_to(tmp_path).parts) == 1201
    (deep / "m.mat").unlink()
    while deep != tmp_path:     # shutil.rmtree (pytest's clean-up) recurses once per level as well
        deep.rmdir()
        deep = deep.parent


def test_lint_a_directory(tmp_path):
    write(tmp_path / "p" / "a.mat", WARNED)
    write(tmp_path / "p" / "q" / "b.mat")
    write(tmp_path / "p" / "build" / "gen.mat", "material {")     # excluded by default
    r = cli("lint", "--isolated", "--no-cache", "p", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("p/a.mat:2:10: warning:") and "[W402]" in r.stdout
    assert r.stderr == "matc lint: 1 warning in 2 files\n"
    r = cli("lint", "--isolated", "--no-cache", "p", "p/build/gen.mat", cwd=tmp_path)   # named: read anyway
    assert r.returncode == 1 and "p/build/gen.mat" in r.stdout


def test_lint_an_empty_directory_warns_and_exits_0(tmp_path):
    (tmp_path / "empty").mkdir()
    r = cli("lint", "--no-cache", "empty", cwd=tmp_path)
    assert r.returncode == 0 and "no .mat, .vml, .json or .bin file found in empty" in r.stderr


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root can list any directory")
def test_an_unreadable_directory_is_e112(tmp_path):
    locked = tmp_path / "p" / "locked"
    write(locked / "a.mat")
    locked.chmod(0)
    try:
        res = api.lint(str(tmp_path / "p"), isolated=True)
        assert [d.code for d in res.diagnostics] == ["E112"] and res.exit_status() == 2
    finally:
        locked.chmod(0o700)


@pytest.mark.parametrize("env, flag, coloured", [
    ({}, [], False),
    ({"FORCE_COLOR": "1"}, [], True),
    ({"NO_COLOR": "1"}, ["--color", "always"], True),
    ({"NO_COLOR": "1", "FORCE_COLOR": "1"}, [], False),
    ({"NO_COLOR": "", "FORCE_COLOR": "1"}, [], True),
    ({"FORCE_COLOR": "1"}, ["--color", "never"], False),
])
def test_no_color_and_force_color(tmp_path, env, flag, coloured):
    write(tmp_path / "a.mat", WARNED)
    r = cli("lint", "--no-cache", *flag, "a.mat", cwd=tmp_path, env_extra=env)
    assert ("\x1b[" in r.stdout) == coloured, r.stdout


def test_the_summary_comes_after_the_report(tmp_path):
    write(tmp_path / "a.mat", WARNED)
    r = cli("lint", "--no-cache", "a.mat", cwd=tmp_path, merge=True)
    lines = r.stdout.splitlines()
    assert lines[0].startswith("a.mat:2:10: warning") and lines[-1] == "matc lint: 1 warning in 1 file"


# --------------------------------------------------------------------------- the cache

def entries(cache: Path) -> list[Path]:
    return sorted((cache / "lint-3").glob("*.json")) if (cache / "lint-3").is_dir() else []


def test_a_warm_run_reads_the_cache_and_says_the_same(tmp_path):
    write(tmp_path / "a.mat", WARNED)
    cold = cli("lint", "a.mat", cwd=tmp_path)
    cache = tmp_path / ".matc_cache"
    assert len(entries(cache)) == 1 and (cache / "CACHEDIR.TAG").is_file()
    assert (cache / ".gitignore").read_text() == "*\n"
    warm = cli("lint", "a.mat", cwd=tmp_path)
    assert (warm.stdout, warm.stderr, warm.returncode) == (cold.stdout, cold.stderr, cold.returncode)
    assert "    uv = geometry" in warm.stdout          # a hit still shows the source line
    assert not [p for p in cache.rglob("*") if p.name.startswith(".tmp-")]


def test_the_cache_is_keyed_by_content_and_ignores_a_bad_entry(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("MATC_NO_CACHE", raising=False)
    f = write(tmp_path / "a.mat", WARNED)
    assert [d.code for d in api.lint(str(f), isolated=True, cache=True).diagnostics] == ["W402"]
    (entry,) = entries(tmp_path / "c")
    # A planted entry is what the next run reports: proof that it was read.
    planted = json.loads(entry.read_text())
    planted["diags"][0]["m"] = "from the cache"
    entry.write_text(json.dumps(planted))
    assert api.lint(str(f), isolated=True, cache=True).diagnostics[0].message == "from the cache"
    entry.write_text("{not json")
    assert api.lint(str(f), isolated=True, cache=True).diagnostics[0].message != "from the cache"
    write(f, CLEAN)                                  # new content: a new entry
    assert api.lint(str(f), isolated=True, cache=True).diagnostics == []
    assert len(entries(tmp_path / "c")) == 2


def test_settings_and_suppressions_apply_to_cached_findings(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    f = write(tmp_path / "a.mat", WARNED)
    assert len(api.lint(str(f), isolated=True, cache=True).diagnostics) == 1
    assert api.lint(str(f), isolated=True, cache=True, ignore=["W402"]).diagnostics == []


def test_an_entry_holds_what_the_source_imports(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    lib = write(tmp_path / "shared" / "lib.mat", "fn half(x) = x * 0.5\n")
    write(tmp_path / "p" / "matc.toml", 'import-path = ["../shared"]\n')
    f = write(tmp_path / "p" / "a.mat", 'import "lib.mat"\nmaterial m {\n    output color(front: half(rgb(1, 1, 1)))\n}\n')

    def lint():
        return [d.code for d in api.lint(str(f), cache=True).diagnostics]

    assert lint() == [] and len(entries(tmp_path / "c")) == 1
    assert lint() == []
    write(lib, "fn half(x) = x * 0.5\nfn third(x) = x / 0\n")        # the import changed: linted again
    assert lint() == []
    write(lib, "fn half(x) = x * \n")
    assert lint() == ["E100"]
    write(lib, "fn half(x) = x * 0.5\n")
    assert lint() == []                                             # the first entry again
    write(tmp_path / "p" / "lib.mat", "fn nothing(x) = x\n")        # beside the importer: it wins now
    assert "E106" in lint()


def test_a_source_whose_imports_cannot_be_known_is_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    f = write(tmp_path / "a.mat", "# what we import: nothing\n" + CLEAN)
    api.lint(str(f), isolated=True, cache=True)
    assert entries(tmp_path / "c") == []


def test_what_is_never_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    api.lint(str(write(tmp_path / "b.mat")), isolated=True)       # the library keeps none unless asked
    assert entries(tmp_path / "c") == []
    for r in (cli("lint", "--no-cache", "b.mat", cwd=tmp_path),
              cli("lint", "b.mat", cwd=tmp_path, env_extra={"MATC_NO_CACHE": "1"})):
        assert r.returncode == 0 and not (tmp_path / ".matc_cache").exists(), r.stderr


def test_an_unwritable_cache_is_no_cache(tmp_path, monkeypatch):
    blocker = write(tmp_path / "file", "not a directory")
    monkeypatch.setenv("MATC_CACHE_DIR", str(blocker / "cache"))
    f = write(tmp_path / "a.mat", WARNED)
    assert [d.code for d in api.lint(str(f), isolated=True, cache=True).diagnostics] == ["W402"]


def test_the_key_holds_name_kind_import_path_and_matc_path(monkeypatch):
    base = lint_cache.entry_key("a.mat", None, b"x", ())
    assert len({base, lint_cache.entry_key("./a.mat", None, b"x", ()), lint_cache.entry_key("a.mat", "mat", b"x", ()),
                lint_cache.entry_key("a.mat", None, b"y", ()), lint_cache.entry_key("a.mat", None, b"x", ("/l",))}) == 5
    monkeypatch.setenv("MATC_PATH", "/somewhere")
    assert lint_cache.entry_key("a.mat", None, b"x", ()) != base


def test_many_files_linted_in_parallel_read_the_same_as_one_by_one(tmp_path):
    for i in range(40):
        write(tmp_path / "many" / f"m{i:02}.mat", WARNED if i % 3 == 0 else CLEAN)
    whole = cli("lint", "--no-cache", "--isolated", "many", cwd=tmp_path)
    ones = [cli("lint", "--no-cache", "--isolated", f"many/m{i:02}.mat", cwd=tmp_path).stdout for i in (0, 3)]
    assert whole.stdout.startswith(ones[0] + ones[1])           # the source lines are shown too
    assert whole.stderr == "matc lint: 14 warnings in 40 files\n"


def test_a_warm_run_imports_neither_the_parser_nor_the_passes(tmp_path):
    write(tmp_path / "a.mat", WARNED)
    cli("lint", "a.mat", cwd=tmp_path)
    r = cli_support.process("lint", "a.mat", program=(sys.executable, "-X", "importtime", "-m", "matc"),
                            text=True, cwd=tmp_path, env={"MATC_CACHE_DIR": str(tmp_path / ".matc_cache")})
    imported = {line.rsplit("|", 1)[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert "matc.cli" in imported and "[W402]" in r.stdout          # the check sees real imports
    assert not {"lark", "matc.frontend.parser", "matc.passes", "hashlib"} & imported


@pytest.mark.slow
def test_concurrent_runs_share_the_cache(tmp_path):
    for i in range(6):
        write(tmp_path / "p" / f"m{i}.mat", WARNED)
    from concurrent.futures import ThreadPoolExecutor
    env = {"MATC_NO_CACHE": None, "MATC_CACHE_DIR": str(tmp_path / ".matc_cache")}
    with ThreadPoolExecutor(3) as pool:          # three processes at once
        runs = list(pool.map(lambda _: cli_support.process("lint", "--isolated", "p", cwd=tmp_path, env=env,
                                                           text=True), range(3)))
    outs = [(r.stdout, r.stderr) for r in runs]
    assert len({o for o, _ in outs}) == 1 and outs[0][0].count("[W402]") == 6
    assert len(entries(tmp_path / ".matc_cache")) == 6
    assert not [p for p in (tmp_path / ".matc_cache").rglob(".tmp-*")]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_in_a_walked_directory_is_refused_not_waited_for(tmp_path):
    write(tmp_path / "p" / "a.mat")
    os.mkfifo(tmp_path / "p" / "f.mat")
    r = cli("lint", "--isolated", "p", cwd=tmp_path)
    assert r.returncode == 2 and "FIFO" in r.stdout + r.stderr and "[E112]" in r.stdout + r.stderr


class _Payload:
    """Unpickled, creates the file it names: proof that a pickle was loaded."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.slow
def test_a_payload_planted_wherever_matc_reads_a_cache_from_never_runs(tmp_path):
    """The grammar's table ships in the package; no cache is ever a pickle,
    and no file in $TMPDIR, the user's or a shared cache directory or the
    project is ever unpickled, whatever the cache settings say."""
    import pickle
    marker = tmp_path / "MARKER"
    payload = b"x\n" + pickle.dumps(_Payload(marker))       # Lark's cache format: a hash line, then pickles
    home, tmp, xdg, shared, proj = (tmp_path / n for n in ("home", "tmp", "xdg", "shared", "proj"))
    blocker = write(tmp_path / "regular", "a file, so no directory can be made under it")
    src = write(proj / "a.mat", WARNED)
    for d in (tmp, home / ".cache" / "matc", xdg / "matc", shared, proj, proj / ".matc_cache"):
        for name in ("matc-grammar.lark-cache", "grammar.lark-cache", ".lark_cache.tmp"):
            d.mkdir(parents=True, exist_ok=True)
            (d / name).write_bytes(payload)
    base = {"HOME": str(home), "TMPDIR": str(tmp), "TEMP": str(tmp), "TMP": str(tmp)}
    settings = [({"XDG_CACHE_HOME": str(blocker / "sub")}, ["--no-cache"]),     # the repro
                ({"XDG_CACHE_HOME": str(blocker / "sub")}, []),
                ({"XDG_CACHE_HOME": str(xdg)}, []),
                ({}, []),
                ({"MATC_CACHE_DIR": str(shared)}, []),
                ({"MATC_CACHE_DIR": str(shared), "MATC_NO_CACHE": "1"}, [])]
    clean = {"MATC_NO_CACHE": None, "MATC_CACHE_DIR": None, "XDG_CACHE_HOME": None}
    for env, flags in settings:
        for args in (["lint", *flags, "a.mat"], ["compile", "-o", "-", "a.mat"]):
            r = cli_support.process(*args, cwd=proj, env={**clean, **base, **env})
            assert r.returncode == 0 and not marker.exists(), (env, args, r.stderr)
        # An entry of the lint cache replaced by the payload is a miss, not code.
        for entry in [*(xdg / "matc").rglob("*.json"), *shared.rglob("*.json")]:
            entry.write_bytes(payload)
    assert not marker.exists()
    assert [d.code for d in api.lint(str(src), cache=True).diagnostics] == ["W402"]


def _spoiled(entry: dict, path: str, value):
    """``entry`` with the field at ``path`` (keys and indexes, '/'-separated) set to ``value``; "-" removes it."""
    entry = json.loads(json.dumps(entry))
    *parents, last = [int(k) if k.isdigit() else k for k in path.split("/")]
    at = entry
    for k in parents:
        at = at[k]
    if value == "-":
        del at[last]
    else:
        at[last] = value
    return entry


@pytest.mark.parametrize("path, value", [
    ("diags/0/c", ""), ("diags/0/c", "Z999"), ("diags/0/c", 402), ("diags/0/c", None),
    ("diags/0/m", None), ("diags/0/m", "-"), ("diags/0/extra", 1),
    ("diags/0/s/1", "2"), ("diags/0/s/2", 10.5), ("diags/0/s/1", -5), ("diags/0/s/3", True),
    ("diags/0/s", ["a.mat", 2]), ("diags/0/s", "a.mat:2:10"), ("diags/0/s/0", 7),
    ("diags/0/n", [["x", ["a.mat", 1]]]), ("diags/0/n", "x"), ("diags/0/n", [[1, None]]), ("diags/0/n", [["x"]]),
    ("diags/0/v", 7), ("diags/0/v", True), ("diags/0/v", "1"), ("diags/0/x", "bogus"), ("diags/0/x", 3), ("diags/0/x", [1]),
    ("diags/0", 5), ("diags", {}), ("diags", None), ("deps", [[]]), ("deps", [[5], []]), ("deps", [[], [[1, 2]]]),
    ("deps", [[], [["p"]]]), ("deps", "-"), ("extra", 1),
])
def test_a_cache_entry_with_any_field_off_is_a_miss(tmp_path, monkeypatch, path, value):
    """Valid JSON that matc does not write (a wrong type, an unknown code, a
    missing field) is ignored as matc-lint(1) says, never an error."""
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("MATC_NO_CACHE", raising=False)
    f = write(tmp_path / "a.mat", WARNED)
    (want,) = api.lint(str(f), isolated=True, cache=True).diagnostics
    (entry,) = entries(tmp_path / "c")
    planted = _spoiled(json.loads(entry.read_text()), "diags/0/m", "from the cache")
    entry.write_text(json.dumps(_spoiled(planted, path, value)))
    assert api.lint(str(f), isolated=True, cache=True).diagnostics == [want]
    entry.write_text(json.dumps(planted))           # the same entry, unspoiled, is read: the test reaches load
    assert api.lint(str(f), isolated=True, cache=True).diagnostics[0].message == "from the cache"


@pytest.mark.parametrize("text", ["[]", "null", '"x"', "[" * 100_000 + "]" * 100_000, '{"deps": 1e999999}'],
                         ids=["list", "null", "string", "deep", "infinite"])
def test_a_cache_entry_that_is_not_an_object_is_a_miss(tmp_path, monkeypatch, text):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    f = write(tmp_path / "a.mat", WARNED)
    (want,) = api.lint(str(f), isolated=True, cache=True).diagnostics
    (entry,) = entries(tmp_path / "c")
    entry.write_text(text)
    assert api.lint(str(f), isolated=True, cache=True).diagnostics == [want]


needs_symlinks = pytest.mark.skipif(not hasattr(os, "symlink") or sys.platform == "win32",
                                    reason="symlinks need privileges on Windows")


@needs_symlinks
def test_symlinks_planted_in_a_new_cache_directory_are_never_written_through(tmp_path, monkeypatch):
    cache, outside = tmp_path / "c", tmp_path / "outside"
    outside.mkdir()
    existing = write(outside / "existing", "keep me\n")
    cache.mkdir(mode=0o700)
    (cache / ".gitignore").symlink_to(outside / "created-through-a-dangling-link")
    (cache / "CACHEDIR.TAG").symlink_to(existing)
    monkeypatch.setenv("MATC_CACHE_DIR", str(cache))
    f = write(tmp_path / "a.mat", WARNED)
    assert [d.code for d in api.lint(str(f), isolated=True, cache=True).diagnostics] == ["W402"]
    assert sorted(p.name for p in outside.iterdir()) == ["existing"] and existing.read_text() == "keep me\n"
    assert len(entries(cache)) == 1                  # the cache works: the links are only left alone


@needs_symlinks
@pytest.mark.parametrize("target", ["dangling", "existing"])
def test_a_symlink_at_an_entrys_name_is_neither_read_nor_written_through(tmp_path, monkeypatch, target):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    f = write(tmp_path / "a.mat", WARNED)
    (want,) = api.lint(str(f), isolated=True, cache=True).diagnostics
    (entry,) = entries(tmp_path / "c")
    planted = _spoiled(json.loads(entry.read_text()), "diags/0/m", "from the cache")
    elsewhere = tmp_path / "elsewhere.json"
    if target == "existing":
        elsewhere.write_text(json.dumps(planted))
    entry.unlink()
    entry.symlink_to(elsewhere)
    assert api.lint(str(f), isolated=True, cache=True).diagnostics == [want]       # the link was not read
    assert (json.loads(elsewhere.read_text()) == planted) if target == "existing" else not elsewhere.exists()
    assert not entry.is_symlink() and json.loads(entry.read_text())["diags"][0]["m"] == want.message


@needs_symlinks
def test_an_entry_folder_that_is_a_symlink_is_no_cache(tmp_path, monkeypatch):
    cache, outside = tmp_path / "c", tmp_path / "outside"
    outside.mkdir(mode=0o700)
    cache.mkdir(mode=0o700)
    (cache / "lint-3").symlink_to(outside, target_is_directory=True)
    monkeypatch.setenv("MATC_CACHE_DIR", str(cache))
    f = write(tmp_path / "a.mat", WARNED)
    for _ in range(2):
        assert [d.code for d in api.lint(str(f), isolated=True, cache=True).diagnostics] == ["W402"]
    assert list(outside.iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "geteuid"), reason="no owners and modes here")
def test_a_cache_folder_others_may_write_to_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setenv("MATC_CACHE_DIR", str(tmp_path / "c"))
    f = write(tmp_path / "a.mat", WARNED)
    (want,) = api.lint(str(f), isolated=True, cache=True).diagnostics
    assert stat.S_IMODE((tmp_path / "c").stat().st_mode) == 0o700       # made private
    (entry,) = entries(tmp_path / "c")
    entry.write_text(json.dumps(_spoiled(json.loads(entry.read_text()), "diags/0/m", "from the cache")))
    for folder in (tmp_path / "c", tmp_path / "c" / "lint-3"):
        folder.chmod(0o777)
        assert api.lint(str(f), isolated=True, cache=True).diagnostics == [want]
        folder.chmod(0o700)
    assert api.lint(str(f), isolated=True, cache=True).diagnostics[0].message == "from the cache"


@pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="XDG_CACHE_HOME is read on other systems")
@pytest.mark.parametrize("xdg", ["rel/cache", "./x", ""])
def test_a_relative_xdg_cache_home_is_ignored(tmp_path, xdg):
    home, proj = tmp_path / "home", tmp_path / "proj"
    write(proj / "a.mat", WARNED)
    r = cli_support.matc("lint", "a.mat", text=True, cwd=proj,
                         env={"MATC_NO_CACHE": None, "MATC_CACHE_DIR": None, "HOME": str(home), "XDG_CACHE_HOME": xdg})
    assert r.returncode == 0 and "[W402]" in r.stdout, r.stderr
    assert sorted(p.name for p in proj.iterdir()) == ["a.mat"]              # nothing made in the linted tree
    assert len(entries(home / ".cache" / "matc")) == 1


def test_an_imported_file_is_parsed_once_a_run(tmp_path, monkeypatch):
    # Forty files importing common.mat: one parse of common.mat in the run
    # (the linter's shared work), and the findings those files get alone.
    import matc.frontend.incremental as incremental
    import matc.compiler as compiler
    monkeypatch.setattr(compiler, "PARALLEL_LINT_MIN_FILES", 10 ** 9)     # count in this process
    body = 'import "common.mat"\nmaterial m{i} {{ output color(front: light() * {i}) }}\n'
    for i in range(40):
        (tmp_path / f"m{i}.mat").write_text(body.format(i=i))
    parsed = []
    real_parse = incremental.parse
    monkeypatch.setattr(incremental, "parse",
                        lambda text, name="<input>": (parsed.append(name), real_parse(text, name))[1])
    together = api.lint([str(tmp_path)])
    assert sum(Path(n).name == "common.mat" for n in parsed) == 1, parsed
    alone = api.lint([str(tmp_path / "m7.mat")])
    mine = [d for d in together.diagnostics if d.span and d.span.file.endswith("m7.mat")]
    assert [(d.code, d.span.line) for d in mine] == [(d.code, d.span.line) for d in alone.diagnostics]


def test_the_warm_up_before_forking_loads_the_front_end_and_leaves_the_run_as_it_was():
    """What lint does before it forks its workers (they inherit it): the
    passes loaded, a parser built, and nothing of its small text in the run."""
    import subprocess
    import sys
    probe = ("import sys\n"
             "from matc import compiler\n"
             "from matc.frontend import parser\n"
             "from matc.system.run_state import run_scope\n"
             "with run_scope() as state:\n"
             "    compiler._warm_up()\n"
             "    kept = (state.sources, state.inputs, state.parsed_imports, state.import_texts)\n"
             "print(*[m in sys.modules for m in ('matc.frontend.lower', 'matc.passes.lint', 'matc.passes.ranges')],"
             " len(parser._IDLE) > 0, any(kept), file=sys.stderr)\n")
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert got.stderr.split()[-5:] == ["True"] * 4 + ["False"], got.stderr


def test_files_linted_in_parts_on_several_workers_come_back_in_order(tmp_path):
    """More parts than workers (taken as each worker is free): every file's
    findings are the ones it gets in this process, in the order given."""
    from matc import compiler
    files = [tmp_path / f"m{i:02}.mat" for i in range(37)]
    for i, f in enumerate(files):
        write(f, WARNED if i % 3 == 0 else CLEAN if i % 3 == 1 else WARNED.replace("m", f"mat{i}", 1))
    jobs = [compiler._Job(str(f), None) for f in files]
    alone = compiler._lint(jobs, None)
    assert sum(1 for d in alone[1] if d) >= 20          # enough findings to tell an order
    assert compiler._lint_parallel(jobs, None, None, 2) == alone
    assert compiler._lint_parallel(jobs, None, None, 3) == alone
