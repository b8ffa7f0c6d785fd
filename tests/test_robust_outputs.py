"""Outputs at the edges: never over an input, the right thing for every kind
of target (regular file, symlink, character device, FIFO, directory, block
device, socket), the mode and owner kept, temporary files that are obviously
matc's and never left behind, broken standard streams and names that are
not UTF-8.  Runs are in-process but for those about the process (standard
streams, hangs, the environment at start-up); device nodes are scratch
nodes in tmp_path (CI runs as root), never the real /dev ones."""
from __future__ import annotations

import os
import shlex
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import cli_support
import robust_support as rs

ROOT = Path(__file__).resolve().parent.parent
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
RED = "material red { output color(front: rgb(1, 0, 0)) }\n"
UGLY = "material   red {output color(front: rgb(1,0,0))}\n"       # fmt would change it
POSIX = pytest.mark.skipif(os.name != "posix", reason="POSIX file kinds")


#: What a process reads once, at start-up: the streams' encoding is set
#: before main.  (TMPDIR is not: cli_support.matc makes tempfile read it again.)
START_UP_ENV = ("PYTHONIOENCODING",)


def matc(*args, cwd, stdout=None, env_extra=None, timeout=None, input=None):
    """``matc ARGS`` in-process, except where the test is about the process:
    a hang to catch (``timeout``: a FIFO nobody reads), a standard output of
    its own (``stdout``), an environment read at start-up (START_UP_ENV)."""
    env = env_extra or {}
    if timeout is not None or stdout is not None or set(env) & set(START_UP_ENV):
        r = cli_support.process(*args, cwd=cwd, env=env, timeout=timeout or 180, input=input,
                                stdout=subprocess.PIPE if stdout is None else stdout)
    else:
        r = cli_support.matc(*args, cwd=cwd, env=env, input=input)
    assert b"internal error" not in r.stderr, r.stderr
    assert b"Exception ignored" not in r.stderr, r.stderr
    return r


def shell(cmd: str, cwd, timeout=180):
    """``python -m matc CMD`` under /bin/sh, for redirections such as ``>&-``."""
    r = cli_support.process(program=("/bin/sh", "-c", f"exec {shlex.quote(sys.executable)} -m matc {cmd}"),
                            cwd=cwd, timeout=timeout)
    assert b"internal error" not in r.stderr, r.stderr
    assert b"Exception ignored" not in r.stderr, r.stderr
    return r


def one_e900(r, name: str) -> str:
    text = r.stderr.decode("utf-8", "replace")
    lines = [l for l in text.splitlines() if "[E900]" in l]
    assert len(lines) == 1 and name in lines[0], text
    return lines[0]


def leftovers(*dirs) -> list[str]:
    return [p.name for d in dirs for p in Path(d).iterdir() if ".matc-tmp-" in p.name]


@pytest.fixture
def red(tmp_path) -> Path:
    p = tmp_path / "red.mat"
    p.write_text(RED, encoding="utf-8")
    return p


def scratch_node(path: Path, kind: int, major: int, minor: int) -> Path:
    try:
        os.mknod(path, kind | 0o666, os.makedev(major, minor))
    except (PermissionError, AttributeError, OSError) as e:
        pytest.skip(f"cannot make a device node here: {e}")
    return path


# --------------------------------------------------------------------------- never over an input


@pytest.mark.parametrize("how", ["same", "hardlink", "symlink"])
@pytest.mark.parametrize("command", ["lint", "compile", "import"])
def test_an_output_is_never_an_input(tmp_path, red, command, how):
    src = red
    if command == "import":
        src = tmp_path / "red.json"
        assert matc("compile", "-t", "json", "-o", src, red, cwd=tmp_path).returncode == 0
    out = src
    if how == "hardlink":
        out = tmp_path / "link"
        os.link(src, out)
    elif how == "symlink":
        out = tmp_path / "sym"
        out.symlink_to(src.name)
    before = src.read_bytes()
    args = [command, src, "-o", out] if command != "compile" else ["compile", "-t", "json", src, "-o", out]
    r = matc(*args, cwd=tmp_path)
    assert r.returncode == 2
    assert "an input of this run" in one_e900(r, out.name)
    assert src.read_bytes() == before
    assert how != "symlink" or out.is_symlink()


def test_an_imported_file_is_an_input_too(tmp_path):
    lib = tmp_path / "lib.mat"
    lib.write_text("fn half(x) = x * 0.5\n", encoding="utf-8")
    main = tmp_path / "main.mat"
    main.write_text('import "lib.mat"\nmaterial m { output color(front: half(rgb(1, 1, 1))) }\n', encoding="utf-8")
    before = lib.read_bytes()
    r = matc("compile", "-t", "json", main, "-o", lib, cwd=tmp_path)
    assert r.returncode == 2 and "an input of this run" in one_e900(r, "lib.mat")
    assert lib.read_bytes() == before


def test_two_outputs_that_are_one_file_are_refused(tmp_path, red):
    out = tmp_path / "both.glsl"
    out.write_text("old", encoding="utf-8")
    r = matc("compile", "-t", "glsl", red, "-o", out, "--interface-out", out, cwd=tmp_path)
    assert r.returncode == 2 and "another output" in one_e900(r, "both.glsl")
    assert out.read_text(encoding="utf-8") == "old"


def test_two_outputs_that_a_dangling_link_makes_one_are_refused_naming_both(tmp_path, red):
    (tmp_path / "iface.json").symlink_to("new.glsl")          # neither exists yet
    r = matc("compile", "-t", "glsl", red, "-o", "new.glsl", "--interface-out", "iface.json", cwd=tmp_path)
    assert r.returncode == 2
    assert "iface.json: it is the same file as new.glsl once symbolic links are followed" in \
        one_e900(r, "iface.json")
    assert sorted(os.listdir(tmp_path)) == ["iface.json", "red.mat"]


@pytest.mark.parametrize("command", ["bake", "preview"])
def test_bake_and_preview_never_write_over_a_bitmap_scene_or_environment(tmp_path, red, command):
    image = tmp_path / "image.png"
    assert matc(command, red, "-o", image, "--size", "8", cwd=tmp_path).returncode == 0
    before = image.read_bytes()
    for extra in (["--bitmap", f"4={image}"], ["--environment", f"image:{image}"]):
        r = matc(command, red, "-o", image, "--size", "8", *extra, cwd=tmp_path)
        assert r.returncode == 2 and "an input of this run" in one_e900(r, "image.png")
        assert image.read_bytes() == before
    r = matc(command, image, "-o", image, "--size", "8", cwd=tmp_path)     # the input itself
    assert r.returncode == 2 and image.read_bytes() == before


def test_fmt_still_rewrites_its_files_in_place_through_a_symlink_keeping_the_mode(tmp_path):
    real = tmp_path / "real.mat"
    real.write_text(UGLY, encoding="utf-8")
    real.chmod(0o600)
    link = tmp_path / "link.mat"
    link.symlink_to("real.mat")
    r = matc("fmt", link, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and real.read_text(encoding="utf-8") != UGLY
    assert stat.S_IMODE(real.stat().st_mode) == 0o600


@POSIX
def test_fmt_does_not_rewrite_a_fifo_in_place(tmp_path):
    # fmt reads a pipe with --check or --diff only: in place, a FIFO is
    # refused without being opened (no wait for a writer) and stays a FIFO.
    fifo = tmp_path / "in.mat"
    os.mkfifo(fifo)
    r = matc("fmt", fifo, cwd=tmp_path, timeout=60)
    text = r.stderr.decode("utf-8", "replace")
    assert r.returncode == 2 and "[E112]" in text and "not a regular file" in text, text
    assert "--check and --diff read a pipe" in text
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


# --------------------------------------------------------------------------- regular files and symlinks


def test_an_existing_output_keeps_its_mode(tmp_path, red):
    out = tmp_path / "o.json"
    out.write_text("old", encoding="utf-8")
    out.chmod(0o600)
    assert matc("compile", "-t", "json", red, "-o", out, cwd=tmp_path).returncode == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600 and out.read_text(encoding="utf-8") != "old"
    out.chmod(0o640)
    assert matc("bake", red, "-o", tmp_path / "b.png", "--size", "4", cwd=tmp_path).returncode == 0
    png = tmp_path / "b.png"
    png.chmod(0o604)
    assert matc("bake", red, "-o", png, "--size", "4", cwd=tmp_path).returncode == 0
    assert stat.S_IMODE(png.stat().st_mode) == 0o604


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="chown needs root")
def test_an_existing_output_keeps_its_owner_and_group(tmp_path, red):
    out = tmp_path / "o.json"
    out.write_text("old", encoding="utf-8")
    os.chown(out, 12345, 23456)
    assert matc("compile", "-t", "json", red, "-o", out, cwd=tmp_path).returncode == 0
    st = out.stat()
    assert (st.st_uid, st.st_gid) == (12345, 23456)


def test_a_symlink_to_a_file_stays_a_symlink_and_its_target_is_replaced(tmp_path, red):
    (tmp_path / "sub").mkdir()
    target = tmp_path / "sub" / "target.json"
    target.write_text("old", encoding="utf-8")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "sub" / "new.json")
    for out in (link, dangling):
        assert matc("compile", "-t", "json", red, "-o", out, cwd=tmp_path).returncode == 0
        assert out.is_symlink() and out.read_text(encoding="utf-8").startswith("{")
    assert leftovers(tmp_path, tmp_path / "sub") == []


# --------------------------------------------------------------------------- devices and FIFOs


@POSIX
@pytest.mark.parametrize("command", ["lint", "compile", "import"])
def test_a_character_device_is_written_through_and_stays_a_device(tmp_path, red, command):
    null = scratch_node(tmp_path / "null", stat.S_IFCHR, 1, 3)
    link = tmp_path / "to-null"
    link.symlink_to(null)
    src = red if command != "import" else tmp_path / "red.json"
    if command == "import":
        matc("compile", "-t", "json", red, "-o", src, cwd=tmp_path)
    for out in (null, link):
        r = matc(command, src, "-o", out, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert stat.S_ISCHR(os.lstat(null).st_mode) and link.is_symlink()
    assert leftovers(tmp_path) == []


@POSIX
def test_bake_to_a_character_device_named_like_an_image(tmp_path, red):
    node = scratch_node(tmp_path / "null.exr", stat.S_IFCHR, 1, 3)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    r = matc("bake", red, "-o", node, "--size", "8", cwd=tmp_path, env_extra={"TMPDIR": str(tmp)})
    assert r.returncode == 0, r.stderr
    assert stat.S_ISCHR(os.lstat(node).st_mode) and leftovers(tmp_path, tmp) == []


def _read_fifo(path: Path, got: list):
    with open(path, "rb") as f:
        got.append(f.read())


@POSIX
@pytest.mark.parametrize("what", ["json", "png"])
def test_a_fifo_gets_the_output_and_stays_a_fifo(tmp_path, red, what):
    fifo = tmp_path / f"pipe.{what}"
    os.mkfifo(fifo)
    got: list = []
    reader = threading.Thread(target=_read_fifo, args=(fifo, got), daemon=True)
    reader.start()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    if what == "json":
        r = matc("compile", "-t", "json", red, "-o", fifo, cwd=tmp_path, timeout=60)
    else:
        r = matc("bake", red, "-o", fifo, "--size", "8", cwd=tmp_path, timeout=60, env_extra={"TMPDIR": str(tmp)})
    reader.join(30)
    assert r.returncode == 0, r.stderr
    assert got and got[0].startswith(b"{" if what == "json" else b"\x89PNG")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and leftovers(tmp_path, tmp) == []


@pytest.mark.skipif(not Path("/proc/self/fd/1").exists(), reason="needs /proc")
def test_a_symlink_to_standard_output_writes_to_standard_output(tmp_path, red):
    """What -o /dev/stdout does: /dev/stdout -> /proc/self/fd/1 -> the pipe."""
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")
    r = matc("compile", "-t", "json", red, "-o", link, cwd=tmp_path, stdout=subprocess.PIPE)   # its own fd 1
    assert r.returncode == 0 and r.stdout.startswith(b"{"), r.stderr
    assert link.is_symlink()
    png = tmp_path / "stdout.png"
    png.symlink_to("/proc/self/fd/1")
    r = matc("bake", red, "-o", png, "--size", "4", cwd=tmp_path, stdout=subprocess.PIPE)
    assert r.returncode == 0 and r.stdout.startswith(b"\x89PNG"), r.stderr
    assert png.is_symlink() and leftovers(tmp_path) == []


@POSIX
def test_directories_block_devices_and_sockets_are_refused(tmp_path, red):
    block = scratch_node(tmp_path / "disk.json", stat.S_IFBLK, 7, 0)
    sock_path = tmp_path / "sock.json"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(str(sock_path))
        linkdir = tmp_path / "dir.json"
        linkdir.symlink_to(tmp_path)
        for out, what in ((block, "block device"), (sock_path, "socket")):
            r = matc("compile", "-t", "json", red, "-o", out, cwd=tmp_path)
            assert r.returncode == 2 and what in one_e900(r, out.name)
        assert stat.S_ISBLK(os.lstat(block).st_mode) and stat.S_ISSOCK(os.lstat(sock_path).st_mode)
    finally:
        sock.close()
    from matc.system.atomic import write_atomic
    from matc.diagnostics import MatcError
    with pytest.raises(MatcError, match="directory"):
        write_atomic(str(tmp_path), b"x")
    assert tmp_path.is_dir()


# --------------------------------------------------------------------------- temporary files


def test_the_temporary_file_is_ascii_obviously_matcs_and_removed_on_an_exception(tmp_path):
    from matc.system.atomic import atomic_path
    target = tmp_path / "r\udcffsum\u00e9.exr"
    seen = []
    with pytest.raises(RuntimeError):
        with atomic_path(str(target)) as tmp:
            seen.append(Path(tmp).name)
            Path(tmp).write_bytes(b"half")
            raise RuntimeError("boom")
    name = seen[0]
    assert name.isascii() and name.startswith(".r_sum_.exr.matc-tmp-") and name.endswith(".exr")
    assert f"-{os.getpid()}-" in name
    assert list(tmp_path.iterdir()) == []


def test_leftovers_of_dead_or_stale_runs_are_cleaned_and_live_ones_kept(tmp_path):
    from matc.system.atomic import clean_leftovers, temp_prefix
    from matc.limits import STALE_TEMP_SECONDS
    target = tmp_path / "out.exr"
    prefix = temp_prefix(target)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    names = {
        "dead": f"{prefix}{dead}-0123abcd.exr",
        "stale": f"{prefix}{os.getppid()}-0123abce.exr",
        "live": f"{prefix}{os.getppid()}-0123abcf.exr",
        "other target": f".other.exr.matc-tmp-{dead}-0123abcd.exr",
        "not ours": f"{prefix}{dead}-notours.exr",
    }
    for n in names.values():
        (tmp_path / n).write_bytes(b"x")
    old = time.time() - STALE_TEMP_SECONDS - 60
    os.utime(tmp_path / names["stale"], (old, old))
    removed = clean_leftovers(tmp_path, prefix)
    assert sorted(removed) == sorted([names["dead"], names["stale"]])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [names["live"], names["other target"], names["not ours"]])


# --------------------------------------------------------------------------- write errors


@POSIX
@pytest.mark.parametrize("command", ["lint", "compile", "import", "bake"])
def test_a_full_disk_is_an_e900_and_leaves_no_temporary_file(tmp_path, red, command):
    full = scratch_node(tmp_path / ("full.png" if command == "bake" else "full"), stat.S_IFCHR, 1, 7)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    src = red
    if command == "import":
        src = tmp_path / "red.json"
        matc("compile", "-t", "json", red, "-o", src, cwd=tmp_path)
    extra = {"bake": ["--size", "8"], "lint": ["-f", "json"]}.get(command, [])    # lint: never empty
    r = matc(command, src, "-o", full, *extra, cwd=tmp_path, env_extra={"TMPDIR": str(tmp)})
    assert r.returncode == 2
    line = one_e900(r, full.name)
    assert line.startswith("matc: error: cannot write ") and "No space left on device" in line
    assert leftovers(tmp_path, tmp) == [] and stat.S_ISCHR(os.lstat(full).st_mode)


@pytest.mark.parametrize("command", ["lint", "compile", "import", "bake", "preview"])
def test_an_unwritable_output_is_an_e900_not_a_bare_click_error(tmp_path, red, command):
    src = red
    if command == "import":
        src = tmp_path / "red.json"
        matc("compile", "-t", "json", red, "-o", src, cwd=tmp_path)
    out = tmp_path / "missing" / ("o.png" if command in ("bake", "preview") else "o.txt")
    extra = ["--size", "8"] if command in ("bake", "preview") else []
    r = matc(command, src, "-o", out, *extra, cwd=tmp_path)
    assert r.returncode == 2
    line = one_e900(r, "o.")
    # bake refuses every file of its run before the first pixel (a single bake is a set of one map)
    why = f"its directory {out.parent} does not exist" if command == "bake" else "No such file or directory"
    assert line.startswith("matc: error: cannot write ") and why in line
    assert not r.stderr.startswith(b"Error:")


# --------------------------------------------------------------------------- standard streams


STDOUT_COMMANDS = {
    "lint": "lint warned.mat",
    "lint-json": "lint -f json red.mat",
    "compile-json": "compile -t json red.mat",
    "compile-bytes": "compile red.mat",
    "compile-glsl": "compile -t glsl red.mat",
    "import": "import red.json",
    "fmt-stdin": "fmt - < ugly.mat",
    "fmt-check": "fmt --check ugly.mat",
    "fmt-diff": "fmt --diff ugly.mat",
    "help": "--help",
}


@pytest.fixture
def workdir(tmp_path, red):
    (tmp_path / "ugly.mat").write_text(UGLY, encoding="utf-8")
    (tmp_path / "warned.mat").write_text("material w {\n  unused = rgb(1, 0, 0)\n  output color(front: 0.5)\n}\n",
                                         encoding="utf-8")
    assert matc("compile", "-t", "json", "-o", tmp_path / "red.json", red, cwd=tmp_path).returncode == 0
    return tmp_path


@POSIX
@pytest.mark.parametrize("name", list(STDOUT_COMMANDS))
def test_standard_output_on_a_full_device_is_one_line_and_exit_2(workdir, name):
    scratch_node(workdir / "full", stat.S_IFCHR, 1, 7)
    r = shell(f"{STDOUT_COMMANDS[name]} > full", cwd=workdir)
    assert r.returncode == 2, r.stderr
    assert "cannot write standard output: No space left on device" in one_e900(r, "standard output")


@POSIX
@pytest.mark.parametrize("name", list(STDOUT_COMMANDS))
def test_a_closed_standard_output_is_one_line_and_exit_2(workdir, name):
    r = shell(f"{STDOUT_COMMANDS[name]} >&-", cwd=workdir)
    assert r.returncode == 2, r.stderr
    assert "cannot write standard output: Bad file descriptor" in one_e900(r, "standard output")


@POSIX
def test_a_closed_standard_output_does_not_matter_with_an_output_file(workdir):
    r = shell("compile -t json red.mat -o out.json >&-", cwd=workdir)
    assert r.returncode == 0 and r.stderr == b""
    assert (workdir / "out.json").read_text(encoding="utf-8").startswith("{")


@POSIX
@pytest.mark.parametrize("cmd, status", [("lint red.mat", 0), ("compile -t json missing.mat", 2),
                                         ("compile -t json red.mat -o o.json", 0),
                                         ("bake red.mat -o o.png --size 4", 0), ("lint ugly.mat", 0),
                                         ("fmt ugly.mat", 0)])
def test_a_closed_standard_error_keeps_the_exit_status(workdir, cmd, status):
    r = shell(f"{cmd} 2>&-", cwd=workdir)
    assert r.returncode == status and r.stderr == b""


@POSIX
def test_a_closed_standard_input_is_a_read_error(workdir):
    for cmd in ("compile -t json -", "lint -", "import -", "fmt -"):
        r = shell(f"{cmd} <&-", cwd=workdir)
        assert r.returncode == 2 and b"[E112]" in r.stderr + r.stdout, (cmd, r.stderr)   # lint: in the report


@POSIX
def test_a_broken_pipe_is_still_quiet(workdir):
    big = workdir / "many.mat"
    big.write_text("".join(f"material m{i} {{ output color(front: rgb(1, 0, 0)) }}\n" for i in range(400)),
                   encoding="utf-8")
    full = f"{shlex.quote(sys.executable)} -m matc compile -t json many.mat | head -c 10 >/dev/null"
    r = cli_support.process(program=("/bin/sh", "-c", full), cwd=workdir, timeout=180)
    assert r.returncode == 0 and r.stderr == b""


NON_UTF8 = os.fsencode("r\udcffd.mat") if os.name == "posix" else None


@POSIX
@pytest.mark.parametrize("encoding", ["utf-8", "ascii", "latin-1"])
@pytest.mark.parametrize("args", [["lint"], ["lint", "-f", "json"], ["lint", "-f", "sarif"],
                                  ["lint", "-f", "github"], ["compile", "-t", "glsl"], ["compile", "-t", "json"],
                                  ["fmt", "--diff"]])
def test_names_that_are_not_utf8_in_any_stream_encoding(tmp_path, args, encoding):
    bad = tmp_path / os.fsdecode(NON_UTF8)
    bad.write_text("material r\u00e9d {\n  x = 1\n  output color(front: rgb(1, 0, 0)) }\n", encoding="utf-8")
    r = matc(*args, NON_UTF8, cwd=tmp_path, env_extra={"PYTHONIOENCODING": encoding})
    assert r.returncode in (0, 1), r.stderr


@POSIX
def test_bake_to_a_name_that_is_not_utf8(tmp_path, red):
    out = os.fsencode(str(tmp_path)) + b"/\xff.exr"
    r = matc("bake", red, "-o", out, "--size", "8", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert os.path.exists(out) and open(out, "rb").read(4) == b"\x76\x2f\x31\x01"
    assert leftovers(tmp_path) == []
    src = tmp_path / "red.json"
    assert matc("compile", "-t", "json", red, "-o", src, cwd=tmp_path).returncode == 0
    r = matc("import", src, "-o", b"\xfe.mat", cwd=tmp_path)
    assert r.returncode == 0 and b"-> \\xfe.mat" in r.stderr, r.stderr


# --------------------------------------------------------------------------- nothing but the outputs


VML = Path("/work/shared/vml/texturequad.vml")
for _up in Path(__file__).resolve().parents:
    if (_up / "shared" / "vml" / "texturequad.vml").is_file():
        VML = _up / "shared" / "vml" / "texturequad.vml"
        break
TWO = "material b { output color(front: rgb(1, 0, 0) * light()) }\nmaterial a { output color(front: rgb(0, 1, 0)) }\n"
FIXABLE = "material m {\n    unused = rgb(1, 0, 0)\n    output color(front: rgb(0.5, 0.5, 0.5))\n}\n"
BUILD = ('[build]\nout = "out/{material}_{map}_{size}.{ext}"\n\n'
         '[[build.target]]\nsources = ["src/red.mat"]\nmaps = ["color"]\nsizes = ["8"]\nformats = ["png"]\n')
#: command -> (its arguments, run in the scratch tree; the outputs it asks for: the only entries of the tree,
#: the cache directory aside, that it may create or change).  A new command is one line.
ONLY_OUTPUTS = {
    "compile": ("compile -t glsl src/red.mat -o out/red.glsl --interface-out out/red.json",
                ["out/red.glsl", "out/red.json"]),
    "lint": ("lint src/red.mat src/ugly.mat -o out/lint.txt", ["out/lint.txt"]),
    "lint, new cache": ("lint src/red.mat -o out/lint.txt", ["out/lint.txt"]),
    "lint --fix": ("lint --fix src/fixable.mat", ["src/fixable.mat"]),
    "fmt": ("fmt src/ugly.mat", ["src/ugly.mat"]),
    "bake": ("bake src/red.mat -o out/red.png --size 8", ["out/red.png"]),
    "bake --map": ("bake src/two.mat --map color -o out/{material}_{map}.png --gltf out/{material}.gltf "
                   "--mtlx out/{material}.mtlx --size 8",
                   [f"out/{m}{x}" for m in "ab" for x in ("_color.png", "_albedo.png", ".gltf", ".mtlx")]),
    "preview": ("preview src/red.mat -o out/red-preview.png --size 16", ["out/red-preview.png"]),
    "import": ("import src/red.json -o out/red.mat", ["out/red.mat"]),
    "import vml": ("import src/tq.vml -o out/tq.mat", ["out/tq.mat", "out/tq.n4.exr"]),
    "build": ("build", ["out/red_color_8x8.png", "out/.matc-build.json"]),
}
#: Links planted where the outputs and the cache go, each to a file outside them (existing or not).
PLANTED = {"out/dangling.png": "../elsewhere/ghost.png", "out/existing.png": "../elsewhere/victim.png",
           "out/dir": "../elsewhere", "out/.red.png.matc-tmp-1-0123abcd.png": "../elsewhere/victim.png",
           "cache/CACHEDIR.TAG": "../elsewhere/ghost.tag", "cache/.gitignore": "../elsewhere/victim.png"}
#: Links planted at names that matc makes of a pattern: replaced by the output, never written through.
AT_MADE_NAMES = {"out/a_albedo.png": "../elsewhere/victim.png", "out/b.mtlx": "../elsewhere/ghost.mtlx",
                 "out/tq.n4.exr": "../elsewhere/ghost.exr", "out/red_color_8x8.png": "../elsewhere/ghost8.png",
                 "out/.matc-build.json": "../elsewhere/ghost.json"}


def _scratch_tree(root: Path, cache_format_link: bool) -> None:
    """src/ (inputs), out/, cache/ (MATC_CACHE_DIR) with links planted, elsewhere/
    (what they point to), matc.toml (a build of src/red.mat).  ``cache_format_link``:
    the cache's entry folder is a link too (else the cache makes its folder)."""
    from matc.project.cache import _FORMAT
    for d in ("src", "out", "cache", "elsewhere", "elsewhere/cache"):
        (root / d).mkdir()
    for name, text in (("red.mat", RED), ("ugly.mat", UGLY), ("two.mat", TWO), ("fixable.mat", FIXABLE)):
        (root / "src" / name).write_text(text, encoding="utf-8")
    (root / "matc.toml").write_text(BUILD, encoding="utf-8")
    (root / "elsewhere" / "victim.png").write_bytes(b"not an image, and not matc's")
    r = matc("compile", "-t", "json", "src/red.mat", "-o", "src/red.json", cwd=root)
    assert r.returncode == 0, r.stderr
    if VML.is_file():
        (root / "src" / "tq.vml").write_bytes(VML.read_bytes())
    links = {**PLANTED, **AT_MADE_NAMES, **({f"cache/{_FORMAT}": "../elsewhere/cache"} if cache_format_link else {})}
    for link, target in links.items():
        os.symlink(target, root / link)


@pytest.mark.skipif(not VML.is_file(), reason="shared/vml samples not present")
def test_an_import_whose_output_is_one_of_its_bitmaps_writes_nothing(tmp_path):
    (tmp_path / "tq.mat").symlink_to("tq.n4.exr")            # -o is followed: it would land on the bitmap
    r = matc("import", VML, "-o", "tq.mat", cwd=tmp_path)
    assert r.returncode == 2
    assert "tq.n4.exr: it is the same file as tq.mat once symbolic links are followed" in one_e900(r, "tq.mat")
    assert os.listdir(tmp_path) == ["tq.mat"] and os.readlink(tmp_path / "tq.mat") == "tq.n4.exr"


@POSIX
@pytest.mark.parametrize("command", list(ONLY_OUTPUTS))
def test_a_command_changes_its_outputs_and_nothing_else_not_even_through_a_planted_link(tmp_path, command):
    """Every command, run in a scratch tree with symlinks (dangling, to a file,
    to a directory, named like a temporary file) planted in the output and
    cache directories, changes only the outputs it was asked for and the
    cache's own directory, and writes through none of the links."""
    from robust_support import snapshot, touched
    if command == "import vml" and not VML.is_file():
        pytest.skip("shared/vml samples not present")
    _scratch_tree(tmp_path, cache_format_link="new cache" not in command)
    args, outputs = ONLY_OUTPUTS[command]
    before = snapshot(tmp_path)
    r = matc(*shlex.split(args), cwd=tmp_path, env_extra={"MATC_CACHE_DIR": str(tmp_path / "cache")})
    assert r.returncode == 0, r.stderr
    after = snapshot(tmp_path)
    assert touched(before, after, allowed=[*outputs, "cache"]) == []
    for out in outputs:
        assert os.path.isfile(tmp_path / out) and not os.path.islink(tmp_path / out), out
    for link, target in PLANTED.items():
        assert os.readlink(tmp_path / link) == target, link        # the cache's too: not its own files
    assert sorted(os.listdir(tmp_path / "elsewhere")) == ["cache", "victim.png"]
    assert os.listdir(tmp_path / "elsewhere" / "cache") == []
    if "new cache" in command:          # the cache was used, in its own directory
        from matc.project.cache import _FORMAT
        assert os.listdir(tmp_path / "cache" / _FORMAT)


# --------------------------------------------------------------------------- one run's inputs, and no other's

def test_a_file_one_run_read_may_be_the_next_run_s_output(tmp_path):
    """The atomic-write guard's inputs are the run's (matc.system.run_state):
    a library caller or the language server, which live on, do not
    accumulate them (an earlier run's file may be deleted and its inode reused)."""
    from contextvars import Context

    from matc.diagnostics import MatcError
    from matc.system.atomic import guard_outputs, note_input
    from matc.system.run_state import run_scope
    src = tmp_path / "a.mat"
    src.write_text("material m { output color(front: 1) }\n")

    def two_runs():
        with run_scope():
            note_input(str(src))                    # as the loader notes an imported file
            with pytest.raises(MatcError, match="it is an input of this run"):
                guard_outputs([str(src)], [])
        guard_outputs([str(src)], [])               # the next run did not read it
        note_input(str(src))                        # outside a run: nothing is kept
        guard_outputs([str(src)], [])
    Context().run(two_runs)


# --------------------------------------------------------------------------- every command that writes x every hostile kind of output path

#: name -> argv writing to O (the input is good.mat), output extension
WRITING = {
    "compile": (["compile", "good.mat", "--target", "json", "-o", "O"], ".json"),
    "lint": (["lint", "good.mat", "--format", "json", "-o", "O"], ".json"),
    "import": (["import", "good.mat", "-o", "O"], ".mat"),
    "bake": (["bake", "good.mat", "-o", "O", "--size", "2", "-q"], ".png"),
    "preview": (["preview", "good.mat", "-o", "O", "--size", "4", "--samples", "1"], ".png"),
}


def _no_temp_files(tmp_path):
    left = [p.name for p in tmp_path.rglob("*") if p.name.startswith(".") or ".tmp" in p.name]
    assert not left, f"temporary files left: {left}"


def _write(tmp_path, command, out):
    argv, _ = WRITING[command]
    (tmp_path / "good.mat").write_text(rs.GOOD_MAT)
    return rs.run_guarded(cwd=tmp_path, argv=[out if a == "O" else a for a in argv])


@pytest.mark.parametrize("command", list(WRITING))
def test_output_over_the_input_is_refused_and_the_input_kept(command, tmp_path):
    run = _write(tmp_path, command, "good.mat")
    rs.assert_kept(run)
    assert (tmp_path / "good.mat").read_text() == rs.GOOD_MAT
    assert run.status == 2, run.err
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_directory_is_refused(command, tmp_path):
    (tmp_path / ("d" + WRITING[command][1])).mkdir()
    run = _write(tmp_path, command, "d" + WRITING[command][1])
    rs.assert_kept(run, names=("d" + WRITING[command][1],))
    assert run.status == 2
    assert list((tmp_path / ("d" + WRITING[command][1])).iterdir()) == []
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_device_is_written_through_or_refused_never_replaced(command, tmp_path):
    name = "null" + WRITING[command][1]
    if rs.make_device(tmp_path / name, "null") is None:
        pytest.skip("cannot make a device node here (not root)")
    rdev = (tmp_path / name).lstat().st_rdev
    run = _write(tmp_path, command, name)
    rs.assert_kept(run)
    st_ = (tmp_path / name).lstat()
    assert stat.S_ISCHR(st_.st_mode) and st_.st_rdev == rdev, "the device node was replaced"
    assert run.status in (0, 2)
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_fifo_is_written_through_or_refused_never_replaced(command, tmp_path):
    name = "pipe" + WRITING[command][1]
    rs.make_fifo(tmp_path / name)
    reader = os.open(tmp_path / name, os.O_RDONLY | os.O_NONBLOCK)   # a reader, so a writer does not block
    try:
        run = _write(tmp_path, command, name)
    finally:
        os.close(reader)
    rs.assert_kept(run)
    assert stat.S_ISFIFO((tmp_path / name).lstat().st_mode), "the FIFO was replaced"
    assert run.status in (0, 2)
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_symlink_keeps_the_link(command, tmp_path):
    ext = WRITING[command][1]
    (tmp_path / ("target" + ext)).write_bytes(b"old")
    os.symlink("target" + ext, tmp_path / ("link" + ext))
    run = _write(tmp_path, command, "link" + ext)
    rs.assert_kept(run)
    link = tmp_path / ("link" + ext)
    assert link.is_symlink() and os.readlink(link) == "target" + ext, "the symlink was replaced"
    assert run.status in (0, 2)
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_rewriting_an_output_keeps_its_mode(command, tmp_path):
    out = tmp_path / ("out" + WRITING[command][1])
    out.write_bytes(b"old")
    out.chmod(0o600)
    run = _write(tmp_path, command, out.name)
    rs.assert_kept(run)
    assert run.status == 0, run.err
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    _no_temp_files(tmp_path)


# --------------------------------------------------------------------------- broken standard streams, through every command that writes to stdout

BROKEN_STDOUT = {"compile": ["compile", "good.mat", "--target", "json"],
                 "lint": ["lint", "good.mat", "--format", "json"]}


def _one_line_reason(run):
    err = run.err.decode("utf-8", "replace").strip()
    assert run.status == 2, f"{run.argv}: status {run.status}: {err}"
    assert "Traceback" not in err and "internal error" not in err, err
    assert err and len(err.splitlines()) == 1, f"not a one-line reason: {err!r}"


@pytest.mark.parametrize("command", list(BROKEN_STDOUT))
@pytest.mark.slow
def test_stdout_closed(command, tmp_path):
    (tmp_path / "good.mat").write_text(rs.GOOD_MAT)
    run = rs.run_subprocess(BROKEN_STDOUT[command], cwd=tmp_path, stdout=None, preexec=lambda: os.close(1))
    _one_line_reason(run)


@pytest.mark.parametrize("command", list(BROKEN_STDOUT))
@pytest.mark.slow
def test_stdout_a_full_device(command, tmp_path):
    (tmp_path / "good.mat").write_text(rs.GOOD_MAT)
    if rs.make_device(tmp_path / "full", "full") is None:
        pytest.skip("cannot make a device node here (not root)")
    with open(tmp_path / "full", "wb") as full:
        run = rs.run_subprocess(BROKEN_STDOUT[command], cwd=tmp_path, stdout=full)
    _one_line_reason(run)
