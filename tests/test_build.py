"""matc build on local cores: the manifest, the record, what is remade and
what is not, failures and interruption (matc-build(1))."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from cli_support import ROOT, matc
import cli_support

from matc.build.plan import build

STD = ROOT / "matc" / "data" / "stdlib_materials"

# Builds run in this process (jobs=1, -j 1) where what is made is the point, not the worker pool: a
# pool of two starts two interpreters that import matc and numpy for every build.  The pool's own path is
# test_first_build_makes_every_target_and_records_what_it_read's and the signal tests' (-j 2).
MANIFEST = """\
[build]
out = "out/{stem}/{material}_{map}_{size}.{ext}"

[[build.target]]
sources = ["materials/*.mat"]
maps = ["color"]
sizes = ["16", "8x4"]
formats = ["exr", "png"]
"""


def _library(tmp_path: Path, manifest: str = MANIFEST) -> Path:
    lib = tmp_path / "lib"
    (lib / "materials").mkdir(parents=True)
    (lib / "materials" / "shared.mat").write_text("fn tint(x) = x * rgb(0.8, 0.6, 0.4)\n")
    (lib / "materials" / "uses.mat").write_text(
        'import "shared.mat"\nmaterial uses {\n    output color(front: tint(noise(perlin, geometry("map_u"))))\n}\n')
    (lib / "materials" / "alone.mat").write_text(
        "material alone {\n    output color(front: rgb(0.1, 0.2, 0.3))\n}\n")
    (lib / "matc.toml").write_text(manifest)
    return lib


def _outputs(lib: Path) -> dict:
    return {str(p.relative_to(lib)): p.read_bytes() for p in sorted((lib / "out").rglob("*")) if p.is_file()}


def _made(res) -> list:
    return sorted(m.out for m in res.made if m.status == 0)


@pytest.mark.slow
def test_first_build_makes_every_target_and_records_what_it_read(tmp_path):
    lib = _library(tmp_path)
    res = build(str(lib / "matc.toml"), jobs=2)
    assert res.exit_status() == 0, [m.report for m in res.made]
    # shared.mat has no material: 2 materials x 2 sizes x 2 formats
    assert len(_made(res)) == 8 and not res.failed
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    entry = rec["outputs"]["out/uses/uses_color_16x16.exr"]
    assert set(entry["inputs"]) == {"materials/uses.mat", "materials/shared.mat"}
    assert entry["command"].startswith("matc bake materials/uses.mat -o out/uses/uses_color_16x16.exr")
    assert set(rec["outputs"]["out/alone/alone_color_8x4.png"]["inputs"]) == {"materials/alone.mat"}


@pytest.mark.skipif(os.name != "posix", reason="FIFOs and device nodes")
@pytest.mark.parametrize("kind, says", [("fifo", "a FIFO (named pipe), not a regular file"),
                                        ("zero", "a character device, not a regular file"),
                                        ("huge", "larger than 256 MiB, the most matc reads")])
def test_a_record_that_is_no_file_is_refused_not_waited_on(tmp_path, kind, says):
    """A FIFO with no writer, a scratch copy of /dev/zero or a 10 GB sparse file where the build's
    record is: E900 at once, through the one bounded reader, nothing built and the file left as it
    is (it was taken for an empty record, or read whole: a hang or all of memory)."""
    from robust_support import make_device, make_fifo, make_sparse, run_guarded
    lib = _library(tmp_path, MANIFEST.replace('"16", "8x4"', '"4"').replace('"exr", "png"', '"png"'))
    record = lib / "out" / ".matc-build.json"
    record.parent.mkdir()
    made = {"fifo": make_fifo, "zero": lambda p: make_device(p, "zero"),
            "huge": lambda p: make_sparse(p, 10 << 30)}[kind](record)
    if made is None:
        pytest.skip(f"cannot make a {kind} here")
    before = record.lstat()
    r = run_guarded(["build", "-j", "1"], cwd=lib, timeout=30)
    assert r.status == 2, (r.status, r.escaped, r.text)
    assert "[E900]" in r.text and says in r.text and "this build's record" in r.text, r.text
    assert os.listdir(lib / "out") == [".matc-build.json"]
    assert (record.lstat().st_mode, record.lstat().st_ino) == (before.st_mode, before.st_ino)


def test_a_built_file_is_what_matc_bake_writes(tmp_path):
    lib = _library(tmp_path)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    r = matc("bake", "materials/uses.mat", "-o", "baked.exr", "--size", "8x4", cwd=lib)
    assert r.returncode == 0, r.stderr
    assert (lib / "baked.exr").read_bytes() == (lib / "out/uses/uses_color_8x4.exr").read_bytes()


@pytest.mark.slow
def test_nothing_changed_remakes_nothing(tmp_path):
    lib = _library(tmp_path)
    build(str(lib / "matc.toml"), jobs=1)
    before = _outputs(lib)
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.made == [] and len(res.fresh) == 8 and res.exit_status() == 0
    assert _outputs(lib) == before


@pytest.mark.slow
def test_editing_an_imported_file_remakes_exactly_its_dependents(tmp_path):
    lib = _library(tmp_path)
    build(str(lib / "matc.toml"), jobs=1)
    (lib / "materials" / "shared.mat").write_text("fn tint(x) = x * rgb(0.2, 0.6, 0.4)\n")
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert sorted(t.out for t, _ in plan.planned) == sorted(
        f"out/uses/uses_color_{s}.{e}" for s in ("16x16", "8x4") for e in ("exr", "png"))
    assert {why for _, why in plan.planned} == {"materials/shared.mat changed"}
    res = build(str(lib / "matc.toml"), jobs=1)
    assert len(_made(res)) == 4 and all("/uses/" in m for m in _made(res))


@pytest.mark.slow
def test_deleting_an_imported_file_remakes_and_fails_its_dependents_only(tmp_path):
    lib = _library(tmp_path)
    build(str(lib / "matc.toml"), jobs=1)
    (lib / "materials" / "shared.mat").unlink()
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 1
    assert sorted(m.out for m in res.failed) == sorted(
        f"out/uses/uses_color_{s}.{e}" for s in ("16x16", "8x4") for e in ("exr", "png"))
    assert all("shared.mat" in m.report for m in res.failed)
    assert len(res.fresh) == 4
    # a failed target is remade next time, whatever changed
    again = build(str(lib / "matc.toml"), dry_run=True)
    assert {t.out for t, _ in again.planned} == {m.out for m in res.failed}


def test_how_an_import_resolves_is_part_of_what_is_up_to_date(tmp_path, monkeypatch):
    """A file that would now be found first for an import, or another search
    path, remakes what imported the stdlib's file: as --force would."""
    lib = _library(tmp_path, "[build]\n[[build.target]]\nsources = ['materials/std.mat']\nsizes = ['8']\n")
    (lib / "materials" / "std.mat").write_text(
        'import "common.mat"\nmaterial std {\n    output color(front: tint(noise(perlin, uv_scaled(3)), '
        'rgb(0.8, 0.6, 0.4)))\n}\n')
    monkeypatch.delenv("MATC_PATH", raising=False)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    assert build(str(lib / "matc.toml"), dry_run=True).planned == []
    (lib / "materials" / "common.mat").write_text((STD / "common.mat").read_text().replace(
        "fn uv_scaled(s) = uv() * s", "fn uv_scaled(s) = uv() * s * 2"))
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert [why for _, why in plan.planned] == ["materials/common.mat appeared"]
    (lib / "materials" / "common.mat").unlink()
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "common.mat").write_text((STD / "common.mat").read_text().replace("uv() * s", "uv() * s * 3"))
    monkeypatch.setenv("MATC_PATH", str(other))
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert [why for _, why in plan.planned] == [
        "where its imports are found changed (import-path, MATC_PATH, approx-error)"]


@pytest.mark.slow
def test_settings_and_force_remake(tmp_path):
    lib = _library(tmp_path)
    build(str(lib / "matc.toml"), jobs=1)
    (lib / "matc.toml").write_text(MANIFEST + "samples = 4\n")
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert len(plan.planned) == 8 and {w for _, w in plan.planned} == {"its settings or matc's version changed"}
    build(str(lib / "matc.toml"), jobs=1)
    assert len(build(str(lib / "matc.toml"), force=True, jobs=1).made) == 8


@pytest.mark.slow
def test_a_deleted_output_is_remade(tmp_path):
    lib = _library(tmp_path)
    build(str(lib / "matc.toml"), jobs=1)
    (lib / "out/alone/alone_color_8x4.png").unlink()
    res = build(str(lib / "matc.toml"), jobs=1)
    assert _made(res) == ["out/alone/alone_color_8x4.png"]


@pytest.mark.slow
def test_a_failing_target_does_not_stop_the_others(tmp_path):
    lib = _library(tmp_path)
    (lib / "materials" / "broken.mat").write_text("material broken {\n    output color(front: nowhere)\n}\n")
    r = matc("build", "-j", "1", cwd=lib)
    assert r.returncode == 1
    err = r.stderr.decode()
    assert "E104" in err and "8 made" in err and "failed" in err
    assert len(_outputs(lib)) == 9          # 8 images and the record
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    assert not any("broken" in k for k in rec["outputs"])


@pytest.mark.parametrize("manifest, where, says", [
    ("[build]\nout = 'x\n", "matc.toml:2:", "not valid TOML"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nsizez = ['16']\n", "matc.toml:4:1", "unknown key 'sizez'"),
    ("[build]\n[[build.target]]\nsources = ['nothing/*.mat']\n", "matc.toml:3:1", "matches no file"),
    ("[build]\nout = 'out/x.{ext}'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:", "two targets write"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nsizes = ['0x9']\n", "matc.toml:4:1", "is not W or WxH"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nsamples = 'many'\n", "matc.toml:4:1", "'samples' must be int"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nout = 'o/{colour}.png'\n", "matc.toml:4:1", "unknown fields {colour}"),
    ("[lint]\n", "matc.toml", "no [build] table"),
    # an engine's preset: one of the presets table's names, in its own normal convention
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\npreset = 'cryengine'\nformats = ['png']\n",
     "matc.toml:4:1", "'preset' is 'cryengine'; one of gltf, unreal, unity-hdrp, unity-urp, godot"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\npreset = 3\n", "matc.toml:4:1",
     "'preset' must be str"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\npreset = 'unreal'\nnormal_convention = 'opengl'\n",
     "matc.toml:5:1", "'normal_convention' is 'opengl'; preset 'unreal' writes directx normal maps"),
    # a [build] out's problem is at its own line, not at the target that uses it
    ("[build]\nout = 'o/{colour}.png'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "unknown fields {colour}"),
    ("[build]\nout = '../{material}.png'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "outside the project"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nout = 'o/../../{material}.png'\n", "matc.toml:4:1",
     "outside the project"),
    ("[build]\nrecord = '../victim.txt'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "the record would write ../victim.txt, outside the project"),
    ("[build]\nrecord = 'matc.toml'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "the record would overwrite the manifest"),
    ("[build]\nrecord = 'materials/alone.mat'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "the record would overwrite the source materials/alone.mat"),
    # fuzz config #3156 (seed 1): a NUL in 'record' was an internal ValueError
    ("[build]\nrecord = \"r\\u0000x\"\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "'record' holds the control character U+0000"),
    ("[build]\n[[build.target]]\nsources = ['materials/*.mat']\nout = \"o/\\u001b[2J{material}.png\"\n",
     "matc.toml:4:1", "'out' holds the control character U+001B"),
    # a manifest nobody reviewed read (and echoed, in E100) /etc/passwd; an 'out' with no image extension failed late
    ("[build]\n[[build.target]]\nsources = ['../../../../../../etc/pass*']\n", "matc.toml:3:1", "reaches outside the project"),
    ("[build]\n[[build.target]]\nsources = ['/etc/passwd']\n", "matc.toml:3:1", "reaches outside the project"),
    ("[build]\nout = 'o/{material}_{map}'\n[[build.target]]\nsources = ['materials/*.mat']\n", "matc.toml:2:1",
     "'out' must end in .{ext} or one of .exr"),
])
def test_a_bad_manifest_is_e930_with_its_place_and_exit_2(tmp_path, manifest, where, says):
    lib = _library(tmp_path, manifest)
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E930" in err and where in err and says in err, err
    assert not (lib / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib"]       # nothing beside the project either


def _escaping_library(tmp_path: Path, **fields) -> tuple[Path, Path]:
    """A project a/b/proj whose manifest sets ``fields`` of [build], and a
    folder outside it, holding a file a bad manifest would overwrite."""
    lib = _library(tmp_path / "a" / "b", "[build]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in fields.items())
                   + "[[build.target]]\nsources = ['materials/alone.mat']\nsizes = ['4']\nformats = ['png']\n")
    outside = tmp_path / "etc"
    outside.mkdir()
    (outside / "victim.txt").write_text("precious\n")
    return lib, outside


@pytest.mark.parametrize("fields", [
    {"out": "../../../etc/x_{material}.png"},
    {"out": "ABS/x_{material}.png"},                      # an absolute path
    {"out": "link/x_{material}.png"},                     # through a link out of the project
    {"out": "o/{material}.png", "record": "../../../etc/victim.txt"},
    {"out": "o/{material}.png", "record": "ABS/victim.txt"},
])
def test_outputs_and_the_record_stay_inside_the_project(tmp_path, fields):
    lib, outside = _escaping_library(tmp_path, **{k: v.replace("ABS", str(tmp_path / "etc"))
                                                  for k, v in fields.items()})
    (lib / "link").symlink_to(outside, target_is_directory=True)
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E930" in err and "outside the project" in err and "matc.toml:" in err, err
    assert sorted(p.name for p in outside.iterdir()) == ["victim.txt"]
    assert (outside / "victim.txt").read_text() == "precious\n"
    assert not (lib / "o").exists()
    # named on the command line, the folder may take them
    r = matc("build", "-j", "1", "--allow-output-dir", str(outside), cwd=lib)
    assert r.returncode == 0, r.stderr
    assert "x_alone.png" in {p.name for p in outside.iterdir()} or (lib / "o" / "alone.png").is_file()


def test_two_outputs_that_are_one_file_through_a_link_are_refused(tmp_path):
    lib = _library(tmp_path, "[build]\n[[build.target]]\nsources = ['materials/alone.mat']\nsizes = ['4']\n"
                             "formats = ['png']\nout = 'build/{material}.png'\n"
                             "[[build.target]]\nsources = ['materials/alone.mat']\nsizes = ['4']\n"
                             "formats = ['png']\nout = 'alias/{material}.png'\n")
    (lib / "build").mkdir()
    (lib / "alias").symlink_to("build", target_is_directory=True)
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E930" in err and "two targets write alias/alone.png" in err, err
    assert "matc.toml:11:1" in err and "through a link as build/alone.png" in err, err
    assert list((lib / "build").iterdir()) == []


def test_sources_are_named_as_the_manifest_names_them(tmp_path):
    lib = _library(tmp_path, "[build]\n[[build.target]]\nsources = ['broken.mat']\nmaterials = ['broken']\n"
                             "sizes = ['4']\n")
    (lib / "broken.mat").write_text("material broken {\n    output color(front: nowhere)\n}\n")
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 1 and "\nbroken.mat:2:" in "\n" + err and "./broken.mat" not in err, err


@pytest.mark.slow
def test_pyproject_tool_matc_build(tmp_path):
    lib = _library(tmp_path)
    text = (lib / "matc.toml").read_text().replace("[build]", "[tool.matc.build]").replace(
        "[[build.target]]", "[[tool.matc.build.target]]")
    (lib / "matc.toml").unlink()
    (lib / "pyproject.toml").write_text("[project]\nname = 'x'\n" + text)
    r = matc("build", "-j", "1", "pyproject.toml", "-q", cwd=lib)
    assert r.returncode == 0, r.stderr
    assert len(_outputs(lib)) == 9


def test_dry_run_lists_and_makes_nothing(tmp_path):
    lib = _library(tmp_path)
    r = matc("build", "--dry-run", cwd=lib)
    assert r.returncode == 0
    assert r.stdout.decode().count("never built") == 8
    assert not (lib / "out").exists()


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("signame, group", [
    ("SIGINT", True),           # as a terminal's Ctrl-C: the whole process group
    ("SIGTERM", False),         # kill PID: the build's own process only
    ("SIGHUP", False),
    ("SIGKILL", False),         # no clean-up in the build: its workers notice and end
])
@pytest.mark.slow
def test_a_signal_leaves_no_partial_file_a_consistent_record_and_no_process(tmp_path, signame, group):
    signum = getattr(signal, signame)
    lib = _library(tmp_path, MANIFEST.replace('sizes = ["16", "8x4"]', 'sizes = ["512", "384", "256"]')
                   .replace('formats = ["exr", "png"]', 'formats = ["exr"]\nsamples = 16'))
    p = cli_support.start("build", "-j", "2", cwd=lib, stdout=None, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((lib / "out").rglob("*.exr")):
        time.sleep(0.05)
    if group:
        os.killpg(p.pid, signum)
    else:
        os.kill(p.pid, signum)
    _, err = p.communicate(timeout=120)
    if signame != "SIGKILL":
        assert p.returncode == 128 + signum, err.decode()
        assert f"interrupted by {signame}" in err.decode()
    # no worker (nor the forkserver) outlives the build, or goes on baking
    made_then = sorted((lib / "out").rglob("*"))
    for _ in range(100):
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail("a process of the build outlived it")
    if signame != "SIGKILL":     # (killed outright, a worker still removes its temporary file)
        assert sorted((lib / "out").rglob("*")) == made_then
    left = [f.name for f in (lib / "out").rglob("*") if "matc-tmp" in f.name]
    assert left == []
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    from matc.build.record import file_hash
    for out in rec["outputs"]:
        assert (lib / out).is_file()
    made = {str(f.relative_to(lib)) for f in (lib / "out").rglob("*.exr")}
    assert set(rec["outputs"]) <= made
    if signame != "SIGINT":
        return                  # (the rest holds alike, and takes the longest)
    # the next build makes exactly what is missing or unrecorded
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0 and len(res.made) + len(res.fresh) == 6
    assert all(file_hash(str(lib / f)) != "missing" for f in rec["outputs"])


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="POSIX signals")
@pytest.mark.slow
def test_a_build_killed_outright_leaves_no_output_the_record_calls_fresh(tmp_path):
    """Build; edit a source; kill the next build once it replaced an output;
    revert the source: the next build remakes what the killed one replaced."""
    lib = _library(tmp_path, MANIFEST.replace('sizes = ["16", "8x4"]', 'sizes = ["192", "128"]')
                   .replace('formats = ["exr", "png"]', 'formats = ["exr", "png"]\nsamples = 16'))
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    before = _outputs(lib)
    src = lib / "materials" / "uses.mat"
    original = src.read_text()
    src.write_text(original.replace("tint(noise", "tint(0.5 * noise"))
    p = cli_support.start("build", "-j", "1", "-q", cwd=lib, stdout=None, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    uses = [k for k in before if "/uses/" in k]
    while time.monotonic() < deadline and p.poll() is None and \
            all((lib / k).read_bytes() == before[k] for k in uses):
        time.sleep(0.005)
    p.kill()
    assert p.wait(30) == -signal.SIGKILL, "the build ended before an output was replaced"
    src.write_text(original)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    assert _outputs(lib) == before


def test_lint_reads_a_matc_toml_that_holds_a_build_manifest(tmp_path):
    """One matc.toml holds lint's settings and the [build] table side by side."""
    lib = _library(tmp_path, 'ignore = ["W401"]\n' + MANIFEST)
    r = matc("lint", "materials", cwd=lib)
    assert r.returncode == 0, r.stderr
    assert build(str(lib / "matc.toml"), dry_run=True).planned


def test_the_recorded_command_writes_the_same_bytes(tmp_path):
    """What the record says made an output, run by hand, makes it again."""
    import shlex
    lib = _library(tmp_path, MANIFEST.replace('formats = ["exr", "png"]', 'formats = ["exr"]\nsamples = 4\nformat = "float"'))
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    entry = rec["outputs"]["out/uses/uses_color_8x4.exr"]
    argv = shlex.split(entry["command"])
    assert argv[:2] == ["matc", "bake"] and "--pixel-type" in argv and "--label" in argv
    argv[argv.index("-o") + 1] = "again.exr"
    r = matc(*argv[1:], cwd=lib)
    assert r.returncode == 0, r.stderr
    assert (lib / "again.exr").read_bytes() == (lib / "out/uses/uses_color_8x4.exr").read_bytes()


# --------------------------------------------------------------------------- targets of every kind matc bake makes

SETS = """\
[build]
out = "out/{stem}/{material}_{map}_{size}.{ext}"

[[build.target]]                    # maps only a set defines, one file each
sources = ["materials/bumpy.mat", "materials/ridged.mat"]
maps = ["albedo", "normal", "height"]
sizes = ["8"]
formats = ["png"]
samples = 1

[[build.target]]                    # a texture set: one evaluation, a file per map
sources = ["materials/bumpy.mat", "materials/ridged.mat"]
set = true
maps = ["albedo", "normal", "height", "color"]
out = "sets/{material}/{map}.{ext}"
sizes = ["8"]
samples = 1

[[build.target]]                    # glTF: the maps it is made of, and the asset
sources = ["materials/*.mat"]
gltf = "pkg/{material}.gltf"
out = "pkg/{material}_{map}.{ext}"
sizes = ["8"]
samples = 1

[[build.target]]
sources = ["materials/*.mat"]
mtlx = "mtlx/{material}.mtlx"
out = "mtlx/{material}_{map}.{ext}"
sizes = ["8"]
samples = 1
normal_convention = "opengl"
"""


def _set_library(tmp_path: Path, manifest: str = SETS) -> Path:
    lib = tmp_path / "lib"
    (lib / "materials").mkdir(parents=True)
    (lib / "materials" / "shared.mat").write_text("fn tint(x) = x * rgb(0.8, 0.6, 0.4)\n")
    (lib / "materials" / "bumpy.mat").write_text(
        'material bumpy {\n    output color(front: noise(perlin, geometry("map_u")) * rgb(0.8, 0.6, 0.4))\n'
        '    output displacement(front: noise(perlin, geometry("map_v")) * 0.02)\n}\n')
    (lib / "materials" / "ridged.mat").write_text(
        'import "shared.mat"\nmaterial ridged {\n    output color(front: tint(noise(perlin, geometry("map_v"))))\n'
        '    output displacement(front: noise(perlin, geometry("map_u")) * 0.05)\n}\n')
    (lib / "materials" / "flat.mat").write_text("material flat {\n    output color(front: rgb(0.1, 0.2, 0.3))\n}\n")
    (lib / "matc.toml").write_text(manifest)
    return lib


def _files(lib: Path, *folders) -> dict:
    return {str(p.relative_to(lib)): p.read_bytes() for d in folders for p in sorted((lib / d).rglob("*"))
            if p.is_file()}


MAP_FILES = [f"out/{m}/{m}_{k}_8x8.png" for m in ("bumpy", "ridged") for k in ("albedo", "normal", "height")]
SET_FILES = [f"sets/{m}/{k}.exr" for m in ("bumpy", "ridged") for k in ("albedo", "normal", "height", "color")]
GLTF_FILES = ([f"pkg/{m}.gltf" for m in ("bumpy", "flat", "ridged")] + ["pkg/flat_albedo.png"]
              + [f"pkg/{m}_{k}.png" for m in ("bumpy", "ridged") for k in ("albedo", "normal")])
MTLX_FILES = ([f"mtlx/{m}.mtlx" for m in ("bumpy", "flat", "ridged")] + ["mtlx/flat_albedo.exr"]
              + [f"mtlx/{m}_{k}.exr" for m in ("bumpy", "ridged") for k in ("albedo", "normal", "height")])


def test_maps_sets_and_packages_are_targets_made_incrementally(tmp_path):
    """albedo, normal and height (E701 before: a target took only output
    labels), a texture set, glTF and MaterialX packages: built, then skipped,
    then remade exactly where an input changed."""
    lib = _set_library(tmp_path)
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0, [m.report for m in res.made]
    # a target per single map, per set, per package (the maps it is made of with it)
    assert len(res.made) == 6 + 2 + 3 + 3
    assert sorted(_files(lib, "out", "sets", "pkg", "mtlx")) == sorted(
        [*MAP_FILES, *SET_FILES, *GLTF_FILES, *MTLX_FILES, "out/.matc-build.json"])
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    entry = rec["outputs"]["pkg/bumpy.gltf"]
    assert entry["outputs"] == ["pkg/bumpy.gltf", "pkg/bumpy_albedo.png", "pkg/bumpy_normal.png"]
    assert entry["command"] == ("matc bake materials/bumpy.mat -o 'pkg/bumpy_{map}.png' --map albedo --map normal "
                                "--gltf pkg/bumpy.gltf --size 8x8 --material bumpy --samples 1")
    assert set(rec["outputs"]["sets/ridged/albedo.exr"]["inputs"]) == {"materials/ridged.mat",
                                                                        "materials/shared.mat"}
    before = _files(lib, "out", "sets", "pkg", "mtlx")
    again = build(str(lib / "matc.toml"), jobs=1)
    assert again.made == [] and len(again.fresh) == 14 and _files(lib, "out", "sets", "pkg", "mtlx") == before
    # what ridged imports changed: its 3 maps, its set and its 2 packages, nothing else
    (lib / "materials" / "shared.mat").write_text("fn tint(x) = x * rgb(0.2, 0.6, 0.4)\n")
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0 and len(res.fresh) == 8
    assert sorted(m.out for m in res.made) == sorted(
        [*(f"out/ridged/ridged_{k}_8x8.png" for k in ("albedo", "normal", "height")), "sets/ridged/albedo.exr",
         "pkg/ridged.gltf", "mtlx/ridged.mtlx"])
    changed = {k for k, v in _files(lib, "out", "sets", "pkg", "mtlx").items() if before[k] != v} - {
        "out/.matc-build.json"}
    assert changed and all("ridged" in k for k in changed)
    # the material itself changed: exactly its 6 targets
    (lib / "materials" / "bumpy.mat").write_text((lib / "materials" / "bumpy.mat").read_text().replace("0.02", "0.03"))
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert sorted(t.out for t, _ in plan.planned) == sorted(
        [*(f"out/bumpy/bumpy_{k}_8x8.png" for k in ("albedo", "normal", "height")), "sets/bumpy/albedo.exr",
         "pkg/bumpy.gltf", "mtlx/bumpy.mtlx"])
    assert {why for _, why in plan.planned} == {"materials/bumpy.mat changed"}
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    # a file of a set that went missing remakes the set
    (lib / "mtlx" / "flat_albedo.exr").unlink()
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert [(t.out, why) for t, why in plan.planned] == [
        ("mtlx/flat.mtlx", "its output mtlx/flat_albedo.exr is missing")]


@pytest.mark.slow
def test_a_built_set_and_package_are_what_their_recorded_matc_bake_writes(tmp_path):
    import shlex
    lib = _set_library(tmp_path)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    by_hand = _set_library(tmp_path / "by_hand")
    for key in ("sets/bumpy/albedo.exr", "pkg/ridged.gltf", "mtlx/bumpy.mtlx", "out/bumpy/bumpy_normal_8x8.png"):
        entry = rec["outputs"][key]
        for path in entry["outputs"]:
            (by_hand / path).parent.mkdir(parents=True, exist_ok=True)
        r = matc(*shlex.split(entry["command"])[1:], cwd=by_hand)
        assert r.returncode == 0, r.stderr
        for path in entry["outputs"]:
            assert (by_hand / path).read_bytes() == (lib / path).read_bytes(), path


def test_built_packages_validate(tmp_path):
    """The MaterialX documents pass MaterialX's validate(); the glTF assets the
    Khronos validator (where node and gltf-validator are installed)."""
    from test_packages import _validated
    lib = _set_library(tmp_path)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    for name in ("bumpy", "flat"):
        doc, (ok, message) = _validated(lib / "mtlx" / f"{name}.mtlx")
        assert ok, message
    text = (lib / "mtlx" / "bumpy.mtlx").read_text()
    assert all(f"bumpy_{k}.exr" in text for k in ("albedo", "normal", "height"))


def test_what_a_package_refuses_in_a_build_names_the_manifest_key(tmp_path):
    """The package's own refusal (a DirectX normal map in a MaterialX document) as the manifest says
    it ('mtlx'), not as matc bake's option (--mtlx) would."""
    lib = _set_library(tmp_path, SETS.split("[[build.target]]")[0] + (
        '[[build.target]]\nsources = ["materials/bumpy.mat"]\nmtlx = "mtlx/{material}.mtlx"\n'
        'out = "mtlx/{material}_{map}.{ext}"\nsizes = ["4"]\nsamples = 1\nnormal_convention = "directx"\n'))
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 1 and [m.out for m in res.failed] == ["mtlx/bumpy.mtlx"], res
    said = res.failed[0].report
    assert "error: 'mtlx': the package reads OpenGL (+Y) normal maps" in said and "--mtlx" not in said, said
    assert not (lib / "mtlx" / "bumpy.mtlx").exists()


@pytest.mark.node
def test_built_gltf_packages_pass_the_khronos_validator(tmp_path):
    from test_packages import _clean, _validator_report
    lib = _set_library(tmp_path)
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    for name in ("bumpy", "flat"):
        _clean(_validator_report(lib / "pkg" / f"{name}.gltf"))


@pytest.mark.parametrize("extra, says", [
    # a set's map over a single map's file
    ('[[build.target]]\nsources = ["materials/bumpy.mat"]\nmaps = ["albedo"]\nout = "sets/{material}/{map}.exr"\n'
     'sizes = ["8"]\n', "two targets write sets/bumpy/albedo.exr"),
    # a package over a map of another target
    ('[[build.target]]\nsources = ["materials/flat.mat"]\nmtlx = "pkg/{material}.gltf"\nout = "m/{map}.exr"\n',
     "'mtlx' must name a .mtlx file"),
    # a package's map over another target's map (a map's out that names no image is refused before: E930)
    ('[[build.target]]\nsources = ["materials/bumpy.mat"]\nmtlx = "pkg/bumpy.mtlx"\nout = "m/{map}.exr"\n'
     '[[build.target]]\nsources = ["materials/bumpy.mat"]\nmaps = ["normal"]\n'
     'out = "m/normal.exr"\n', "two targets write m/normal.exr"),
    ('[[build.target]]\nsources = ["materials/bumpy.mat"]\nmaps = ["normal"]\nout = "pkg/bumpy_normal.mtlx"\n',
     "'out' must end in .{ext} or one of"),
    # a set whose maps would share one file
    ('[[build.target]]\nsources = ["materials/bumpy.mat"]\nset = true\nmaps = ["albedo", "normal"]\n'
     'out = "one/{material}.png"\n', "two targets write one/bumpy.png"),
])
def test_two_targets_writing_one_file_are_refused_before_anything_is_written(tmp_path, extra, says):
    lib = _set_library(tmp_path, SETS + extra)
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E930" in err and says in err and "matc.toml:" in err, err
    assert sorted(p.name for p in lib.iterdir()) == ["matc.toml", "materials"]


@pytest.mark.parametrize("fields, says", [
    ({"gltf": "../../escaped/{material}.gltf"}, "outside the project"),
    ({"mtlx": "ABS/{material}.mtlx"}, "outside the project"),
    ({"mtlx": "link/{material}.mtlx"}, "outside the project"),
    ({"gltf": "p/{material}.gltf", "out": "link/{material}_{map}.{ext}"}, "outside the project"),
    ({"gltf": "p/{material}.gltf", "formats": ["exr"]}, "a glTF package's images are PNG"),
    ({"gltf": "p/{material}_{map}.gltf"}, "may not hold {map}"),
    ({"mtlx": "p/{colour}.mtlx"}, "'mtlx' has unknown fields {colour}"),
    ({"set": "yes"}, "'set' must be true or false"),
    ({"set": True, "shrink_constant": True}, "'shrink_constant' writes a single map"),
    ({"maps": ["normal"], "normal_convention": "up"}, "'normal_convention' is 'up'; one of opengl, directx"),
])
def test_a_bad_set_or_package_target_is_e930_and_writes_nothing(tmp_path, fields, says):
    outside = tmp_path / "escaped"
    outside.mkdir()
    target = {"sources": ["materials/bumpy.mat"], "sizes": ["4"], **fields}
    text = "[build]\n[[build.target]]\n" + "".join(
        f"{k} = {json.dumps(v).replace('ABS', str(outside))}\n" for k, v in target.items())
    lib = _set_library(tmp_path / "a", text)
    (lib / "link").symlink_to(outside, target_is_directory=True)
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E930" in err and says in err and "matc.toml:" in err, err
    assert list(outside.iterdir()) == [] and sorted(p.name for p in lib.iterdir()) == ["link", "matc.toml",
                                                                                          "materials"]


def test_outputs_that_are_one_file_by_a_hard_link_are_refused_by_the_output_guard(tmp_path):
    """Two names of one file: not the same path even with links resolved, so
    the one output guard of the run (atomic.guard_outputs) refuses them."""
    lib = _set_library(tmp_path, "[build]\n[[build.target]]\nsources = ['materials/bumpy.mat']\n"
                                 "gltf = 'pkg/{material}.gltf'\nout = 'pkg/{material}_{map}.{ext}'\nsizes = ['4']\n"
                                 "[[build.target]]\nsources = ['materials/flat.mat']\nout = 'other/{material}.png'\n"
                                 "sizes = ['4']\n")
    (lib / "pkg").mkdir()
    (lib / "other").mkdir()
    (lib / "pkg" / "bumpy_normal.png").write_bytes(b"old")
    os.link(lib / "pkg" / "bumpy_normal.png", lib / "other" / "flat.png")
    r = matc("build", cwd=lib)
    err = r.stderr.decode()
    assert r.returncode == 2 and "E900" in err and "same file as" in err, err
    assert (lib / "pkg" / "bumpy_normal.png").read_bytes() == b"old"
    assert sorted(p.name for p in (lib / "pkg").iterdir()) == ["bumpy_normal.png"]


def test_a_preset_target_makes_the_engines_files_and_is_incremental(tmp_path):
    """preset = "unreal": its maps under its file names (matc bake --preset's), DirectX normals;
    up to date on a second build, remade when the preset changes."""
    lib = tmp_path / "lib"
    (lib / "materials").mkdir(parents=True)
    (lib / "materials" / "bumpy.mat").write_text(
        'material bumpy {\n    n = noise(perlin, geometry("map_u", "map_v", "") * 4)\n'
        '    output color(front: mix(n * light(), reflection(falloff: 0.3), 0.5))\n'
        '    output displacement(front: n * 0.01)\n}\n')
    manifest = ('[build]\n[[build.target]]\nsources = ["materials/bumpy.mat"]\npreset = "{}"\nsizes = ["4"]\n'
                'formats = ["png"]\nsamples = 1\nout = "out/T_{{material}}_{{map}}.{{ext}}"\n')
    (lib / "matc.toml").write_text(manifest.format("unreal"))
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0, [m.report for m in res.made]
    made = sorted(p.name for p in (lib / "out").glob("*.png"))
    assert made == ["T_bumpy_BC.png", "T_bumpy_H.png", "T_bumpy_N.png", "T_bumpy_ORM.png"]
    direct = tmp_path / "direct"
    direct.mkdir()
    r = matc("bake", str(lib / "materials" / "bumpy.mat"), "--preset", "unreal", "--size", "4", "--samples", "1",
             "-o", str(direct / "T_{material}_{map}.png"))
    assert r.returncode == 0, r.stderr
    for name in made:       # what matc bake --preset unreal writes, pixel for pixel
        import OpenImageIO as oiio
        a, b = (oiio.ImageBuf(str(d / name)) for d in (lib / "out", direct))
        assert oiio.ImageBufAlgo.compare(a, b, 0, 0).maxerror == 0, name
    assert build(str(lib / "matc.toml"), dry_run=True).planned == []
    (lib / "matc.toml").write_text(manifest.format("godot"))
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0 and len(res.made) == 1
    assert {"T_bumpy_albedo.png", "T_bumpy_orm.png", "T_bumpy_normal.png", "T_bumpy_heightmap.png"} <= {
        p.name for p in (lib / "out").glob("*.png")}


def test_derived_maps_are_set_targets_and_glossy_packages_hold_them(tmp_path):
    """metallic and orm name maps only a set makes (matc.run.maps.DEFINED_MAPS),
    not output labels; a package of a material that reflects is made of the
    physically based maps (matc-bake(1), PACKAGES)."""
    lib = tmp_path / "lib"
    (lib / "materials").mkdir(parents=True)
    (lib / "materials" / "gloss.mat").write_text(
        "material gloss { output color(front: mix(rgb(0.5, 0.5, 0.5) * light(), reflection(falloff: 0.2), 0.5)) }\n")
    (lib / "matc.toml").write_text('[build]\nout = "out/{material}_{map}.{ext}"\n\n[[build.target]]\n'
                                   'sources = ["materials/gloss.mat"]\nmaps = ["metallic", "orm"]\nsizes = ["4"]\n'
                                   'formats = ["png"]\nsamples = 1\n\n[[build.target]]\n'
                                   'sources = ["materials/gloss.mat"]\ngltf = "pkg/{material}.gltf"\n'
                                   'out = "pkg/{material}_{map}.{ext}"\nsizes = ["4"]\nsamples = 1\n')
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0, [m.report for m in res.made]
    assert sorted(p.name for p in (lib / "out").glob("*.png")) == ["gloss_metallic.png", "gloss_orm.png"]
    assert sorted(p.name for p in (lib / "pkg").iterdir()) == [
        "gloss.gltf", "gloss_base_color.png", "gloss_orm.png", "gloss_specular.png"]


def test_a_set_target_records_the_bitmaps_its_material_ships(tmp_path):
    """A texture set's shipped bitmaps are inputs of its files as a single
    bake's are (the run layer's BakedSet says which; the build does not read
    the source a second time to find them)."""
    import numpy as np
    import OpenImageIO as oiio
    lib = tmp_path / "lib"
    (lib / "materials" / "bitmaps").mkdir(parents=True)
    oiio.ImageBuf(np.full((2, 2, 3), 0.5, dtype=np.float32)).write(str(lib / "materials" / "bitmaps" / "4.exr"))
    (lib / "materials" / "t.mat").write_text('material t { output color(texture(4, geometry("map_u", "map_v"))) }\n')
    (lib / "matc.toml").write_text('[build]\nout = "out/{material}_{map}.{ext}"\n\n[[build.target]]\n'
                                   'sources = ["materials/t.mat"]\nset = true\nmaps = ["color", "albedo"]\n'
                                   'sizes = ["4"]\nsamples = 1\n')
    res = build(str(lib / "matc.toml"), jobs=1)
    assert res.exit_status() == 0, [m.report for m in res.made]
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    assert {tuple(sorted(e["inputs"])) for e in rec["outputs"].values()} == {
        ("materials/bitmaps/4.exr", "materials/t.mat")}
    oiio.ImageBuf(np.full((2, 2, 3), 0.25, dtype=np.float32)).write(str(lib / "materials" / "bitmaps" / "4.exr"))
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert {why for _, why in plan.planned} == {"materials/bitmaps/4.exr changed"}
