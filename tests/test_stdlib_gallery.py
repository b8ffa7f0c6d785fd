"""The stdlib as a gallery of materials a person recognises: at least twenty,
each documented at its top (what it shows, its fragments, what it reads from
the scene, whether it tiles), formatted, baking with no options at all (the
bitmaps it needs ship beside it), with a pattern over the whole plane, and
tiling where its header says it does."""
from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import matc
from matc.compiler import compile_paths
from matc.ir import fragments as ir
from matc.engines.bands import BakeSettings
from matc.run.default_bitmaps import bitmap_nodes, default_bitmaps
from matc.run.seam import seam

ROOT = Path(__file__).resolve().parent.parent
STDLIB = ROOT / "matc" / "data" / "stdlib_materials"
MATERIALS = sorted(p for p in STDLIB.glob("*.mat") if p.name != "common.mat")
#: constant over the head-on bake plane: their variation is in view, normal or light
FLAT_ON_THE_PLANE = {"fog", "glass", "plain_gray", "rim", "toon"}
SMALL = BakeSettings(width=64, height=64, samples=1)


def _ids(paths):
    return [p.stem for p in paths]


def header(path: Path) -> list[str]:
    lines = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].strip())
    return lines


def paragraph(lines: list[str], key: str) -> str:
    """The header's text from ``key`` to the next key or blank line."""
    start = next(i for i, line in enumerate(lines) if line.startswith(key))
    got = [lines[start][len(key):]]
    for line in lines[start + 1:]:
        if not line or re.match(r"^[A-Z][a-z ]+:", line):
            break
        got.append(line)
    return " ".join(got).strip()


def test_at_least_twenty_materials():
    assert len(MATERIALS) >= 20, [p.name for p in MATERIALS]


@pytest.mark.parametrize("path", MATERIALS, ids=_ids(MATERIALS))
def test_header_says_what_it_shows_and_what_it_reads(path):
    lines = header(path)
    shows = lines[0]
    assert shows.startswith(f"{path.name}: "), "the first line names the file and what it shows"
    assert len(" ".join(lines[:lines.index("")]).split()) >= 9, "say what the material shows, in a sentence"
    assert paragraph(lines, "Fragments:")
    assert paragraph(lines, "Scene inputs:")
    assert re.match(r"(yes|no)\b", paragraph(lines, "Tiles:")), "Tiles: yes or no, and why"


@pytest.mark.parametrize("path", MATERIALS, ids=_ids(MATERIALS))
def test_header_names_the_bitmaps_it_ships(path):
    (m,) = compile_paths([str(path)]).program.materials
    inputs = paragraph(header(path), "Scene inputs:")
    for node in bitmap_nodes([m]):
        assert f"bitmaps/{node}.png" in inputs
        assert (STDLIB / "bitmaps" / f"{node}.png").is_file()


@pytest.mark.parametrize("path", [*MATERIALS, STDLIB / "common.mat"], ids=_ids([*MATERIALS, STDLIB / "common.mat"]))
def test_fmt_clean(path):
    got = matc.fmt(str(path))
    assert got.ok and got.text == path.read_text(encoding="utf-8")


@pytest.mark.parametrize("path", MATERIALS, ids=_ids(MATERIALS))
def test_bakes_without_options_and_covers_the_plane(path):
    """No scene, no --bitmap: each output bakes.  A material with a pattern has
    one in every quarter of the plane (wood's rings once filled only the
    bottom third)."""
    (m,) = compile_paths([str(path)]).program.materials
    for label in sorted({o.label for _, o in m.outputs()}):
        res = matc.bake_texture(str(path), settings=BakeSettings(label=label, width=64, height=64, samples=1))
        assert res.ok, [f"{d.code} {d.message}" for d in res.diagnostics]
        px = res.pixels
        assert px.shape[:2] == (64, 64) and np.isfinite(px).all()
        if label == "color":
            assert px.min() >= 0.0 and px.max() <= 1.0
        if label == "color" and path.stem not in FLAT_ON_THE_PLANE:
            for quarter in (px[:32, :32], px[:32, 32:], px[32:, :32], px[32:, 32:]):
                assert quarter.std() > 0.005, f"{path.stem}: a quarter of the plane is flat"


TILEABLE = [p for p in MATERIALS if "--tileable" in paragraph(header(p), "Tiles:")]


@pytest.mark.parametrize("path", TILEABLE, ids=_ids(TILEABLE))
def test_tiles_where_the_header_says_so(path):
    """The tiling analysis finds nothing that cannot tile, and the last column
    continues into the first, and the last row into the first, no more
    abruptly than neighbouring pixels inside differ.  (Four samples: at one,
    a hard edge's step depends on where the pixels fall on it, and brick's
    mortar line across the wrap came out 0.8% steeper than the largest
    inside.)"""
    settings = BakeSettings(width=64, height=64, samples=4, tileable=True)
    res = matc.bake_texture(str(path), settings=settings)
    assert res.ok
    assert not [d.message for d in res.diagnostics if d.code == "W720"], path.stem
    s = seam(res.pixels)
    assert s.tiles, (path.stem, s)


# --------------------------------------------------------------------------- bitmaps that ship


def test_shipped_bitmaps_are_what_the_script_makes(tmp_path):
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import make_stdlib_bitmaps
    finally:
        sys.path.pop(0)
    assert make_stdlib_bitmaps.main(["--out", str(tmp_path)]) == 0
    made = sorted(p.name for p in tmp_path.iterdir())
    assert made == sorted(p.name for p in (STDLIB / "bitmaps").iterdir())
    for name in made:
        assert (tmp_path / name).read_bytes() == (STDLIB / "bitmaps" / name).read_bytes()


def test_a_shipped_bitmap_is_bound_and_recorded():
    res = matc.bake_texture(str(STDLIB / "checker.mat"), settings=SMALL)
    assert res.ok
    assert res.shipped_bitmaps == (str((STDLIB / "bitmaps" / "4.png").resolve()),)
    assert {round(float(v), 2) for v in np.unique(res.pixels[..., 0])} >= {0.1, 0.85}   # navy and cream


def test_away_from_its_bitmaps_a_material_says_what_it_lacks(tmp_path):
    copy = tmp_path / "checker.mat"
    shutil.copy(STDLIB / "checker.mat", copy)
    res = matc.bake_texture(str(copy), settings=SMALL)
    assert [d.code for d in res.diagnostics] == ["E700"] and "--bitmap" in res.diagnostics[0].message
    prev = matc.render_preview(str(copy))
    assert [d.code for d in prev.diagnostics] == ["E700"]


def test_a_bitmaps_folder_beside_any_material_is_read(tmp_path):
    src = tmp_path / "mine.mat"
    src.write_text('material mine { output color(front: texture(12, geometry("map_u", "map_v", ""), '
                   'filtered: false)) }\n', encoding="utf-8")
    (tmp_path / "bitmaps").mkdir()
    shutil.copy(STDLIB / "bitmaps" / "4.png", tmp_path / "bitmaps" / "12.png")
    assert default_bitmaps(str(src), [12, 13]) == {12: str((tmp_path / "bitmaps" / "12.png").resolve())}
    assert matc.bake_texture(str(src), settings=SMALL).ok
    # standard input and in-memory sources have no folder
    assert default_bitmaps("-", [12]) == {} and default_bitmaps(matc.Source("", "mine.mat"), [12]) == {}


def test_bitmap_option_and_scene_win_over_a_shipped_bitmap(tmp_path):
    other = tmp_path / "grey.png"
    from matc.run.preview import write_image
    write_image(np.full((2, 2, 3), 0.5), str(other))
    res = matc.bake_texture(str(STDLIB / "checker.mat"), settings=SMALL,
                            context=matc.ContextOptions(bitmaps=[f"4={other}"]))
    assert res.ok and np.allclose(res.pixels, res.pixels[0, 0]), "the board is gone: the option's image is used"


def test_an_output_over_a_shipped_bitmap_is_refused(tmp_path):
    lib = tmp_path / "lib"
    shutil.copytree(STDLIB, lib)
    before = (lib / "bitmaps" / "4.png").read_bytes()
    res = matc.bake_texture(str(lib / "checker.mat"), str(lib / "bitmaps" / "4.png"), settings=SMALL)
    assert [d.code for d in res.diagnostics] == ["E900"]
    assert (lib / "bitmaps" / "4.png").read_bytes() == before


def test_texture_nodes_are_found_in_every_material():
    (m,) = compile_paths([str(STDLIB / "lod.mat")]).program.materials
    assert bitmap_nodes([m]) == {7}
    assert all(isinstance(f, ir.Fragment) for f in m.fragments.values())


def test_matc_build_records_a_shipped_bitmap_and_remakes_when_it_changes(tmp_path):
    import json
    from matc.build.plan import build
    lib = tmp_path / "lib"
    (lib / "materials" / "bitmaps").mkdir(parents=True)
    shutil.copy(STDLIB / "checker.mat", lib / "materials" / "checker.mat")
    shutil.copy(STDLIB / "common.mat", lib / "materials" / "common.mat")
    shutil.copy(STDLIB / "bitmaps" / "4.png", lib / "materials" / "bitmaps" / "4.png")
    (lib / "matc.toml").write_text('[build]\nout = "out/{material}_{map}_{size}.{ext}"\n\n[[build.target]]\n'
                                   'sources = ["materials/checker.mat"]\nmaps = ["color"]\nsizes = ["8"]\n'
                                   'formats = ["png"]\nsamples = 1\n')
    assert build(str(lib / "matc.toml"), jobs=1).exit_status() == 0
    rec = json.loads((lib / "out" / ".matc-build.json").read_text())
    (entry,) = rec["outputs"].values()
    assert "materials/bitmaps/4.png" in entry["inputs"]
    (lib / "materials" / "bitmaps" / "4.png").write_bytes((STDLIB / "bitmaps" / "7.png").read_bytes())
    plan = build(str(lib / "matc.toml"), dry_run=True)
    assert {why for _, why in plan.planned} == {"materials/bitmaps/4.png changed"}
