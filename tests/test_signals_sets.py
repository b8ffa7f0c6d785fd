"""A signal during a texture-set bake (several maps being written at once):
exit 128 + n, every temporary file gone, every earlier map untouched."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

import cli_support

ROOT = Path(__file__).resolve().parent.parent
MARBLE = ROOT / "matc" / "data" / "stdlib_materials" / "marble.mat"
HANG = 180      # seconds: only a hang takes this long


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_a_signal_mid_set_removes_every_temporary_file(tmp_path, name):
    earlier = {m: f"earlier {m}".encode() for m in ("albedo", "color")}
    for m, data in earlier.items():
        (tmp_path / f"marble_{m}.png").write_bytes(data)
    proc = cli_support.start("bake", MARBLE, "--map", "albedo", "--map", "color", "-o", "{material}_{map}.png",
                             "--size", "4096", "--samples", "1", "-q", cwd=tmp_path)
    deadline = time.monotonic() + HANG
    while not any(".matc-tmp-" in p.name for p in tmp_path.iterdir()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the set never started writing"
        time.sleep(0.02)
    signum = getattr(signal, name)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + signum, err
    assert not [p.name for p in tmp_path.iterdir() if ".matc-tmp-" in p.name]
    for m, data in earlier.items():
        assert (tmp_path / f"marble_{m}.png").read_bytes() == data
    assert "Traceback" not in err.decode()
