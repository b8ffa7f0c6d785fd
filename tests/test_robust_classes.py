"""The robustness suite of issue 8, by class rather than by case: every
command that reads materials x every hostile kind of input file; every
command that writes x every hostile kind of output path; broken standard
streams; signals during a write; sizes past each limit; undefined enum values
and deep nesting through every reader; JSON of every wrong type.

Each run must keep the promises of tests/robust_support.py (exit 0/1/2, no
internal error or traceback, bounded output with control characters
escaped, no environment leaked, no file touched but the output) and, where it
refuses, name the file or a location.  Runs are guarded (robust_support.
run_guarded) so a hang or a runaway allocation fails one test, not the session.
CI runs as root: device nodes are scratch nodes made in tmp_path, never /dev."""
import json
import math
import os
import re
import signal
import stat
import subprocess
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robust_support as rs
import cli_support

from matc.limits import MAX_NESTING, MAX_SAMPLES, MAX_TEXT_BYTES

ROOT = Path(__file__).resolve().parent.parent
LOCATION = re.compile(r":\d+:\d+:|\bline \d+|\bbyte \d+|\bat /")
POSIX = pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX only")
pytestmark = POSIX


def guarded(tmp_path, argv, stdin=b"", timeout=rs.HANG_SECONDS, memory=4 << 30):
    return rs.run_guarded(argv, stdin, timeout=timeout, memory=memory, cwd=tmp_path)


def assert_kept(run, *, input_bytes=0, text_stdout=True, names=(), refuse=False, leak_check=True):
    """The promises, with the failing run's command and stderr in the message."""
    why = f"{run.argv}: status {run.status}\n{run.err[:1500].decode('utf-8', 'replace')}"
    lint_text = run.argv[:1] == ["lint"] and not ({"json", "sarif"} & set(run.argv))
    found = rs.problems(run, input_bytes, check_stdout_controls=text_stdout, diagnostics_on_stdout=lint_text)
    assert not found, f"{found}\n{why}"
    if leak_check:
        leaked = rs.leaks(run, rs.environment_lines())
        assert leaked is None, f"the environment ({leaked}) is in the output\n{why}"
    if refuse:
        assert run.status in (1, 2), why
    if run.status != 0 and names:
        assert rs.mentions(run, *names) or LOCATION.search(run.text), \
            f"the diagnostic names neither the file nor a location\n{why}"


# --------------------------------------------------------------------------- commands that read materials

#: name -> (argv for input P, outputs it may write, whether its stdout is text)
READING = {
    "compile-bytes": (["compile", "P", "--target", "bytes"], (), False),
    "compile-json": (["compile", "P", "--target", "json"], (), True),
    "compile-glsl": (["compile", "P", "--target", "glsl"], (), True),
    "lint-text": (["lint", "P"], (), True),
    "lint-json": (["lint", "P", "--format", "json"], (), True),
    "lint-sarif": (["lint", "P", "--format", "sarif"], (), True),
    "lint-github": (["lint", "P", "--format", "github"], (), True),
    "import": (["import", "P"], (), True),
    "fmt": (["fmt", "P"], ("P",), True),
    "fmt-check": (["fmt", "--check", "P"], (), True),
    "bake": (["bake", "P", "-o", "out.png", "--size", "2", "-q"], ("out.png",), True),
    "preview": (["preview", "P", "-o", "p.png", "--size", "4", "--samples", "1"], ("p.png",), True),
    "bench": (["bench", "P", "--sizes", "2", "--samples", "1", "--memory", "off", "--precision", "float32"],
              (), True),
}


def _argv(name, path):
    argv, outputs, text = READING[name]
    return [path if a == "P" else a for a in argv], [path if o == "P" else o for o in outputs], text


def _dir(tmp):
    (tmp / "dir.mat").mkdir()
    return "dir.mat"


def _fifo(tmp):
    """A FIFO whose writer comes later: read as cat reads it (a FIFO with no
    writer is waited for until a signal: test_robust_inputs.py)."""
    if not rs.make_fifo(tmp / "pipe.mat"):
        return None
    _write_later(tmp / "pipe.mat", rs.GOOD_MAT.encode())
    return "pipe.mat"


def _null_device(tmp):
    return "null.mat" if rs.make_device(tmp / "null.mat", "null") else None


def _zero_device(tmp):
    return "zero.mat" if rs.make_device(tmp / "zero.mat", "zero") else None


def _environ_link(tmp):
    if not Path("/proc/self/environ").exists():
        return None
    os.symlink("/proc/self/environ", tmp / "env.mat")
    return "env.mat"


def _environ(tmp):
    return "/proc/self/environ" if Path("/proc/self/environ").exists() else None


def _empty(tmp):
    (tmp / "empty.mat").write_bytes(b"")
    return "empty.mat"


def _huge(tmp):
    rs.make_sparse(tmp / "huge.mat", MAX_TEXT_BYTES + 1)
    return "huge.mat"


def _bad_name(tmp):
    p = rs.non_utf8_name(tmp)
    if p is None:
        return None
    with open(os.fsencode(p), "w") as f:
        f.write(rs.GOOD_MAT)
    return os.path.basename(p)


def _controls(tmp):
    (tmp / "ctrl.mat").write_text('// \x1b]0;title\x07 \x1b[2J\n'
                                  'material m {\n  g = geometry("\x1b[31mred\x9b\u202e")\n'
                                  '  output color(front: g * rgb(1, 1, 1) \x07)\n}\n\x1b[0m\n')
    return "ctrl.mat"


#: name -> (maker, must the command refuse it)
HOSTILE_INPUTS = {
    "directory": (_dir, True), "fifo-with-writer": (_fifo, False), "char-device-null": (_null_device, True),
    "char-device-zero": (_zero_device, True), "symlink-to-proc-environ": (_environ_link, True),
    "proc-self-environ": (_environ, True), "empty": (_empty, False), "past-max-text-bytes": (_huge, True),
    "non-utf8-name": (_bad_name, False), "control-characters": (_controls, False),
}


def _write_later(path: Path, data: bytes, seconds: float = 120.0):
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
@pytest.mark.parametrize("command", list(READING))
@pytest.mark.slow
def test_reading_a_hostile_input_keeps_every_promise(command, hostile, tmp_path):
    make, refuse = HOSTILE_INPUTS[hostile]
    if hostile == "directory" and command.startswith("lint"):
        refuse = False          # lint walks a directory (an empty one: a warning, exit 0), as ruff does
    path = make(tmp_path)
    if path is None:
        pytest.skip(f"cannot make a {hostile} here")
    argv, outputs, text = _argv(command, path)
    if hostile in ("directory", "char-device-null", "char-device-zero",
                   "symlink-to-proc-environ", "proc-self-environ", "past-max-text-bytes"):
        outputs = [o for o in outputs if o != path]       # fmt must not rewrite what is not a regular file
    if hostile == "fifo-with-writer":    # the test's writer moves its times; it must stay a FIFO
        outputs = [*outputs, path]
    before = rs.snapshot(tmp_path)
    run = guarded(tmp_path, argv, memory=2 << 30)
    if hostile == "fifo-with-writer":
        assert stat.S_ISFIFO((tmp_path / path).lstat().st_mode), f"{argv}: the FIFO was replaced"
    assert_kept(run, text_stdout=text, names=(path, os.path.basename(path)), refuse=refuse)
    assert not rs.touched(before, rs.snapshot(tmp_path), outputs)


@pytest.mark.slow
def test_a_hostile_input_through_a_real_process(tmp_path):
    """A handful through `python -m matc` itself: real descriptors, real argv."""
    rs.make_sparse(tmp_path / "huge.mat", MAX_TEXT_BYTES + 1)
    (tmp_path / "d.mat").mkdir()
    for argv in (["lint", "huge.mat"], ["compile", "d.mat"], ["fmt", "--check", "d.mat"],
                 ["import", "/proc/self/environ"]):
        run = rs.run_subprocess(argv, cwd=tmp_path, memory_bytes=2 << 30)
        assert_kept(run, names=(argv[-1],), refuse=True)


# --------------------------------------------------------------------------- hostile outputs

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
    return guarded(tmp_path, [out if a == "O" else a for a in argv])


@pytest.mark.parametrize("command", list(WRITING))
def test_output_over_the_input_is_refused_and_the_input_kept(command, tmp_path):
    run = _write(tmp_path, command, "good.mat")
    assert_kept(run)
    assert (tmp_path / "good.mat").read_text() == rs.GOOD_MAT
    assert run.status == 2, run.err
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_directory_is_refused(command, tmp_path):
    (tmp_path / ("d" + WRITING[command][1])).mkdir()
    run = _write(tmp_path, command, "d" + WRITING[command][1])
    assert_kept(run, names=("d" + WRITING[command][1],))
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
    assert_kept(run)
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
    assert_kept(run)
    assert stat.S_ISFIFO((tmp_path / name).lstat().st_mode), "the FIFO was replaced"
    assert run.status in (0, 2)
    _no_temp_files(tmp_path)


@pytest.mark.parametrize("command", list(WRITING))
def test_output_a_symlink_keeps_the_link(command, tmp_path):
    ext = WRITING[command][1]
    (tmp_path / ("target" + ext)).write_bytes(b"old")
    os.symlink("target" + ext, tmp_path / ("link" + ext))
    run = _write(tmp_path, command, "link" + ext)
    assert_kept(run)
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
    assert_kept(run)
    assert run.status == 0, run.err
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    _no_temp_files(tmp_path)


# --------------------------------------------------------------------------- broken standard streams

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


# --------------------------------------------------------------------------- signals during a write

BIG_BAKE = ["bake", "m.mat", "-o", "out.exr", "--size", "2048", "--samples", "16", "-q"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.slow
def test_a_bake_interrupted_while_writing_leaves_no_temporary_file(sig, tmp_path):
    (tmp_path / "m.mat").write_text((ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat").read_text())
    p = cli_support.start(*BIG_BAKE, cwd=tmp_path, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if any(n.startswith(".out.exr") for n in os.listdir(tmp_path)):
            break
        time.sleep(0.005)
    else:
        p.kill()
        pytest.skip("the bake ended before its temporary file was seen")
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0, f"the bake went on after {sig.name} and exited 0"
    assert b"Traceback" not in err, err
    left = [n for n in os.listdir(tmp_path) if n != "m.mat"]
    assert left == [], f"left after {sig.name}: {left}"


# --------------------------------------------------------------------------- sizes past each limit

def _big_bitmap_vml(dims):
    return (f'<?xml version="1.0"?>\n<vml version="1.0">\n<node-bitmap id="n4" name="big">\n'
            f'<dimensions>{dims}</dimensions>\n<layers><layer-uint8 name="col_r">0 1 2 3</layer-uint8></layers>\n'
            '</node-bitmap>\n<node-material id="n1" name="m"><fragments>\n'
            '<fragment-texture id="f1"><bitmap>n4</bitmap><layer_r>col_r</layer_r></fragment-texture>\n'
            '<fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>\n'
            '</fragments></node-material>\n</vml>\n')


#: name -> (input file, its text, argv, whether the refusal is about the file: else an option's one-line reason)
LIMIT_CASES = {
    "bitmap-texels": ("big.vml", _big_bitmap_vml("65535 65535 65535"), ["import", "big.vml", "-o", "big.mat"]),
    "bitmap-texels-bake": ("big.vml", _big_bitmap_vml("65535 65535 65535"),
                           ["bake", "big.vml", "-o", "o.png", "--size", "2"]),
    "image-pixels": ("m.mat", rs.GOOD_MAT, ["bake", "m.mat", "-o", "o.png", "--size", "40000x40000"]),
    "preview-pixels": ("m.mat", rs.GOOD_MAT, ["preview", "m.mat", "-o", "o.png", "--size", "40000"]),
    "bench-pixels": ("m.mat", rs.GOOD_MAT, ["bench", "m.mat", "--sizes", "40000", "--samples", "1"]),
    "samples-past": ("m.mat", rs.GOOD_MAT, ["bake", "m.mat", "-o", "o.png", "--size", "1", "--samples",
                                            str(MAX_SAMPLES + 1)]),
    "samples-huge": ("m.mat", rs.GOOD_MAT, ["bake", "m.mat", "-o", "o.png", "--size", "1", "--samples",
                                            "1000000000000"]),
    "samples-negative": ("m.mat", rs.GOOD_MAT, ["bake", "m.mat", "-o", "o.png", "--size", "1", "--samples", "-4"]),
    "bench-samples-negative": ("m.mat", rs.GOOD_MAT, ["bench", "m.mat", "--sizes", "2", "--samples", "-4"]),
    "preview-samples-huge": ("m.mat", rs.GOOD_MAT, ["preview", "m.mat", "-o", "o.png", "--size", "1",
                                                    "--samples", "1000000000000"]),
    "nesting-past": ("n.mat", "material m {\n  output color(front: " + "(" * (MAX_NESTING + 1) + "1"
                     + ")" * (MAX_NESTING + 1) + ")\n}\n", ["lint", "n.mat"]),
    "import-name-300": ("i.mat", f'import "{"a" * 300}"\n' + rs.GOOD_MAT, ["compile", "i.mat"]),
}


@pytest.mark.parametrize("case", list(LIMIT_CASES))
@pytest.mark.slow
def test_past_a_limit_is_a_diagnostic(case, tmp_path):
    name, text, argv = LIMIT_CASES[case]
    (tmp_path / name).write_text(text)
    before = rs.snapshot(tmp_path)
    run = guarded(tmp_path, argv, memory=3 << 30)
    about_the_file = case.startswith(("bitmap", "nesting", "import"))
    assert_kept(run, input_bytes=len(text), names=(name,) if about_the_file else (), refuse=True)
    assert not rs.touched(before, rs.snapshot(tmp_path), ("big.mat", "big.n4.exr"))


def test_at_the_sample_limit_it_bakes(tmp_path):
    (tmp_path / "m.mat").write_text(rs.GOOD_MAT)
    at_limit = math.isqrt(MAX_SAMPLES) ** 2                     # the largest square the limit allows
    run = guarded(tmp_path, ["bake", "m.mat", "-o", "o.png", "--size", "1", "--samples", str(at_limit), "-q"])
    assert_kept(run)
    assert run.status == 0, run.err


# --------------------------------------------------------------------------- undefined enum values

def _golden_lines(name):
    lines = []
    for line in (ROOT / "tests/golden/wire" / name).read_text().splitlines():
        code, _, comment = line.partition("#")
        fields = code.replace("|", " ").split()
        if fields:
            lines.append((fields, line.split("  # ", 1)[-1] if "  # " in line else ""))
    return lines


def _bytes_with(kind: str, index: int, value: int) -> bytes:
    """A golden stream with field ``index`` of its first ``kind`` fragment set to ``value``."""
    for golden in sorted((ROOT / "tests/golden/wire").glob("*.hex")):
        lines = _golden_lines(golden.name)
        hit = next((k for k, (_, c) in enumerate(lines) if re.match(rf"#\d+ {kind} type=", c)), None)
        if hit is not None:
            fields = list(lines[hit][0])
            fields[index] = f"{value:02x}"
            lines[hit] = (fields, "")
            return bytes.fromhex("".join("".join(f) for f, _ in lines))
    pytest.skip(f"no golden stream has a {kind}")


ENUM_BYTES = {"blender-7": ("blender", 4, 7), "blender-9": ("blender", 4, 9), "light-128": ("light", 4, 128),
              "ramp-channel-93": ("ramp", 5, 93), "ramp-type-3": ("ramp", 4, 3), "noise-7": ("noise", 4, 7)}


def _json_with(kind: str, key: str, value):
    for golden in sorted((ROOT / "tests/golden/json").glob("*.json")):
        doc = json.loads(golden.read_text())
        for m in doc.get("materials", []):
            for f in m.get("fragments", []):
                if f.get("fragment") == kind and key in f:
                    f[key] = value
                    return json.dumps(doc).encode()
    pytest.skip(f"no golden JSON has a {kind} with {key}")


ENUM_JSON = {"blender-7": ("blender", "type", 7), "blender-bogus": ("blender", "type", "bogus"),
             "ramp-channel-93": ("ramp", "channel", 93), "ramp-type-bogus": ("ramp", "type", "wobbly"),
             "noise-7": ("noise", "type", 7), "light-128": ("light", "type", 128)}

ENUM_VML = '''<?xml version="1.0"?>
<vml version="1.0">
<node-material id="n1" name="m">
  <fragments>
    <fragment-output id="f0"><label>color</label><front>f1</front></fragment-output>
    <fragment-blender id="f1"><type>{blend}</type><data_a>f2</data_a><data_b>f3</data_b></fragment-blender>
    <fragment-color id="f2"><color>0.5 0.5 0.5</color></fragment-color>
    <fragment-light id="f3"><type>{light}</type><normal_falloff>0</normal_falloff></fragment-light>
  </fragments>
</node-material>
</vml>
'''
ENUM_VML_CASES = {"blend-bogus": ("VN_M_BLEND_BOGUS", "VN_M_LIGHT_DIRECT"), "blend-7": ("7", "VN_M_LIGHT_DIRECT"),
                  "light-128": ("VN_M_BLEND_MULTIPLY", "128"), "light-bogus": ("VN_M_BLEND_MULTIPLY", "VN_M_LIGHT_X")}
ENUM_MAT = {"noise": "material m { output color(front: noise(bogus, 1)) }\n",
            "light": "material m { output color(front: light(sideways)) }\n",
            "ramp-channel": "material m { output color(front: ramp(0.5, channel: purple) { 0: rgb(0,0,0) 1: rgb(1,1,1) }) }\n",
            "ramp-mode": "material m { output color(front: ramp(0.5, mode: wobbly) { 0: rgb(0,0,0) 1: rgb(1,1,1) }) }\n"}
ENUM_COMMANDS = {"compile": ["compile", "P", "--target", "json"], "lint": ["lint", "P"], "import": ["import", "P"],
                 "bake": ["bake", "P", "-o", "o.png", "--size", "2", "-q"]}


def _enum_inputs():
    for k, (kind, idx, v) in ENUM_BYTES.items():
        yield f"bytes-{k}", "e.bin", lambda kind=kind, idx=idx, v=v: _bytes_with(kind, idx, v)
    for k, (kind, key, v) in ENUM_JSON.items():
        yield f"json-{k}", "e.json", lambda kind=kind, key=key, v=v: _json_with(kind, key, v)
    for k, (b, l_) in ENUM_VML_CASES.items():
        yield f"vml-{k}", "e.vml", lambda b=b, l_=l_: ENUM_VML.format(blend=b, light=l_).encode()
    for k, src in ENUM_MAT.items():
        yield f"mat-{k}", "e.mat", lambda src=src: src.encode()


ENUM_INPUTS = {name: (file, make) for name, file, make in _enum_inputs()}


@pytest.mark.parametrize("command", list(ENUM_COMMANDS))
@pytest.mark.parametrize("case", list(ENUM_INPUTS))
def test_an_undefined_enum_value_is_a_located_error(case, command, tmp_path):
    file, make = ENUM_INPUTS[case]
    data = make()
    (tmp_path / file).write_bytes(data)
    argv = [file if a == "P" else a for a in ENUM_COMMANDS[command]]
    run = guarded(tmp_path, argv)
    assert_kept(run, input_bytes=len(data), text_stdout=True)
    assert run.status == 1, f"{argv}: status {run.status}\n{run.err.decode('utf-8', 'replace')}"
    assert LOCATION.search(run.text), f"no location in\n{run.text}"


# --------------------------------------------------------------------------- deep nesting

def _clamps(n):
    return "material m {\n  output color(front: " + "clamp(" * n + "rgb(1, 1, 1)" + ")" * n + ")\n}\n"


def _deep_bytes(n):
    """A graph of ``n`` nested clamps, as protocol bytes (compiled by matc itself)."""
    def make(tmp_path):
        (tmp_path / "src.mat").write_text(_clamps(n))
        run = guarded(tmp_path, ["compile", "src.mat", "--target", "bytes", "-O0", "-o", "deep.bin"], timeout=60)
        if run.status != 0:
            pytest.skip(f"matc cannot compile {n} nested clamps to make the input: {run.err[:200]!r}")
        (tmp_path / "src.mat").unlink()
        return "deep.bin"
    return make


def _text(name, text):
    def make(tmp_path):
        (tmp_path / name).write_text(text)
        return name
    return make


DEEP_INPUTS = {
    "mat-min-80000": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "min(" * 80000 + "1"
                           + ", 2)" * 80000 + ")\n}\n"),
    "mat-min-1600": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "min(" * 1600 + "1"
                          + ", 2)" * 1600 + ")\n}\n"),
    "mat-parens-at-limit": _text("d.mat", "material m {\n  output color(front: rgb(1,1,1) * " + "(" * MAX_NESTING
                                 + "1" + ")" * MAX_NESTING + ")\n}\n"),
    "mat-clamps-2000": _text("d.mat", _clamps(2000)),
    "mat-chain-20000": _text("d.mat", "material m {\n  x0 = rgb(1, 1, 1)\n" + "".join(
        f"  x{i} = x{i - 1} * x{i - 1}\n" for i in range(1, 20000)) + "  output color(front: x19999)\n}\n"),
    "json-arrays-100000": _text("d.json", '{"format": "matc-graph", "version": 1, "materials": '
                                + "[" * 100000 + "]" * 100000 + "}"),
    "json-objects-100000": _text("d.json", '{"format": "matc-graph", "version": 1, "materials": [{"name": "m", '
                                 '"fragments": [{"id": 1, "fragment": "color", "red": ' + '{"a": ' * 100000 + "0"
                                 + "}" * 100000 + "}]}]}"),
    "vml-elements-100000": _text("d.vml", '<?xml version="1.0"?><vml version="1.0">' + "<a>" * 100000
                                 + "</a>" * 100000 + "</vml>"),
    "bytes-clamps-200": _deep_bytes(200),
    "bytes-clamps-5000": _deep_bytes(5000),
}
DEEP_COMMANDS = {"compile-json": ["compile", "P", "--target", "json"], "compile-glsl": ["compile", "P", "--target",
                                                                                        "glsl"],
                 "lint": ["lint", "P"], "import": ["import", "P"], "fmt-check": ["fmt", "--check", "P"],
                 "bake": ["bake", "P", "-o", "o.png", "--size", "2", "-q"]}


@pytest.mark.parametrize("command", list(DEEP_COMMANDS))
@pytest.mark.parametrize("case", list(DEEP_INPUTS))
@pytest.mark.slow
def test_deep_nesting_is_handled_or_refused_with_a_diagnostic(case, command, tmp_path):
    if command == "fmt-check" and not case.startswith("mat-"):
        pytest.skip("fmt reads matc source only")
    path = DEEP_INPUTS[case](tmp_path)
    size = (tmp_path / path).stat().st_size
    argv = [path if a == "P" else a for a in DEEP_COMMANDS[command]]
    before = rs.snapshot(tmp_path)
    # 80,000 levels take fmt 14 s on a quiet 2-core machine: the guard is for runs that never end
    run = guarded(tmp_path, argv, timeout=120)
    assert_kept(run, input_bytes=size, names=(path,))
    assert not rs.touched(before, rs.snapshot(tmp_path), ("o.png",))


# --------------------------------------------------------------------------- JSON of every wrong type

WRONG_VALUES = {"list": [], "object": {}, "string": "x", "empty": "", "int": 7, "negative": -1, "float": 1.5,
                "huge": 10 ** 30, "bool": True, "null": None, "nested": [[{"a": []}]], "control": "\x1b[2J\x07"}
GOLDEN_JSON = json.loads((ROOT / "tests/golden/json/program.json").read_text())


def _json_places():
    """Every place in program.json: (label, path of keys)."""
    places = [("top-level", ())]

    def walk(v, path):
        if isinstance(v, dict):
            for k, x in v.items():
                places.append(("/".join(map(str, path + (k,))), path + (k,)))
                walk(x, path + (k,))
        elif isinstance(v, list):
            for i, x in enumerate(v[:2]):
                places.append(("/".join(map(str, path + (i,))), path + (i,)))
                walk(x, path + (i,))
    walk(GOLDEN_JSON, ())
    return places


def _replaced(path, value):
    doc = json.loads(json.dumps(GOLDEN_JSON))
    if not path:
        return value
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    return doc


def _json_run(tmp_path, doc, command):
    data = json.dumps(doc).encode()
    (tmp_path / "w.json").write_bytes(data)
    argv = {"compile": ["compile", "w.json", "--target", "json"], "lint": ["lint", "w.json", "--format", "sarif"],
            "import": ["import", "w.json"]}[command]
    return rs.run_inprocess(argv), len(data)


@pytest.mark.parametrize("command", ["compile", "lint", "import"])
@pytest.mark.parametrize("place", [label for label, _ in _json_places()])
@pytest.mark.slow
def test_json_of_every_wrong_type_at_every_place(place, command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = dict(_json_places())[place]
    for kind, value in WRONG_VALUES.items():
        run, size = _json_run(tmp_path, _replaced(path, value), command)
        assert_kept(run, input_bytes=size, names=("w.json",), leak_check=False)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(place=st.sampled_from([p for _, p in _json_places()]),
       value=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                          lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                                      max_size=3), max_leaves=8),
       command=st.sampled_from(["compile", "lint", "import"]))
@pytest.mark.slow
def test_json_any_value_anywhere(tmp_path_factory, place, value, command):
    tmp_path = tmp_path_factory.mktemp("j")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        run, size = _json_run(tmp_path, _replaced(place, value), command)
    finally:
        os.chdir(cwd)
    assert_kept(run, input_bytes=size, names=("w.json",), leak_check=False)


# --------------------------------------------------------------------------- control characters in every message field

CONTROL = "\x1b]0;t\x07\x1b[2J\x9b\u202e"
CONTROL_INPUTS = {
    "mat-string": ("c.mat", f'material m {{\n  output color(front: geometry("{CONTROL}"))\n}}\n'),
    "mat-label": ("c.mat", f'material m {{\n  output "{CONTROL}"(front: rgb(1, 1, 1))\n}}\n'),
    "mat-import": ("c.mat", f'import "{CONTROL}"\n' + rs.GOOD_MAT),
    "mat-stray": ("c.mat", f"material m {{\n  output color(front: rgb(1, 1, 1)) {CONTROL}\n}}\n"),
    "json-name": ("c.json", json.dumps({"format": "matc-graph", "version": 1, "materials": [
        {"name": CONTROL, "fragments": [{"id": 1, "fragment": "color", "red": CONTROL}]}]}, ensure_ascii=False)),
    "json-key": ("c.json", json.dumps({"format": "matc-graph", "version": 1, CONTROL: 1, "materials": []},
                                      ensure_ascii=False)),
    "vml-name": ("c.vml", ENUM_VML.format(blend="VN_M_BLEND_MULTIPLY", light="VN_M_LIGHT_DIRECT")
                 .replace('name="m"', f'name="{CONTROL}"').replace("<front>f1", f"<front>{CONTROL}")),
    "vml-tag": ("c.vml", ENUM_VML.format(blend="VN_M_BLEND_MULTIPLY", light="VN_M_LIGHT_DIRECT")
                .replace("</fragments>", "<fragment-\x1b[2Jx/></fragments>")),
}


@pytest.mark.parametrize("command", ["compile-json", "compile-glsl", "lint-text", "lint-json", "lint-sarif",
                                     "lint-github", "import", "fmt-check"])
@pytest.mark.parametrize("case", list(CONTROL_INPUTS))
def test_control_characters_are_printed_escaped(case, command, tmp_path, monkeypatch):
    if command == "fmt-check" and not case.startswith("mat-"):
        pytest.skip("fmt reads matc source only")
    monkeypatch.chdir(tmp_path)
    name, text = CONTROL_INPUTS[case]
    (tmp_path / name).write_bytes(text.encode("utf-8"))
    argv, _, _ = _argv(command, name)
    run = rs.run_inprocess(argv)
    assert_kept(run, input_bytes=len(text), names=(name,), leak_check=False)
