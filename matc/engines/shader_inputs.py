"""What a GPU engine hands the shader besides its code, whatever the API
(matc.engines.gl_compute on OpenGL, matc.engines.wgpu_compute on WebGPU):
the surface records of the ``points`` form, the RGBA texels of bitmaps and
the environment image, the environment's irradiance, and fd 2 kept quiet
while a driver loads."""
from __future__ import annotations

import contextlib
import os
import sys
from typing import Optional

from matc.display import display


def rgba(img, names):
    """The RGBA float32 texel array the shaders' bitmap interface wants:
    component k is the image channel that evaluate.Image.channel finds for
    ``names[k]`` (so a grey image serves R, G and B); missing channels read 0
    (alpha 1)."""
    import numpy as np

    h, w = img.height, img.width
    out = np.zeros((h, w, 4), dtype=np.float32)
    out[..., 3] = 1.0
    for k, name in enumerate(names):
        c = img.channel(name)
        if c is not None:
            out[..., k] = img.pixels[..., c]
    return out


def scene_texture(name: str, context) -> Optional[tuple]:
    """(RGBA texels, what they are, for messages) of the shader's texture
    ``name`` (``matc_env_image`` or ``matc_bitmap_<node>``); None for an
    environment image the context does not use."""
    from matc.engines.evaluate import _image
    from matc.imageio.read import load_environment

    if name == "matc_env_image":
        env = context.environment
        if env.kind != "image":
            return None
        img = load_environment(env.file or "")
        px = rgba(img, ("R", "G", "B", "A")) if img.pixels.shape[2] >= 3 else \
            rgba(img, ("color_r", "color_g", "color_b", "alpha"))
        return px, "the environment image"
    node = int(name.rsplit("_", 1)[1])
    return rgba(_image(context, node), ("color_r", "color_g", "color_b", "color_a")), f"the bitmap of node {node}"


def irradiance(material, context, dtype) -> list:
    """The image environment's nine irradiance coefficients, as the evaluator has them."""
    from matc.engines.evaluate import _Evaluator
    ev = _Evaluator(material, {}, context, dtype)
    return [tuple(float(c) for c in k) for k in ev.env_irradiance()]


def surface_records(material, points, context, layout, n):
    """(N, stride) float32 surface records from evaluator-style ``points``:
    ``layout`` lists each member's name, float count and geometry layer."""
    import numpy as np
    from matc.engines.evaluate import _Evaluator, _vec

    ev = _Evaluator(material, points, context, np.float32)
    cols = []
    for item in layout:
        member, k = item["member"], item["floats"]
        if member.startswith("layer_"):
            layer = item["layer"]
            vals = [ev.layer(layer, ch) for ch in range(3)]
        else:
            vals = list(_vec(points, member, (0.0, 0.0, 0.0)))
        for v in vals[:k]:
            cols.append(np.broadcast_to(np.asarray(v, dtype=np.float32), (n,)))
    return np.stack(cols, axis=1) if cols else np.zeros((n, 0), np.float32)


@contextlib.contextmanager
def quiet_stderr():
    """File descriptor 2 into a temporary file while a driver loads: EGL, Mesa
    and the Vulkan loader write their warnings ("libEGL warning: ...") straight
    to it, and looking for a driver must print nothing.  Yields a function
    giving the lines they wrote (for the reason when no driver comes of it)."""
    import tempfile
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):       # no descriptor 2 at all: nothing to keep quiet
        yield lambda: lines
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(4096).decode("utf-8", "replace")
            lines.extend(display(line.strip()) for line in text.splitlines() if line.strip())
