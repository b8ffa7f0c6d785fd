"""matc bake --gltf / --mtlx on the command line: what is refused before any
pixel is baked, with its exit status, and that nothing is written then."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from cli_support import matc

ROOT = Path(__file__).resolve().parent.parent
MARBLE = str(ROOT / "stdlib_materials" / "marble.mat")


def _refused(tmp_path, *args, code: str, status: int = 2) -> str:
    before = sorted(os.listdir(tmp_path))
    r = matc("bake", MARBLE, "--size", "8", "--engine", "numpy", *args, text=True, cwd=tmp_path)
    assert r.returncode == status, r.stderr
    assert f"[{code}]" in r.stderr and "Traceback" not in r.stderr
    assert sorted(os.listdir(tmp_path)) == before            # no map, no package, no temporary file
    return r.stderr


@pytest.mark.parametrize("option,name,wanted", [("--gltf", "m.json", ".gltf or .glb"), ("--mtlx", "m.xml", ".mtlx")])
def test_a_package_without_its_suffix(tmp_path, option, name, wanted):
    assert wanted in _refused(tmp_path, "-o", "m.png", option, name, code="E901")


def test_a_package_over_an_input(tmp_path):
    """A hard link to the source (found by identity) and the source by another name."""
    source = tmp_path / "m.mat"
    source.write_text(Path(MARBLE).read_text().replace('import "common.mat"',
                                                       f'import "{(ROOT / "stdlib_materials").as_posix()}/common.mat"'))
    os.link(source, tmp_path / "same.gltf")
    os.symlink("m.mat", tmp_path / "named.mtlx")
    for option, package in (("--gltf", "same.gltf"), ("--mtlx", "named.mtlx")):
        r = matc("bake", str(source), "-o", "m.png", "--size", "8", option, package, text=True, cwd=tmp_path)
        assert r.returncode == 2 and "an input of this run" in r.stderr and "[E900]" in r.stderr, r.stderr
        assert not (tmp_path / "m.png").exists()


def test_a_package_over_the_map_or_the_other_package(tmp_path):
    os.symlink("m.png", tmp_path / "m.gltf")                  # dangling: compared by name
    assert "the color map's file" in _refused(tmp_path, "-o", "m.png", "--gltf", "m.gltf", code="E900")
    os.symlink("p.gltf", tmp_path / "p.mtlx")
    assert "--gltf writes it too" in _refused(tmp_path, "-o", "m.png", "--gltf", "p.gltf", "--mtlx", "p.mtlx",
                                              code="E900")


def test_a_package_needs_a_directory(tmp_path):
    assert "does not exist" in _refused(tmp_path, "-o", "m.png", "--gltf", "no/m.gltf", code="E900")
