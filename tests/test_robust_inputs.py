"""Hostile inputs: file kinds, sizes, empty files, and imports that try to read
outside the project.  Every case ends in a diagnostic (E112, E103) and a clean
exit status, never a hang, a traceback or a file read that should not be.
Every command that reads materials meets every hostile kind of input file
(robust_support.READING x HOSTILE_INPUTS), each run guarded
(robust_support.run_guarded: a hang or a runaway allocation fails one test)."""
from __future__ import annotations

import os
import signal
import socket
import stat
import sys
import threading
import time
from pathlib import Path

import pytest

import cli_support
import robust_support as rs
from matc import limits

from matc.system import inputs
from matc.compiler import lint_paths
from matc.system.inputs import ReadError, read_file
from matc.limits import MAX_TEXT_BYTES

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = ["lint", "compile", "fmt", "import"]


def matc(*args, cwd=None, env_extra=None, input=b"", timeout=None, real=False):
    """``matc ARGS`` without MATC_PATH, in-process; in a real process with a
    ``timeout``, where a hang (a FIFO read blocks forever, an endless device)
    fails the test instead of stopping the suite, or when ``real``: a process
    whose /proc/self/environ holds ``env_extra`` (in-process, it holds pytest's)."""
    env = {"MATC_PATH": None, **(env_extra or {})}
    if timeout is not None or real:
        r = cli_support.process(*args, input=input, cwd=cwd, env=env, timeout=timeout or 60)
    else:
        r = cli_support.matc(*args, input=input, cwd=cwd, env=env)
    for stream in (r.stdout, r.stderr):
        assert b"internal error" not in stream, r.stderr.decode(errors="replace")
    return r


def one_line_e112(r) -> str:
    out = r.stdout.decode(errors="replace") + r.stderr.decode(errors="replace")
    lines = [l for l in out.splitlines() if "[E112]" in l]
    assert len(lines) == 1, out
    return lines[0]


# --------------------------------------------------------------------------- file kinds

def _fifo(tmp_path) -> Path:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    p = tmp_path / "pipe.mat"
    os.mkfifo(p)
    return p


GOOD_SOURCE = b"material m {\n    output color(front: 1)\n}\n"     # in fmt's layout: fmt changes nothing


def _write_later(path: Path, data: bytes, after: float = 0.3) -> threading.Thread:
    """Write ``data`` into the FIFO ``path`` once a reader has it open."""
    def go():
        time.sleep(after)
        for _ in range(200):
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:             # ENXIO: no reader yet
                time.sleep(0.05)
                continue
            os.set_blocking(fd, True)
            try:
                os.write(fd, data)
            except OSError:             # the reader stopped reading (past its limit)
                pass
            os.close(fd)
            return
    t = threading.Thread(target=go, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("cmd", [["lint"], ["compile"], ["fmt", "--check"], ["fmt", "--diff"], ["import"]], ids=str)
def test_a_fifo_named_on_the_command_line_is_read_as_cat_reads_it(tmp_path, cmd):
    """The writer comes later: matc waits for it, as cat does."""
    fifo = _fifo(tmp_path)
    _write_later(fifo, GOOD_SOURCE)
    r = matc(*cmd, fifo, timeout=30)
    assert r.returncode == 0, r.stdout.decode() + r.stderr.decode()
    assert b"FIFO" not in r.stdout + r.stderr


@pytest.mark.skipif(not os.path.isdir("/dev/fd"), reason="no /dev/fd here")
def test_a_process_substitution_is_read():
    """``matc lint <(git show HEAD:a.mat)``: the shell passes /dev/fd/N, a pipe."""
    rfd, wfd = os.pipe()
    os.write(wfd, b"material m { output color(front: colr(1)) }\n")
    os.close(wfd)
    try:
        r = cli_support.process("lint", f"/dev/fd/{rfd}", pass_fds=(rfd,), env={"MATC_PATH": None})
    finally:
        os.close(rfd)
    assert r.returncode == 1 and b"[E106]" in r.stdout and f"/dev/fd/{rfd}:1:".encode() in r.stdout, r.stdout


def _wait_holding(p, path: Path, seconds: float = 60) -> None:
    """Until ``p`` has ``path`` open (Linux: /proc/PID/fd): matc opens a FIFO
    without blocking and then waits for its writer, and a loaded machine may
    take longer than any fixed sleep to start Python.  Elsewhere, two seconds."""
    fds = Path(f"/proc/{p.pid}/fd")
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and p.poll() is None:
        try:
            if any(os.readlink(fd) == str(path) for fd in fds.iterdir()):
                return
        except OSError:
            if not fds.parent.exists():
                break
        time.sleep(0.05)
    time.sleep(2)


def test_a_fifo_without_a_writer_waits_and_sigint_ends_the_wait(tmp_path):
    fifo = _fifo(tmp_path)
    p = cli_support.start("lint", fifo, env={"MATC_PATH": None})
    try:
        _wait_holding(p, fifo)
        assert p.poll() is None, "a FIFO with no writer is waited for, as cat waits"
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130 and b"Traceback" not in err, err


def test_a_pipe_is_read_at_most_to_the_limit(tmp_path):
    fifo = _fifo(tmp_path)
    _write_later(fifo, b"#" * 4096, after=0.1)
    with pytest.raises(ReadError, match="larger than"):
        read_file(str(fifo), 100, pipes=True)
    with pytest.raises(ReadError, match="larger than"):      # again: the same answer, no second wait
        read_file(str(fifo), 100, pipes=True)


def test_a_pipe_past_the_limit_is_one_e112_not_a_hang(tmp_path, monkeypatch):
    """lint reads again what it could not read first; a pipe must not be waited on twice."""
    monkeypatch.setattr(inputs, "MAX_TEXT_BYTES", 100)
    monkeypatch.setattr(inputs, "MAX_DATA_BYTES", 100)
    fifo = _fifo(tmp_path)
    _write_later(fifo, b"#" * 4096, after=0.1)
    got = []
    t = threading.Thread(target=lambda: got.append(lint_paths([str(fifo)])), daemon=True)
    t.start()
    t.join(30)
    assert got, "lint waited on the pipe a second time"
    (d,) = [d for d in got[0] if d.code == "E112"]
    assert "larger than" in d.message


def test_a_pipe_is_read_once_however_often_a_command_reads_it(tmp_path):
    """bake reads a VML input's bitmaps apart from its materials."""
    fifo = _fifo(tmp_path)
    _write_later(fifo, GOOD_SOURCE, after=0.1)
    assert inputs.read_source(str(fifo)) == GOOD_SOURCE
    assert inputs.read_source(str(fifo)) == GOOD_SOURCE      # a second open would wait for a writer


def test_each_run_reads_a_pipe_of_its_own_and_keeps_it_only_while_it_lasts(tmp_path):
    """Two library calls, each a run of its own, reading one FIFO get each their own writer's
    bytes: what a pipe held is the run's (matc.system.run_state), not the process's, where a
    long-lived caller would keep every pipe's bytes and answer the second call with the first's."""
    import matc
    fifo = _fifo(tmp_path)
    for name in ("first", "second"):
        writer = _write_later(fifo, f"material {name} {{\n    output color(front: 1)\n}}\n".encode(), after=0.1)
        got = matc.compile([str(fifo)])
        writer.join(30)
        assert not writer.is_alive(), f"the {name} call did not read the pipe"
        assert got.ok and [m.name for m in got.program.materials] == [name], got.diagnostics


def test_only_command_line_inputs_may_be_pipes(tmp_path):
    """Imports, scenes and bitmaps stay regular files only (see below), and
    so does read_file unless asked: a FIFO there is refused, never waited for."""
    with pytest.raises(ReadError, match="FIFO"):
        read_file(str(_fifo(tmp_path)))


@pytest.mark.parametrize("cmd", [c for c in COMMANDS if c != "lint"])     # lint walks it: test_lint_walk.py
def test_a_directory_is_refused(tmp_path, cmd):
    r = matc(cmd, tmp_path)
    assert r.returncode == 2
    assert "a directory" in one_line_e112(r)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_dev_zero_is_refused(cmd):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    r = matc(cmd, "/dev/zero", timeout=60)
    assert r.returncode == 2
    assert "character device" in one_line_e112(r)


def test_a_scratch_character_device_is_refused_without_being_opened(tmp_path):
    node = tmp_path / "null.mat"
    try:
        os.mknod(node, stat.S_IFCHR | 0o600, os.makedev(1, 3))   # /dev/null's numbers
    except (AttributeError, PermissionError, OSError):
        pytest.skip("cannot make device nodes here")
    for cmd in COMMANDS:
        r = matc(cmd, node)              # a copy of /dev/null: opened by mistake, it would not hang
        assert r.returncode == 2 and "character device" in one_line_e112(r)
    assert stat.S_ISCHR(node.lstat().st_mode)      # still the node it was


def test_a_socket_is_refused(tmp_path):
    if not hasattr(socket, "AF_UNIX"):
        pytest.skip("no Unix sockets")
    path = tmp_path / "s.mat"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(path))
    except OSError:
        pytest.skip("cannot bind a Unix socket here")
    try:
        r = matc("lint", path, timeout=60)
        assert r.returncode == 2 and "socket" in one_line_e112(r)
    finally:
        s.close()


def test_a_symlink_to_a_fifo_is_read_like_the_fifo(tmp_path):
    link = tmp_path / "link.mat"
    link.symlink_to(_fifo(tmp_path))
    _write_later(tmp_path / "pipe.mat", GOOD_SOURCE)
    r = matc("lint", link, timeout=30)
    assert r.returncode == 0, r.stdout


@pytest.mark.parametrize("dev", ["/dev/zero", "/dev/urandom"])
def test_endless_devices_are_still_refused(dev):
    if not os.path.exists(dev):
        pytest.skip(f"no {dev}")
    r = matc("lint", dev, timeout=60)
    assert r.returncode == 2 and "character device" in one_line_e112(r)


def test_standard_input_may_be_a_pipe():
    r = matc("lint", "-", input=b"material m { output color(front: 1) }\n")
    assert r.returncode == 0, r.stderr.decode()


def test_scene_and_bitmap_files_must_be_regular(tmp_path):
    fifo = _fifo(tmp_path)
    src = tmp_path / "a.mat"
    src.write_text("material m { output color(front: 1) }\n")
    r = matc("lint", "--scene", fifo, src, timeout=60)
    assert r.returncode == 2 and b"[E702]" in r.stdout and b"FIFO" in r.stdout
    from matc.diagnostics import MatcError
    from matc.engines.evaluate import load_image
    with pytest.raises(MatcError) as e:
        load_image(str(fifo))
    assert "not a regular file" in str(e.value)


# --------------------------------------------------------------------------- sizes

def test_reading_stops_one_byte_past_the_limit():
    """A source with no end (a /proc file reports size 0, a file may grow)
    is read only up to limit + 1 bytes."""
    asked = []

    def endless(n):
        asked.append(n)
        return b"x" * n
    with pytest.raises(ReadError, match="larger than"):
        inputs._read_bounded(endless, 5 << 20, "endless")
    assert sum(asked) == (5 << 20) + 1


PROC = pytest.mark.skipif(not os.path.exists("/proc/self/environ"), reason="no /proc")


@PROC
def test_proc_files_are_never_read():
    with pytest.raises(ReadError, match="kernel pseudo-file"):
        read_file("/proc/self/status")


@PROC
def test_a_file_through_a_linked_directory_into_proc_is_refused_also_in_a_run(tmp_path):
    # in a run the directory's real path is kept (matc.system.inputs.real_dir): the second read too
    from matc.system.run_state import run_scope
    (tmp_path / "d").symlink_to("/proc/self")
    with run_scope():
        for _ in range(2):
            with pytest.raises(ReadError, match="kernel pseudo-file"):
                read_file(str(tmp_path / "d" / "status"))


@PROC
@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_link_to_the_environment_is_refused_and_echoes_nothing(tmp_path, cmd):
    # A hostile repository can commit evil.mat -> /proc/self/environ; linting
    # it in CI must not print the job's secrets.
    link = tmp_path / "evil.mat"
    link.symlink_to("/proc/self/environ")
    r = matc(cmd, link, env_extra={"MATC_SECRET_TOKEN": "hunter2"}, real=True)
    assert r.returncode == 2 and "pseudo-file" in one_line_e112(r)
    assert b"hunter2" not in r.stdout + r.stderr and b"MATC_SECRET" not in r.stdout + r.stderr


def test_a_source_past_the_text_limit_is_refused(tmp_path):
    big = tmp_path / "big.mat"
    with open(big, "wb") as f:              # sparse: no disk used
        f.truncate(limits.MAX_TEXT_BYTES + 1)
    r = matc("lint", big)
    assert r.returncode == 2
    assert f"larger than {limits.MAX_TEXT_BYTES >> 20} MiB" in one_line_e112(r)


def test_at_the_text_limit_is_read(tmp_path, monkeypatch):
    monkeypatch.setattr(inputs, "MAX_TEXT_BYTES", 64)
    p = tmp_path / "a.mat"
    p.write_bytes(b"material m { output color(front: 1) }\n".ljust(64, b" "))
    assert lint_paths([str(p)]) == []
    p.write_bytes(p.read_bytes() + b" ")
    (d,) = lint_paths([str(p)])
    assert d.code == "E112" and "larger than" in d.message and d.span is None


def test_data_past_the_data_limit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(inputs, "MAX_DATA_BYTES", 1000)
    p = tmp_path / "a.bin"
    p.write_bytes(b"\0" * 1001)
    (d,) = lint_paths([str(p)])
    assert d.code == "E112" and "larger than" in d.message


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX resource limits")
def test_a_huge_file_needs_no_memory(tmp_path):
    """A 64 GiB (sparse) input under a 1 GiB address-space limit: refused, not read."""
    huge = tmp_path / "huge.bin"
    with open(huge, "wb") as f:
        f.truncate(64 << 30)
    r = cli_support.process("lint", huge, memory=1 << 30, timeout=60)
    assert r.returncode == 2 and b"larger than" in r.stdout and b"MemoryError" not in r.stdout + r.stderr


@pytest.mark.parametrize("ext, rc, code", [("mat", 0, None), ("json", 1, "E503"), ("bin", 0, None),
                                           ("vml", 1, "E600")])
def test_empty_files(tmp_path, ext, rc, code):
    p = tmp_path / f"empty.{ext}"
    p.write_bytes(b"")
    for cmd in ("lint", "compile"):
        r = matc(cmd, p)
        assert r.returncode == rc, r.stderr.decode()
        if code:
            out = r.stderr + r.stdout
            assert f"empty.{ext}:1:1: error:".encode() in out and f"[{code}]".encode() in out


def test_empty_standard_input():
    assert matc("lint", "-", input=b"").returncode == 0
    assert matc("fmt", "-", input=b"").returncode == 0


# --------------------------------------------------------------------------- imports

SECRET = "hunter2_do_not_print"


@pytest.fixture
def project(tmp_path):
    """tmp/proj/a.mat (the input) and tmp/outside/secret.mat (not the project's)."""
    proj, outside = tmp_path / "proj", tmp_path / "outside"
    proj.mkdir()
    outside.mkdir()
    (outside / "secret.mat").write_text(f"fn leak() = 1\n# {SECRET}\nmaterial {SECRET} {{ }}\n")
    return proj, outside


def _lint_import(proj, name, env_extra=None, use="leak()"):
    src = proj / "a.mat"
    src.write_text(f'import "{name}"\nmaterial m {{ output color(front: {use}) }}\n')
    outs = [matc("lint", "-f", fmt, src, env_extra=env_extra, real="/proc/" in name)
            for fmt in ("text", "json", "sarif", "github")]
    for r in outs:
        assert SECRET.encode() not in r.stdout + r.stderr
    return outs[0].stdout.decode() + outs[0].stderr.decode()


def test_proc_self_environ_is_never_read(project):
    proj, _ = project
    out = _lint_import(proj, "/proc/self/environ", env_extra={"MATC_TEST_SECRET": SECRET})
    assert "a.mat:1:8: error:" in out and "[E103]" in out and "only .mat files" in out


@pytest.mark.parametrize("name", ["../outside/secret.mat", "../proj/../outside/secret.mat"])
def test_dotdot_out_of_the_project_is_refused(project, name):
    proj, _ = project
    out = _lint_import(proj, name)
    assert "[E103]" in out and "outside the project" in out and "MATC_PATH" in out


def test_an_absolute_path_out_of_the_project_is_refused(project):
    proj, outside = project
    out = _lint_import(proj, str(outside / "secret.mat"))
    assert "[E103]" in out and "outside the project" in out


def test_an_absolute_path_inside_the_project_is_read(project):
    proj, _ = project
    (proj / "lib.mat").write_text("fn leak() = 1\n")
    out = _lint_import(proj, str(proj / "lib.mat"))
    assert "error" not in out


def test_a_symlink_out_of_the_project_is_refused_and_not_opened(project, tmp_path):
    proj, outside = project
    (proj / "link.mat").symlink_to(outside / "secret.mat")
    out = _lint_import(proj, "link.mat")
    assert "[E103]" in out and "outside the project" in out
    # A link to a FIFO outside would hang if it were opened.
    if not hasattr(os, "mkfifo"):
        return
    os.mkfifo(outside / "pipe.mat")
    (proj / "pipe.mat").symlink_to(outside / "pipe.mat")
    assert "outside the project" in _lint_import(proj, "pipe.mat")
    if os.path.exists("/etc/shadow"):
        (proj / "shadow.mat").symlink_to("/etc/shadow")
        assert "outside the project" in _lint_import(proj, "shadow.mat")


def test_matc_path_allows_a_directory_outside_the_project(project):
    proj, outside = project
    env = {"MATC_PATH": str(outside)}
    for name in ("secret.mat", "../outside/secret.mat"):
        src = proj / "a.mat"
        src.write_text(f'import "{name}"\nmaterial m {{ output color(front: leak()) }}\n')
        r = matc("lint", src, env_extra=env)
        assert r.returncode == 0 and r.stdout == b"", r.stdout.decode()


def test_an_import_in_matc_path_cannot_leave_it(project, tmp_path):
    proj, outside = project
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "l.mat").write_text('import "../outside/secret.mat"\nfn f() = leak()\n')
    out = _lint_import(proj, "l.mat", env_extra={"MATC_PATH": str(lib)}, use="f()")
    assert "l.mat:1:8: error:" in out and "outside the project" in out


def test_the_stdlib_is_still_imported_from_anywhere(tmp_path):
    src = tmp_path / "a.mat"
    src.write_text('import "common.mat"\nmaterial m { output color(front: 1) }\n')
    r = matc("lint", src)
    assert b"E103" not in r.stdout and r.returncode == 0


@pytest.mark.parametrize("name, why", [
    ("x" * 300 + ".mat", "at most 255 characters"),
    ("a\x01b.mat", "control character"),
    ("a\x1b[2Jb.mat", "control character"),
    ("notes.txt", "only .mat files"),
    ("", "only .mat files"),
])
def test_bad_import_names_get_a_diagnostic_at_the_import(tmp_path, name, why):
    src = tmp_path / "a.mat"
    src.write_text(f'\nimport "{name}"\nmaterial m {{ output color(front: 1) }}\n')
    (d,) = [d for d in lint_paths([str(src)]) if d.code == "E103"]
    assert why in d.message and (d.span.line, d.span.col) == (2, 8)
    assert "\x1b" not in d.message and "\x01" not in d.message


def test_an_import_that_is_not_a_regular_file(tmp_path):
    (tmp_path / "dir.mat").mkdir()
    _fifo(tmp_path).rename(tmp_path / "fifo.mat")
    for name in ("dir.mat", "fifo.mat"):
        src = tmp_path / "a.mat"
        src.write_text(f'import "{name}"\nmaterial m {{ output color(front: 1) }}\n')
        (d,) = [d for d in lint_paths([str(src)]) if d.code == "E103"]
        assert "not a regular file" in d.message and d.span.line == 1


def test_stdin_imports_from_the_current_directory(tmp_path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / "h.mat").write_text("fn h() = 1\n")
    (tmp_path / "up.mat").write_text("fn h() = 1\n")
    r = matc("lint", "-", cwd=cwd, input=b'import "h.mat"\nmaterial m { output color(front: h()) }\n')
    assert r.returncode == 0 and r.stdout == b"", r.stdout.decode()
    r = matc("lint", "-", cwd=cwd, input=b'import "../up.mat"\nmaterial m { output color(front: h()) }\n')
    assert b"outside the project" in r.stdout


def test_an_imported_file_with_an_error_shows_its_own_line(tmp_path):
    (tmp_path / "h.mat").write_text("fn h() = (1 + ) * 2\n")
    src = tmp_path / "a.mat"
    src.write_text('import "h.mat"\nmaterial m { output color(front: 1) }\n')
    out = matc("lint", src).stdout.decode()
    assert "h.mat:1:15: error:" in out and "    fn h() = (1 + ) * 2\n" in out


# --------------------------------------------------------------------------- W408

def _w408(tmp_path, files: dict, main: str) -> list[str]:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    src = tmp_path / "main.mat"
    src.write_text(main)
    return [d.message for d in lint_paths([str(src)]) if d.code == "W408"]


def test_an_import_whose_import_provides_a_used_function_is_used(tmp_path):
    files = {"f0.mat": 'import "f1.mat"\n', "f1.mat": "fn g(x) = x * 2\n"}
    assert _w408(tmp_path, files, 'import "f0.mat"\nmaterial m { output color(front: g(1)) }\n') == []


def test_an_import_that_only_imports_unused_things_is_unused(tmp_path):
    files = {"f0.mat": 'import "f1.mat"\n', "f1.mat": "fn g(x) = x * 2\n"}
    assert _w408(tmp_path, files, 'import "f0.mat"\nmaterial m { output color(front: 1) }\n') == \
        ['nothing from "f0.mat" is used']


def test_w408_sees_through_chains_and_shared_imports(tmp_path):
    files = {"a.mat": 'import "b.mat"\n', "b.mat": 'import "c.mat"\n', "c.mat": "fn g(x) = x\n",
             "d.mat": 'import "e.mat"\n', "e.mat": "fn h(x) = x\n", "noop.mat": "material n { }\n"}
    main = 'import "a.mat"\nimport "d.mat"\nimport "noop.mat"\nmaterial m { output color(front: g(1)) }\n'
    assert sorted(_w408(tmp_path, files, main)) == ['nothing from "d.mat" is used',
                                                     'nothing from "noop.mat" is used']


def test_a_function_used_only_through_another_function_counts(tmp_path):
    files = {"a.mat": 'import "b.mat"\nfn f(x) = g(x)\n', "b.mat": "fn g(x) = x\n"}
    assert _w408(tmp_path, files, 'import "a.mat"\nmaterial m { output color(front: f(1)) }\n') == []


@pytest.mark.parametrize("ext,what", [(".vml", "VML"), (".json", "matc JSON"), (".bin", "a protocol byte stream")])
def test_fmt_refuses_what_is_not_source_without_reading_it_as_source(tmp_path, ext, what):
    # A 2 MB VML file read as source was 2 million E101s and 43 s (fuzz seed 100, vml #1142).
    p = tmp_path / f"scene{ext}"
    p.write_bytes(b"<vml/>" * 1000)
    for args in (("fmt", p), ("fmt", "--check", p)):
        r = matc(*args)
        assert r.returncode == 2
        err = r.stderr.decode()
        assert err.count("\n") == 1 and f"is {what}" in err and "[E901]" in err, err


def test_fmt_refuses_vml_or_json_content_under_another_name(tmp_path):
    # fuzz seed 100, vml #1993: 700 KB of VML named in.txt, 19 s of E101s.
    p = tmp_path / "in.txt"
    p.write_bytes(b"<vml>" + b"<a>" * 1000)
    r = matc("fmt", "--diff", p)
    assert r.returncode == 2 and "is VML" in r.stderr.decode()
    r = matc("fmt", "-", input=b'  {"format": "matc-graph"}')
    assert r.returncode == 2 and "is matc JSON" in r.stderr.decode()


# --------------------------------------------------------------------------- byte-order marks

BOM = b"\xef\xbb\xbf"
_ONE_LINE_VML = ('<?xml version="1.0"?><vml version="1.0"><node-material id="n3" name="m"><fragments>'
                 '<fragment-output id="f0"><label>colr</label></fragment-output></fragments></node-material></vml>\n')
#: name -> a file whose finding (W405, the label "colr") is on line 1, so a
#: byte-order mark counted as a character would move its column.
BOM_CASES = {
    "a.mat": "material m { output colr(front: 1) }\n",
    "a.vml": _ONE_LINE_VML,
}


@pytest.mark.parametrize("name", list(BOM_CASES))
def test_a_byte_order_mark_is_skipped_and_positions_stay_right(tmp_path, name):
    """Windows editors save one; line 1 column 1 is the character after it."""
    plain, marked = tmp_path / "plain" / name, tmp_path / "marked" / name
    for path, head in ((plain, b""), (marked, BOM)):
        path.parent.mkdir()
        path.write_bytes(head + BOM_CASES[name].encode())
    got = [[(d.code, d.span.line, d.span.col) for d in lint_paths([str(p)])] for p in (plain, marked)]
    assert got[1] == got[0] and got[0][0][:2] == ("W405", 1), got


def test_a_byte_order_mark_in_json_standard_input_is_sniffed_as_json():
    from matc.api import compile as compile_
    doc = compile_(inputs.Source("material m { output color(front: 1) }\n", "m.mat"), target="json").output
    r = matc("lint", "-", input=BOM + doc)
    assert r.returncode == 0, r.stdout
    assert inputs.sniff("-", BOM + b'{"format": "matc-graph"}') == "json"


def test_fmt_and_lint_fix_keep_a_byte_order_mark(tmp_path):
    src = tmp_path / "a.mat"
    src.write_bytes(BOM + b"material m {\noutput color(front: 1)\n}\n")
    assert matc("fmt", "--check", src).returncode == 1
    assert matc("fmt", src).returncode == 0
    assert src.read_bytes() == BOM + GOOD_SOURCE
    assert matc("fmt", "--check", src).returncode == 0


def test_a_byte_order_mark_in_a_scene_and_a_manifest_is_skipped(tmp_path):
    from matc.build.manifest import read_manifest
    from matc.diagnostics import MatcError
    from matc.readers.scene import load_scene
    scene = tmp_path / "s.json"
    scene.write_bytes(BOM + b'{"bitmaps": {}}')
    load_scene(str(scene))
    manifest = tmp_path / "matc.toml"
    manifest.write_bytes(BOM + b"[lint]\n")
    with pytest.raises(MatcError) as e:      # read as TOML: it says what TOML lacks, not "not valid TOML"
        read_manifest(str(manifest))
    assert "no [build] table" in e.value.diagnostics[0].message


# --------------------------------------------------------------------------- every command that reads materials x every hostile kind of input file

def _make_dir(tmp):
    (tmp / "dir.mat").mkdir()
    return "dir.mat"


def _make_fifo_with_writer(tmp):
    """A FIFO whose writer comes later: read as cat reads it (a FIFO with no
    writer is waited for until a signal: test_robust_inputs.py)."""
    if not rs.make_fifo(tmp / "pipe.mat"):
        return None
    _write_each_time_read(tmp / "pipe.mat", rs.GOOD_MAT.encode())
    return "pipe.mat"


def _make_null_device(tmp):
    return "null.mat" if rs.make_device(tmp / "null.mat", "null") else None


def _make_zero_device(tmp):
    return "zero.mat" if rs.make_device(tmp / "zero.mat", "zero") else None


def _make_environ_link(tmp):
    if not Path("/proc/self/environ").exists():
        return None
    os.symlink("/proc/self/environ", tmp / "env.mat")
    return "env.mat"


def _make_environ(tmp):
    return "/proc/self/environ" if Path("/proc/self/environ").exists() else None


def _make_empty(tmp):
    (tmp / "empty.mat").write_bytes(b"")
    return "empty.mat"


def _make_huge(tmp):
    rs.make_sparse(tmp / "huge.mat", MAX_TEXT_BYTES + 1)
    return "huge.mat"


def _make_bad_name(tmp):
    p = rs.non_utf8_name(tmp)
    if p is None:
        return None
    with open(os.fsencode(p), "w") as f:
        f.write(rs.GOOD_MAT)
    return os.path.basename(p)


def _make_controls(tmp):
    (tmp / "ctrl.mat").write_text('// \x1b]0;title\x07 \x1b[2J\n'
                                  'material m {\n  g = geometry("\x1b[31mred\x9b\u202e")\n'
                                  '  output color(front: g * rgb(1, 1, 1) \x07)\n}\n\x1b[0m\n')
    return "ctrl.mat"


#: name -> (maker, must the command refuse it)
HOSTILE_INPUTS = {
    "directory": (_make_dir, True), "fifo-with-writer": (_make_fifo_with_writer, False), "char-device-null": (_make_null_device, True),
    "char-device-zero": (_make_zero_device, True), "symlink-to-proc-environ": (_make_environ_link, True),
    "proc-self-environ": (_make_environ, True), "empty": (_make_empty, False), "past-max-text-bytes": (_make_huge, True),
    "non-utf8-name": (_make_bad_name, False), "control-characters": (_make_controls, False),
}


def _write_each_time_read(path: Path, data: bytes, seconds: float = 120.0):
    """Write ``data`` into the FIFO each time a reader has it open, for
    ``seconds`` (a loaded machine may take many seconds to start the run, and
    a hung run is retried in a fresh interpreter, which must find a writer too)."""
    def go():
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and path.exists():
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:                 # ENXIO: nobody is reading it yet
                time.sleep(0.05)
                continue
            os.set_blocking(fd, True)
            try:
                os.write(fd, data)
            except OSError:
                pass
            os.close(fd)
            time.sleep(0.2)                 # the reader sees the end before a next writer opens
    threading.Thread(target=go, daemon=True).start()


@pytest.mark.parametrize("hostile", list(HOSTILE_INPUTS))
@pytest.mark.parametrize("command", list(rs.READING))
@pytest.mark.slow
def test_reading_a_hostile_input_keeps_every_promise(command, hostile, tmp_path):
    make, refuse = HOSTILE_INPUTS[hostile]
    if hostile == "directory" and command.startswith("lint"):
        refuse = False          # lint walks a directory (an empty one: a warning, exit 0), as ruff does
    path = make(tmp_path)
    if path is None:
        pytest.skip(f"cannot make a {hostile} here")
    argv, outputs, text = rs.reading_argv(command, path)
    if hostile in ("directory", "char-device-null", "char-device-zero",
                   "symlink-to-proc-environ", "proc-self-environ", "past-max-text-bytes"):
        outputs = [o for o in outputs if o != path]       # fmt must not rewrite what is not a regular file
    if hostile == "fifo-with-writer":    # the test's writer moves its times; it must stay a FIFO
        outputs = [*outputs, path]
    before = rs.snapshot(tmp_path)
    run = rs.run_guarded(cwd=tmp_path, argv=argv, memory=2 << 30)
    if hostile == "fifo-with-writer":
        assert stat.S_ISFIFO((tmp_path / path).lstat().st_mode), f"{argv}: the FIFO was replaced"
    rs.assert_kept(run, text_stdout=text, names=(path, os.path.basename(path)), refuse=refuse)
    assert not rs.touched(before, rs.snapshot(tmp_path), outputs)


@pytest.mark.slow
def test_a_hostile_input_through_a_real_process(tmp_path):
    """A handful through `python -m matc` itself: real descriptors, real argv."""
    rs.make_sparse(tmp_path / "huge.mat", MAX_TEXT_BYTES + 1)
    (tmp_path / "d.mat").mkdir()
    for argv in (["lint", "huge.mat"], ["compile", "d.mat"], ["fmt", "--check", "d.mat"],
                 ["import", "/proc/self/environ"]):
        run = rs.run_subprocess(argv, cwd=tmp_path, memory_bytes=2 << 30)
        rs.assert_kept(run, names=(argv[-1],), refuse=True)


def test_a_kind_by_extension_is_the_one_path_suffix_says():
    # read from the name without a Path (matc.system.inputs.kind_by_extension): the same answer
    for name in ("a.mat", "A.MAT", "d/x.json", "x.", ".mat", "d/.mat", "a/b.tar.bin", "a.mat/", "a.mat/.",
                 "a/..", "..", ".", "", "/", "noext", "a.b/c", "./a.mat", "/p/q.XML", "we.ird.verse"):
        assert inputs.kind_by_extension(name) == inputs.KIND_OF_EXTENSION.get(Path(name).suffix.lower()), name
