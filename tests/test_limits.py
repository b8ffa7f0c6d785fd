"""The limits of matc.limits, each just past and at the limit, through the
commands that reach them: a diagnostic or a one-line usage reason (never an
allocation that fails half-way), and a run at the limit that works."""
import math

import pytest

import robust_support as rs
from matc.limits import MAX_NESTING, MAX_SAMPLES


# --------------------------------------------------------------------------- sizes past each limit of matc.limits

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
    run = rs.run_guarded(cwd=tmp_path, argv=argv, memory=3 << 30)
    about_the_file = case.startswith(("bitmap", "nesting", "import"))
    rs.assert_kept(run, input_bytes=len(text), names=(name,) if about_the_file else (), refuse=True)
    assert not rs.touched(before, rs.snapshot(tmp_path), ("big.mat", "big.n4.exr"))


def test_at_the_sample_limit_it_bakes(tmp_path):
    (tmp_path / "m.mat").write_text(rs.GOOD_MAT)
    at_limit = math.isqrt(MAX_SAMPLES) ** 2                     # the largest square the limit allows
    run = rs.run_guarded(cwd=tmp_path, argv=["bake", "m.mat", "-o", "o.png", "--size", "1", "--samples", str(at_limit), "-q"])
    rs.assert_kept(run)
    assert run.status == 0, run.err
