"""The numpy engine evaluates a band wider than BAND_POINTS points (a wide or
supersampled row) in cache-sized tiles, with the very pixels of one call."""
from __future__ import annotations

import numpy as np
import pytest

from matc.engines import bands as bake
from matc.engines.bands import BakeSettings, bake_array

SOURCE = '''material m {
    uv = geometry("map_u", "map_v", "")
    n = noise(perlin, uv * 9)
    c = ramp(n, channel: red, mode: smooth) { 0.0: rgb(0.1, 0.1, 0.12)  1.0: rgb(1, 0.5, 0.25) }
    output color(front: c * light(direct_and_ambient, falloff: 0.2), back: uv)
    output displacement(front: n * 0.02)
}
'''


@pytest.mark.parametrize("output,side,samples,precision", [
    ("color", "front", 1, "float32"), ("color", "front", 4, "float32"), ("color", "back", 9, "float64"),
    ("displacement", "front", 4, "float32")])
def test_tiles_give_the_pixels_of_one_evaluation(monkeypatch, output, side, samples, precision, material):
    m = material(SOURCE)
    s = BakeSettings(width=37, height=5, samples=samples, label=output, side=side, precision=precision)
    whole = bake_array(m, s)            # 37 x samples points a row: one evaluation per band
    calls = []
    real = bake.evaluate_roots

    def counted(*a, points, **k):
        calls.append(len(points["u"]))
        return real(*a, points=points, **k)

    monkeypatch.setattr(bake, "evaluate_roots", counted)
    monkeypatch.setattr(bake, "BAND_POINTS", 10)
    tiled = bake_array(m, s, band_points=1)         # a row a band, in tiles of 10 points
    assert max(calls) == 10 and sum(calls) == 37 * 5 * samples
    assert tiled.dtype == whole.dtype
    assert np.array_equal(tiled.view(np.uint8), whole.view(np.uint8))
