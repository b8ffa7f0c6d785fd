"""Tiled noise on a GL driver: the GLSL library's periodic lattice walks
against matc.engines.noise, bit for bit, and a tileable bake by the gl engine
against the numpy engine.  Skips cleanly without a GL 4.3 context."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from glsl_support import require_gl
from matc import api
from matc.ir.fragments import Material, Noise, NoiseType, Output, View
from matc.engines.bands import BakeSettings
from matc.ir.context import BakeContext
from matc.engines.evaluate import evaluate
from matc.semantics.noise import Tiling

STDLIB = Path(__file__).resolve().parent.parent / "matc" / "data" / "stdlib_materials"
pytestmark = pytest.mark.gl


@pytest.mark.parametrize("kind", [0, 1, 2, 3])
@pytest.mark.parametrize("tiling", [Tiling((5, 8, 1), (1.0, 1.0, 1.0)), Tiling((256, 3, 7), (1.0, 1.0909091, 1.0)),
                                    Tiling((1, 1, 1), (0.7, 1.3, 2.0))], ids=["periods", "scaled", "period-1"])
def test_tiled_noise_on_gl_is_the_numpy_noise(kind, tiling):
    require_gl()
    from matc.engines.gl_compute import evaluate_gl
    rng = np.random.default_rng(kind)
    n = 20000
    pts3 = np.concatenate([rng.uniform(-300, 300, (n, 3)), rng.uniform(-1e8, 1e8, (n // 4, 3)),
                           [[np.nan, 0, 0], [-256.0, 255.99998, -0.0], [3.4e38, -3.4e38, 1e-45]]]).astype(np.float32)
    m = Material("n", {1: View(), 2: Noise(NoiseType(kind), 1), 3: Output("color", 2)})
    pts = {"u": pts3[:, 0], "v": pts3[:, 1], "position": (0.0, 0.0, 0.0), "normal": (0.0, 0.0, 1.0),
           "eye": (0.0, 0.0, 1.0), "view": pts3}
    ctx = BakeContext(noise_tiling={2: tiling})
    got = evaluate_gl(m, points=pts, context=ctx)[:, 0]
    ref = evaluate(m, points=pts, context=ctx)[:, 0]
    assert not np.array_equal(ref, evaluate(m, points=pts)[:, 0]), "the tiling changes the noise"
    assert np.array_equal(np.isnan(got), np.isnan(ref))
    fin = np.isfinite(ref)
    assert (got[fin] == ref[fin]).all(), f"{(got[fin] != ref[fin]).sum()} values differ"


def test_a_tileable_bake_on_gl_is_the_numpy_bake():
    require_gl()
    def bake(engine):
        res = api.bake_texture(str(STDLIB / "marble.mat"), None,
                               settings=BakeSettings(width=64, height=64, engine=engine, tileable=True))
        assert res.pixels is not None, [d.message for d in res.diagnostics]
        return res.pixels
    assert np.array_equal(bake("gl"), bake("numpy"))
