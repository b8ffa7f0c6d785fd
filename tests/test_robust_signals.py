"""Signals during a write: a real ``matc bake`` subprocess, big enough to be
caught mid-write, is sent SIGTERM, SIGINT, SIGHUP or SIGKILL.  The three it
can catch end it with 128 + the signal's number, its temporary file gone and
the earlier output untouched; what SIGKILL leaves is removed by the next
run that writes the same file (and a bake interrupted while its temporary
file is there leaves none).  Times are bounded only to catch hangs."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

import cli_support

ROOT = Path(__file__).resolve().parent.parent
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
POSIX = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
TEMP = re.compile(r"^\.out\.exr\.matc-tmp-(\d+)-[0-9a-f]{8}\.exr$")
HANG = 180      # seconds: only a hang takes this long


def temps(d: Path) -> list[str]:
    return [p.name for p in d.iterdir() if ".matc-tmp-" in p.name]


def start_big_bake(tmp_path: Path) -> subprocess.Popen:
    return cli_support.start("bake", MARBLE, "-o", "out.exr", "--size", "8192", "-q", cwd=tmp_path)


def wait_for_temp(proc: subprocess.Popen, d: Path) -> str:
    """The temporary file's name, once the bake is writing it."""
    deadline = time.monotonic() + HANG
    while time.monotonic() < deadline:
        found = temps(d)
        if found:
            return found[0]
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.kill()
    pytest.fail("the bake never started writing")


@pytest.fixture
def earlier(tmp_path) -> bytes:
    data = b"an earlier output that must survive"
    (tmp_path / "out.exr").write_bytes(data)
    return data


@POSIX
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT", "SIGHUP"])
@pytest.mark.slow
def test_a_signal_mid_write_removes_the_temporary_file_and_exits_128_plus_n(tmp_path, earlier, name):
    signum = getattr(signal, name)
    proc = start_big_bake(tmp_path)
    tmp = wait_for_temp(proc, tmp_path)
    assert TEMP.match(tmp) and int(TEMP.match(tmp).group(1)) == proc.pid
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + signum, err
    assert temps(tmp_path) == []
    assert (tmp_path / "out.exr").read_bytes() == earlier
    assert err.decode().strip().splitlines() == [f"matc: interrupted by {name}; no output was left half-written"]


@POSIX
@pytest.mark.slow
def test_a_sigkill_leftover_is_obviously_matcs_and_the_next_run_removes_it(tmp_path, earlier):
    proc = start_big_bake(tmp_path)
    tmp = wait_for_temp(proc, tmp_path)
    proc.kill()
    proc.communicate(timeout=HANG)
    assert proc.returncode == -signal.SIGKILL
    assert temps(tmp_path) == [tmp] and (tmp_path / "out.exr").read_bytes() == earlier
    r = cli_support.process("bake", MARBLE, "-o", "out.exr", "--size", "8", "-q", cwd=tmp_path, timeout=HANG)
    assert r.returncode == 0, r.stderr
    assert temps(tmp_path) == []
    assert (tmp_path / "out.exr").read_bytes()[:4] == b"\x76\x2f\x31\x01"


@POSIX
def test_in_process_a_signal_becomes_interrupted_and_the_handlers_come_back(tmp_path):
    from matc.system.atomic import Interrupted, atomic_path
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    with pytest.raises(Interrupted) as caught:
        with atomic_path(str(tmp_path / "o.bin")) as tmp:
            Path(tmp).write_bytes(b"partial")
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)       # the handler runs long before this ends
    assert caught.value.exit_status == 143 and caught.value.name == "SIGTERM"
    assert list(tmp_path.iterdir()) == []
    assert {s: signal.getsignal(s) for s in before} == before


def test_writing_from_another_thread_installs_no_handlers(tmp_path):
    from matc.system.atomic import write_atomic
    errors = []

    def work():
        try:
            write_atomic(str(tmp_path / "o.bin"), b"data")
        except BaseException as e:       # noqa: BLE001 - reported below
            errors.append(e)

    t = threading.Thread(target=work)
    t.start()
    t.join(HANG)
    assert errors == [] and (tmp_path / "o.bin").read_bytes() == b"data"


@POSIX
def test_an_ignored_signal_stays_ignored_during_a_write(tmp_path):
    from matc.system.atomic import write_atomic
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)     # as under nohup
    try:
        write_atomic(str(tmp_path / "o.bin"), b"data")
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, old)


def test_a_signal_right_after_the_temporary_file_is_made_leaves_nothing(tmp_path, monkeypatch):
    """CI under load: SIGINT landed after _make_temp created the file and before
    it returned the name, so atomic_path did not know what to remove."""
    from matc.system import atomic
    real = atomic._make_temp

    def made_then_interrupted(directory, prefix, suffix):
        real(directory, prefix, suffix)
        raise atomic.Interrupted(2)

    monkeypatch.setattr(atomic, "_make_temp", made_then_interrupted)
    with pytest.raises(atomic.Interrupted):
        atomic.write_atomic(str(tmp_path / "out.json"), b"{}")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- a bake interrupted while it writes (the temporary file)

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


@POSIX
@pytest.mark.parametrize("name, command, what", [("SIGINT", "preview", "p.png"), ("SIGTERM", "preview", "a.gif"),
                                                 ("SIGTERM", "bake", "b.png")])
@pytest.mark.slow
def test_an_image_interrupted_while_its_bands_are_written_leaves_its_earlier_file(tmp_path, name, command, what):
    """matc preview opens its file before the first band is rendered (a still
    is written as its bands come, an animation's frames as they are made), as
    a bake does: a signal then leaves the earlier file as it was, no
    temporary file, and one line on standard error (libpng's complaint about
    the unfinished PNG it was told to close is not shown)."""
    signum = getattr(signal, name)
    earlier = b"an earlier image that must survive"
    (tmp_path / what).write_bytes(earlier)
    animate = ["--animate", "0:1", "--frames", "40"] if what.endswith(".gif") else []
    # a GIF's file opens once its first frame is made (a frame is written whole): small frames, many of them
    size = {"a.gif": ["--size", "256"], "p.png": ["--size", "2048"]}.get(what, ["--size", "4096", "-q"])
    proc = cli_support.start(command, MARBLE, "-o", what, *size, "--samples", "16", *animate, cwd=tmp_path)
    deadline = time.monotonic() + HANG
    while not temps(tmp_path):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + signum, err
    assert temps(tmp_path) == [] and sorted(p.name for p in tmp_path.iterdir()) == [what]
    assert (tmp_path / what).read_bytes() == earlier
    assert err.decode().strip().splitlines() == [f"matc: interrupted by {name}; no output was left half-written"]
