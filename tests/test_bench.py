"""matc bench: the grid, the error measures, the JSON and the command line."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cli_support import matc
import robust_support as rs

from matc.run import benchmark as bm
from matc.ir.context import BakeContext
from matc.diagnostics import MatcError

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"

WAVY = 'material wavy { output color(front: noise(perlin, geometry("map_u", "map_v", "") * 9)) }'
ALT = ('material alt { output color(front: alternative(noise(perlin, geometry("map_u", "map_v", "") * 5), '
       '#808080)) }')


def run_cli(*args, cwd=None):
    return matc(*args, cwd=cwd, text=True)


# --------------------------------------------------------------------------- measures


def test_compare_exact_and_known_errors():
    a = np.zeros((4, 4, 3))
    assert bm.compare(a, a) == (0.0, math.inf)
    b = a.copy()
    b[0, 0, 0] = 0.5
    err, psnr = bm.compare(b, a)
    assert err == 0.5
    assert psnr == pytest.approx(10 * math.log10(1 / (0.25 / 48)))


def test_compare_nan_and_inf():
    a = np.array([np.nan, np.inf, -np.inf, 1.0])
    assert bm.compare(a, a.copy()) == (0.0, math.inf)         # NaN = NaN, equal infinities equal
    err, psnr = bm.compare(np.array([np.nan, 0.0]), np.array([0.0, 0.0]))
    assert err == math.inf and psnr == -math.inf
    err, _ = bm.compare(np.array([np.inf]), np.array([-np.inf]))
    assert err == math.inf


def test_json_numbers_are_finite_or_named():
    assert bm._num(math.inf) == "inf" and bm._num(-math.inf) == "-inf" and bm._num(math.nan) == "nan"
    assert bm._num(1.5) == 1.5 and bm._num(None) is None


# --------------------------------------------------------------------------- the grid


def test_grid_rows_and_reference(compiled, tmp_path):
    m = compiled(WAVY, tmp_path)
    b = bm.run_bench(m, sizes=[16, 24], samples=[1, 4], memory="inline")
    assert b.alternatives == ("a",)
    assert len(b.rows) == 2 * (2 * 2 + 1)
    refs = [r for r in b.rows if r.reference]
    assert [(r.width, r.precision, r.samples) for r in refs] == [(16, "float64", 64), (24, "float64", 64)]
    for r in refs:
        assert r.max_abs_error == 0.0 and r.psnr_db == math.inf
    for r in b.rows:
        assert r.seconds > 0 and r.peak_mib is not None and r.peak_mib > 0
        if not r.reference:
            assert 0 < r.max_abs_error < 1 and math.isfinite(r.psnr_db) and r.psnr_db > 10
    # more samples come closer to the reference
    by = {(r.width, r.precision, r.samples): r for r in b.rows}
    assert by[(24, "float64", 4)].psnr_db > by[(24, "float64", 1)].psnr_db
    # float32 and float64 differ only by rounding at the same sampling
    assert abs(by[(24, "float32", 4)].psnr_db - by[(24, "float64", 4)].psnr_db) < 1.0


def test_alternatives_are_benchmarked_against_path_a(compiled, tmp_path):
    m = compiled(ALT, tmp_path)
    assert bm.uses_alternative(m, "color", "front", BakeContext())
    b = bm.run_bench(m, sizes=[16], samples=[1], precisions=["float64"], memory="off")
    assert b.alternatives == ("a", "b")
    rows = {(r.alternative, r.samples): r for r in b.rows}
    assert set(rows) == {("a", 1), ("b", 1), ("a", 64)}
    assert rows[("b", 1)].peak_mib is None
    # the grey fallback is much further from the noise than undersampling is
    assert rows[("b", 1)].max_abs_error > rows[("a", 1)].max_abs_error
    assert rows[("b", 1)].psnr_db < rows[("a", 1)].psnr_db


def test_constant_material_is_exact_everywhere(compiled, tmp_path):
    m = compiled("material g { output color(front: rgb(0.5, 0.25, 0.125)) }", tmp_path)
    b = bm.run_bench(m, sizes=[8], samples=[1, 4], memory="off")
    assert all(r.max_abs_error == 0.0 and r.psnr_db == math.inf for r in b.rows)


def test_bad_settings_are_diagnostics(compiled, tmp_path):
    m = compiled(WAVY, tmp_path)
    for kw in ({"samples": [3]}, {"sizes": [0]}, {"precisions": ["float16"]}, {"memory": "rss"}):
        with pytest.raises(MatcError) as e:
            bm.run_bench(m, **{"sizes": [8], "samples": [1], **kw})
        assert e.value.diagnostics[0].code == "E901"


def test_table_has_a_line_per_row(compiled, tmp_path):
    m = compiled(WAVY, tmp_path)
    b = bm.run_bench(m, sizes=[8], samples=[1], memory="off")
    text = bm.format_table(b, "m.mat")
    lines = text.splitlines()
    assert lines[0].startswith("matc bench: wavy (color, front) from m.mat; reference: float64, 64 samples")
    assert "PSNR dB" in lines[1]
    assert len(lines) == 2 + len(b.rows)
    assert lines[-1].endswith("inf  (reference)")


# --------------------------------------------------------------------------- the command


def test_cli_json_structure(tmp_path):
    src = tmp_path / "w.mat"
    src.write_text(WAVY, encoding="utf-8")
    r = run_cli("bench", str(src), "--format", "json", "--sizes", "16", "--samples", "1,4")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["format"] == "matc-bench" and doc["version"] == 1
    assert doc["material"] == "wavy" and doc["output"] == "color" and doc["side"] == "front"
    assert doc["reference"] == {"precision": "float64", "samples": 64, "alternative": "a"}
    assert doc["memory"] == "separate"
    keys = {"width", "height", "precision", "samples", "alternative", "seconds", "peak_mib", "max_abs_error",
            "psnr_db", "reference", "points"}
    assert len(doc["rows"]) == 5
    for row in doc["rows"]:
        assert set(row) == keys
        if row["reference"]:
            assert row["max_abs_error"] == 0 and row["psnr_db"] == "inf"
        else:
            assert isinstance(row["psnr_db"], float) and row["max_abs_error"] > 0
        assert row["points"] == 16 * 16 * row["samples"]


def test_cli_quick_table(tmp_path):
    r = run_cli("bench", str(STDLIB / "marble.mat"), "--quick")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 2 + 5 + 1 and all(l.startswith("64x64") for l in lines[2:-1])
    # marble's veins are sharp: how many samples depends on them, the form does not
    assert re.match(r"recommended for 1024x1024 8-bit: --samples \d+ --precision float32 --engine ", lines[-1])


@pytest.mark.parametrize("args, rc, code", [
    (["common.mat"], 2, "E901"),
    (["marble.mat", "--samples", "2"], 2, "E901"),
    (["marble.mat", "--label", "audio"], 1, "E701"),
    (["marble.mat", "--scene", "nope.json"], 2, "E702"),
    (["nope.mat"], 2, "E112"),
])
def test_cli_errors_are_diagnostics_not_tracebacks(args, rc, code):
    r = run_cli("bench", *args, "--sizes", "8", cwd=STDLIB)
    assert r.returncode == rc, r.stderr
    assert f"[{code}]" in r.stderr and "Traceback" not in r.stderr


def test_cli_bad_lists_are_usage_errors():
    for sizes in ("64y64", "64x", "0x4", ","):            # 64x64 is a size (W or WxH, as bake takes)
        r = run_cli("bench", str(STDLIB / "marble.mat"), "--sizes", sizes)
        assert r.returncode == 2 and "Traceback" not in r.stderr and "--sizes" in r.stderr, (sizes, r.stderr)


@pytest.mark.slow
def test_bench_memory_measures_each_case_in_a_child_of_its_own(capsys):
    import sys
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_memory
    finally:
        sys.path.pop(0)
    assert bench_memory.main(["--cases", "height,mipmap", "--sizes", "32,16"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("start (interpreter, imports") and "MiB" in lines[0]
    rows = [line.split() for line in lines[2:]]
    assert [(r[0], r[-4]) for r in rows] == [("height", "16"), ("height", "32"), ("mipmap", "16"), ("mipmap", "32")]
    assert all(r[-1].endswith("x") and float(r[-3]) > 30 for r in rows)     # a peak in MiB: a whole interpreter
    with pytest.raises(SystemExit):
        bench_memory.main(["--cases", "nonsense"])


def test_bench_escapes_a_material_name_from_json(tmp_path):
    """fuzz seed 300, json #4658: a JSON material named with an OSC title
    sequence reached bench's table header raw."""
    import json
    from matc import api
    red = api.compile(api.Source("material m { output color(front: rgb(1, 0, 0)) }\n", "m.mat"), target="json")
    doc = json.loads(red.output)
    doc["materials"][0]["name"] = "\x1b]0;pwned\x07\u202e"
    (tmp_path / "m.json").write_text(json.dumps(doc))
    r = rs.run_guarded(["bench", "m.json", "--sizes", "2", "--samples", "1", "--memory", "off",
                       "--precision", "float32"], cwd=tmp_path, timeout=120)
    assert r.status == 0, r.text
    assert b"\x1b" not in r.out and "\u202e".encode() not in r.out
    assert b"\\x1b]0;pwned\\x07" in r.out


def test_bench_shaders_times_each_form_against_the_budget(capsys):
    """The generation benchmark runs (it once imported a literal cache that had moved)."""
    import sys
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_shaders
    finally:
        sys.path.pop(0)
    status = bench_shaders.main(["--repeat", "1", "--material", "toon"])
    lines = capsys.readouterr().out.splitlines()
    row = lines[1].split()
    assert row[0] == "toon" and len(row) == 4 and all(float(t) > 0 for t in row[1:])
    worst = float(lines[-1].split()[3])
    assert worst == max(float(t) for t in row[1:]) and status == (0 if worst <= bench_shaders.BUDGET_MS else 1)
