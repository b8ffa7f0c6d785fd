"""The robustness harness: a forked run that hangs is tried again in a fresh
interpreter, whose result reads like a forked one."""
from __future__ import annotations

import robust_support as rs


def test_a_forked_hang_is_retried_in_a_fresh_interpreter(monkeypatch, tmp_path):
    monkeypatch.setattr(rs, "_run_forked_once", lambda *a: rs.Run(list(a[0]), status="hang", escaped="hang"))
    (tmp_path / "dir.mat").mkdir()
    run = rs.run_forked(["compile", "dir.mat"], cwd=tmp_path)
    assert run.status == 2 and b"is a directory" in run.err and run.err_written == len(run.err)
