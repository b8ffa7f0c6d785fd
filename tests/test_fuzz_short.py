"""The short profile of bench/fuzz_all.py: a fixed seed, a few hundred cases
per reader (protocol bytes, matc JSON, VML, .mat source, scene files, command
lines), every promise checked (no internal error, no hang, bounded and escaped
output, no file touched but the output).  The long run is
``python bench/fuzz_all.py --count 100000``."""
import importlib.util
import io
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CASES_PER_READER = 100
SEED = 8


def _fuzz_all():
    spec = importlib.util.spec_from_file_location("fuzz_all", ROOT / "bench" / "fuzz_all.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_all", mod)
    spec.loader.exec_module(mod)
    return mod


fuzz_all = _fuzz_all()


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="the fuzzer's worker needs fork")
@pytest.mark.parametrize("reader", fuzz_all.READERS)
@pytest.mark.slow
def test_short_fuzz_profile_breaks_no_promise(reader, tmp_path):
    tally = fuzz_all.fuzz((reader,), count=CASES_PER_READER, seed=SEED, timeout=20.0, memory_gib=4.0,
                          failures_dir=tmp_path / "failures")
    text = io.StringIO()
    fuzz_all.report(tally, text)
    assert tally.cases[reader] == CASES_PER_READER, text.getvalue()
    assert tally.failed() == 0, f"replay with bench/fuzz_all.py --seed {SEED} --reader {reader} --case N\n" \
                                + text.getvalue()


def test_cases_are_reproducible_from_seed_reader_and_index():
    seeds = fuzz_all.load_seeds()
    for reader in fuzz_all.READERS:
        a = fuzz_all.make_case(reader, SEED, 17, seeds)
        b = fuzz_all.make_case(reader, SEED, 17, seeds)
        assert (a.argv, a.files, a.stdin) == (b.argv, b.files, b.stdin)


def test_the_harness_sees_a_broken_promise(tmp_path, monkeypatch):
    """The checks themselves: an internal error, a raw escape and a stray file
    are each reported (so a green run means something)."""
    import robust_support as rs
    run = rs.Run(["x"], status=2, err=b"matc: internal error: KeyError: 7\n\x1b[2J")
    kinds = {k for k, _ in rs.problems(run)}
    assert {"internal", "control"} <= kinds
    before = rs.snapshot(tmp_path)
    (tmp_path / ".out.exr.tmp1.exr").write_bytes(b"x")
    assert rs.touched(before, rs.snapshot(tmp_path), ("out.exr",))
    assert rs.problems(rs.Run(["x"], status=0, out_written=10 ** 7), input_bytes=10)[0][0] == "unbounded"


def _child(code: str):
    import subprocess
    return subprocess.Popen([sys.executable, "-c", code])


@pytest.mark.parametrize("code, says, stall", [
    ("while True: pass", "CPU s (bound", 1000.0),        # busy: its CPU time passes the bound
    ("import time; time.sleep(60)", "blocked", 0.5),    # blocked: past the bound, its CPU time stands still
])
def test_a_case_is_hung_by_cpu_time_or_by_the_clock_when_blocked(code, says, stall, monkeypatch):
    import multiprocessing
    import time
    monkeypatch.setattr(fuzz_all, "STALL_SECONDS", stall)
    if fuzz_all._cpu_seconds(__import__("os").getpid()) is None:
        pytest.skip("psutil is not installed: the clock alone decides")
    mine, _theirs = multiprocessing.Pipe()
    proc = _child(code)
    try:
        started = time.monotonic()
        late = fuzz_all._late(mine, proc.pid, (started, fuzz_all._cpu_seconds(proc.pid)), 0.3)
    finally:
        proc.kill()
        proc.wait()
    assert late is not None and says in late, late


def test_a_case_that_answers_is_not_hung():
    import multiprocessing
    import time
    mine, theirs = multiprocessing.Pipe()
    theirs.send(("done",))
    assert fuzz_all._late(mine, __import__("os").getpid(), (time.monotonic(), 0.0), 5.0) is None


@pytest.mark.parametrize("argv, seconds", [
    (["bake", "-", "--samples", "64", "-o", "o.png"], 1024 * 1024 * 64 * 0.5e-6),    # the default size, 64 samples
    (["bake", "m.mat", "--size=3x2", "--samples", "4"], 24 * 0.5e-6),
    (["preview", "m.mat", "--samples", "1024"], 256 * 256 * 1024 * 0.5e-6),
    (["bake", "m.mat", "--samples", "1000000000000"], 0.0),      # refused before any work
    (["bake", "m.mat", "--size", "x"], 0.0),
    (["lint", "m.mat"], 0.0),
])
def test_the_bound_grows_with_the_samples_a_command_asks_for(argv, seconds):
    assert fuzz_all.work_allowance(argv) == pytest.approx(seconds)


def test_each_built_in_a_case_calls_allows_its_most_ramp_points_of_output():
    from matc.frontend.approximate import MAX_POINTS_PER_CALL
    src = b"material m { b0 = cos(uv)  b1 = sqrt (b0) + pow(b0, 2)  out = cosine  output color(front: b1) }"
    case = fuzz_all.Case("builtin", 0, ["compile", "m.mat"], {"m.mat": src})
    assert fuzz_all.ramp_allowance(case) == 3 * MAX_POINTS_PER_CALL * fuzz_all.BYTES_PER_RAMP_POINT
    # builtin #8314: cos(uv) at --approx-error 1e-6 is 137 KB of GLSL for 211 bytes of source
    assert 137_139 <= fuzz_all.rs.data_bound(211) + fuzz_all.ramp_allowance(case) // 3
