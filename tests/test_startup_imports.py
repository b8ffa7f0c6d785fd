"""A fresh `matc bake` loads only what the bake needs before its first pixel:
what is made lazy for start-up time stays lazy (no timings here: what is
checked is which modules a fresh process loaded and what it computed)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Run in a fresh interpreter: a bake through the command, then what it loaded.
_BAKE = """
import json, sys
import matc.cli
try:
    matc.cli.main(["bake", sys.argv[1], "--size", "8", "--samples", "1", "-q", "-o", sys.argv[2]])
except SystemExit as e:
    assert e.code == 0, e.code
import matc.srgb
print(json.dumps({"modules": sorted(sys.modules),
                  "levels": matc.srgb.channel_to_linear.cache_info().currsize}))
"""


def _bake(tmp_path, source: str) -> dict:
    mat = tmp_path / "m.mat"
    mat.write_text(source)
    r = subprocess.run([sys.executable, "-c", _BAKE, str(mat), str(tmp_path / "m.exr")], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "m.exr").exists()
    return json.loads(r.stdout.splitlines()[-1])


def test_a_bake_without_a_scene_or_hex_literals_loads_neither_the_scene_reader_nor_decimal(tmp_path):
    got = _bake(tmp_path, 'material m { output color(front: clamp(geometry("map_u"), rgb(0, 0, 0), rgb(0.5, 0.25, 1))) }\n')
    assert "numpy" in got["modules"]        # the probe sees a real bake's imports
    loaded = {"matc.readers.scene", "matc.readers.schema_check", "decimal"} & set(got["modules"])
    assert not loaded, loaded
    assert got["levels"] == 0


def test_hex_literals_compute_only_their_own_levels(tmp_path):
    got = _bake(tmp_path, 'material m { output color(front: clamp(geometry("map_u"), #000000, #d9d9cc)) }\n')
    assert got["levels"] == 3               # 0x00, 0xd9, 0xcc of the 256


def test_json_safe_finds_every_character_past_ascii_and_only_those():
    from matc.display import _BEYOND_ASCII
    for o in [*range(0x300), 0xD7FF, 0xD800, 0xDFFF, 0xFFFF, 0x10000, 0x10FFFF]:
        assert bool(_BEYOND_ASCII.match(chr(o))) == (o >= 0x7F), hex(o)
