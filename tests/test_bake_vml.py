"""`matc bake` reads a VML scene's bitmap nodes itself: the texture fragment of
texturequad.vml bakes with the bitmap it names, no --bitmap needed, and gives
the same pixels as importing first and binding the exported image."""
from pathlib import Path

import pytest
from cli_support import matc as run_matc

SHARED = Path(__file__).resolve().parents[2] / "shared" / "vml"
if not SHARED.is_dir():
    SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "vml"


def matc(*args, cwd):
    return run_matc(*args, cwd=cwd, text=True)


def pixels(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    try:
        return inp.read_image("uint8")
    finally:
        inp.close()


@pytest.mark.skipif(not (SHARED / "texturequad.vml").exists(), reason="shared/vml samples not present")
def test_bake_vml_uses_its_bitmap(tmp_path):
    src = SHARED / "texturequad.vml"
    r = matc("bake", str(src), "--size", "8", "-q", "-o", "direct.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = matc("import", str(src), "-o", "tq.mat", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = matc("bake", "tq.mat", "--bitmap", "4=tq.n4.exr", "--size", "8", "-q", "-o", "imported.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    a, b = pixels(tmp_path / "direct.png"), pixels(tmp_path / "imported.png")
    assert (a == b).all()
    # The bitmap's top-left 4x4 block is red, its top-right block green (texturequad.vml).
    assert a[0, 0].tolist() == [255, 0, 0] and a[0, 7, 1] > 200 and a[0, 7, 0] == 0
