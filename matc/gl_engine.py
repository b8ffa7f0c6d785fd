"""Run matc's GLSL on a real OpenGL driver: the compute-shader forms of
backends/glsl.py on a headless moderngl context (EGL; Mesa llvmpipe on the
CPU here, a GPU where there is one).

This is the ``gl`` bake engine and the test oracle for the GLSL back-end: the
same material, the same surface points, once through the numpy evaluator and
once through the driver.  numpy and moderngl are imported here only, never on
the ``matc compile`` path.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

from .diagnostics import MatcError, diag

_CONTEXT = None
_CONTEXT_ERROR: Optional[str] = None


class GlUnavailable(RuntimeError):
    """No OpenGL 4.3 context could be created (no EGL, no driver)."""


def gl_context():
    """A shared standalone moderngl context (EGL, GL 4.3 or later), created on
    first use.  Raises GlUnavailable with the reason when there is none."""
    global _CONTEXT, _CONTEXT_ERROR
    if _CONTEXT is not None:
        return _CONTEXT
    if _CONTEXT_ERROR is not None:
        raise GlUnavailable(_CONTEXT_ERROR)
    try:
        import moderngl
        ctx = moderngl.create_context(standalone=True, backend="egl", require=430)
    except Exception as e:      # moderngl raises plain Exceptions for driver trouble
        _CONTEXT_ERROR = f"no OpenGL 4.3 context through EGL: {e}"
        raise GlUnavailable(_CONTEXT_ERROR) from None
    _CONTEXT = ctx
    return ctx


def gl_available() -> tuple[bool, str]:
    try:
        ctx = gl_context()
    except GlUnavailable as e:
        return False, str(e)
    return True, ctx.info.get("GL_RENDERER", "?")


@dataclass
class Timings:
    compile_s: float = 0.0
    run_s: float = 0.0


class ShaderError(MatcError):
    pass


def _compile(source: str, timings: Optional[Timings]):
    ctx = gl_context()
    t0 = time.perf_counter()
    try:
        shader = ctx.compute_shader(source)
    except Exception as e:
        # A shader matc wrote that the driver refuses is matc's bug; say so plainly.
        raise ShaderError([diag("E901", f"the OpenGL driver refused the generated shader: {e}")]) from None
    if timings is not None:
        timings.compile_s += time.perf_counter() - t0
    return ctx, shader


def run_points(source: str, points, stride: int, timings: Optional[Timings] = None):
    """Run a ``points``-form shader over ``points`` ((N, stride) float32 surface
    records, laid out as its interface says); returns (N, 3) float32 values."""
    import numpy as np

    pts = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, stride)
    n = pts.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    if n == 0:
        return out
    ctx, shader = _compile(source, timings)
    t0 = time.perf_counter()
    # Bounded buffers: dispatch in chunks (also keeps each dispatch short, which
    # drivers with a watchdog need).
    chunk = 1 << 20
    bin_ = ctx.buffer(reserve=min(n, chunk) * stride * 4)
    bout = ctx.buffer(reserve=min(n, chunk) * 12)
    try:
        bin_.bind_to_storage_buffer(0)
        bout.bind_to_storage_buffer(1)
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            bin_.write(pts[s:e].tobytes())
            shader["matc_count"] = e - s
            shader.run((e - s + 63) // 64)
            out[s:e] = np.frombuffer(bout.read(size=(e - s) * 12), dtype=np.float32).reshape(-1, 3)
    finally:
        bin_.release()
        bout.release()
        shader.release()
    if timings is not None:
        timings.run_s += time.perf_counter() - t0
    return out
