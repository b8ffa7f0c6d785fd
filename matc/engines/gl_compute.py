"""Run matc's GLSL on a real OpenGL driver: the compute-shader forms of
matc.backends.glsl on a headless moderngl context (EGL; Mesa llvmpipe on the
CPU here, a GPU where there is one).

This is the ``gl`` bake engine and the test oracle for the GLSL back-end: the
same material, the same surface points, once through the numpy evaluator and
once through the driver.  numpy and moderngl are imported here only, never on
the ``matc compile`` path.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.engines.shader_inputs import quiet_stderr as _quiet_stderr, surface_records as _records

_CONTEXT = None
_CONTEXT_ERROR: Optional[str] = None
_CONTEXT_THREAD: Optional[int] = None      # EGL makes the context current on the thread that made it
_CONTEXT_PID: Optional[int] = None         # and it is of no use in a forked child


class GlUnavailable(RuntimeError):
    """No OpenGL 4.3 context could be created (no EGL, no driver)."""


def gl_context():
    """A shared standalone moderngl context (EGL, GL 4.3 or later), created on
    first use.  Raises GlUnavailable with the reason when there is none."""
    global _CONTEXT, _CONTEXT_ERROR, _CONTEXT_THREAD, _CONTEXT_PID
    if _CONTEXT is not None:
        if _CONTEXT_PID != os.getpid():
            # A forked child inherits the context but not the driver's threads:
            # a dispatch there would wait for ever.
            raise GlUnavailable("the GL context was made before this process forked")
        return _CONTEXT
    if _CONTEXT_ERROR is not None:
        raise GlUnavailable(_CONTEXT_ERROR)
    with _quiet_stderr() as said:
        try:
            import moderngl
            ctx = moderngl.create_context(standalone=True, backend="egl", require=430)
        except Exception as e:      # moderngl raises plain Exceptions for driver trouble
            ctx, error = None, e
    if ctx is None:
        extra = " ".join(said()[-1:])
        _CONTEXT_ERROR = f"no OpenGL 4.3 context through EGL: {error}" + (f" ({extra})" if extra else "")
        raise GlUnavailable(_CONTEXT_ERROR) from None
    _CONTEXT, _CONTEXT_THREAD, _CONTEXT_PID = ctx, threading.get_ident(), os.getpid()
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


class GlFailure(MatcError):
    """The driver reported an error, or the bake needs more than its limits
    allow: E901, and under ``--engine auto`` numpy bakes instead (``reason``:
    what went wrong, without the advice, for auto's note)."""

    def __init__(self, reason: str):
        super().__init__([diag("E901", f"--engine gl: {reason}; use --engine numpy")])
        self.reason = reason

    def __reduce__(self):
        return GlFailure, (self.reason,)



def check_gl(ctx, doing: str) -> None:
    """Raise GlFailure if the driver recorded an error (glGetError) since the
    last check.  GL reports a call it refuses only there, and goes on: a
    texture it would not make reads back as garbage, so every call that can
    fail is followed by this."""
    errors = []
    for _ in range(8):                  # one flag per kind of error; a few at most
        error = ctx.error
        if error == "GL_NO_ERROR":
            break
        errors.append(error)
    if errors:
        raise GlFailure(f"the OpenGL driver failed {doing} ({', '.join(errors)})")


def clear_gl_errors(ctx) -> None:
    """Forget what an earlier, failed call left flagged (GL keeps an error
    until it is read): a bake or an evaluation reports only its own."""
    for _ in range(64):
        if ctx.error == "GL_NO_ERROR":
            break


@dataclass(frozen=True)
class GlLimits:
    """What the driver can do at once (the bake splits its work to fit)."""
    texture: int            # GL_MAX_TEXTURE_SIZE: an image's width and height, in texels
    groups: tuple           # GL_MAX_COMPUTE_WORK_GROUP_COUNT: work groups per dispatch, per axis
    storage: int            # GL_MAX_SHADER_STORAGE_BLOCK_SIZE: bytes one storage buffer binding may hold


_LIMITS: dict = {}      # context id -> GlLimits


def gl_limits() -> GlLimits:
    """The shared context's limits (read once).  GL promises at least 16384,
    65535 and 2**27 (GL 4.3); a driver that reports less is believed."""
    ctx = gl_context()
    got = _LIMITS.get(id(ctx))
    if got is None:
        info = ctx.info
        groups = tuple(int(g) for g in info.get("GL_MAX_COMPUTE_WORK_GROUP_COUNT", (65535,) * 3))
        got = _LIMITS[id(ctx)] = GlLimits(int(info.get("GL_MAX_TEXTURE_SIZE", 16384)), groups,
                                          int(info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE", 1 << 27)))
    return got


def image_tiles(width: int, height: int, local=None) -> list:
    """(x0, y0, x1, y1) tiles of a width x height image, row by row, each an
    image the driver can make and fill in one dispatch (gl_limits)."""
    from matc.backends.glsl import LOCAL_SIZE
    lx, ly = local or LOCAL_SIZE
    lim = gl_limits()
    tw = max(1, min(lim.texture, lim.groups[0] * lx))
    th = max(1, min(lim.texture, lim.groups[1] * ly))
    return [(x0, y0, min(width, x0 + tw), min(height, y0 + th))
            for y0 in range(0, height, th) for x0 in range(0, width, tw)]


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


# --------------------------------------------------------------------------- materials

_PROGRAMS: dict = {}     # shader source -> compiled ComputeShader (bakes run band after band)


def _shader(source: str, timings: Optional[Timings]):
    got = _PROGRAMS.get(source)
    if got is None:
        ctx, got = _compile(source, timings)
        if len(_PROGRAMS) > 32:
            for sh in _PROGRAMS.values():
                sh.release()
            _PROGRAMS.clear()
        _PROGRAMS[source] = got
    return gl_context(), got


def _texture(ctx, pixels, what: str):
    """A sampled rgba32f texture of ``pixels``: one image, so it must fit the
    driver's texture size (GlFailure says so; auto bakes with numpy)."""
    import numpy as np

    h, w = pixels.shape[:2]
    limit = gl_limits().texture
    if w > limit or h > limit:
        raise GlFailure(f"{what} is {w}x{h}, larger than the OpenGL driver's texture size limit of "
                       f"{limit}x{limit}")
    tex = ctx.texture((w, h), 4, np.ascontiguousarray(pixels, dtype=np.float32).tobytes(), dtype="f4")
    check_gl(ctx, f"to make a texture of {what}")
    return tex


def _bind_scene(shader, interface, material, context, dtype):
    """Textures and the uniforms the shader's initialisers cannot hold (they
    come from files): bitmaps, the environment image and its irradiance."""
    import moderngl
    from matc.engines.shader_inputs import irradiance, scene_texture

    ctx = gl_context()
    # Every uniform's value, set explicitly: initialisers cannot hold NaN, and
    # drivers need not keep the sign of a zero in them.
    for u in interface["uniforms"] + interface.get("compute", {}).get("uniforms", []):
        if u.get("value") is not None and u["name"] in shader:
            v = u["value"]
            shader[u["name"]].value = [tuple(x) for x in v] if u.get("array") else \
                (tuple(v) if isinstance(v, list) else v)
    textures = []
    unit = 0
    for u in interface["uniforms"]:
        name = u["name"]
        if u["type"] != "sampler2D" or name not in shader:
            continue
        got = scene_texture(name, context)
        if got is None:
            continue
        tex = _texture(ctx, *got)
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.use(location=unit)
        shader[name] = unit
        textures.append(tex)
        unit += 1
    if "matc_env_irradiance" in shader and context.environment.kind == "image":
        shader["matc_env_irradiance"].value = irradiance(material, context, dtype)
    return textures


def evaluate_gl(material, output: str = "color", side: str = "front", *, points, context=None,
                timings: Optional[Timings] = None):
    """evaluate.evaluate, on the OpenGL driver: the same material, points and
    context, through the ``points`` compute shader.  float32 only.  Raises
    MatcError as evaluate does (E700 missing layer or bitmap, E701 no such
    output side), GlUnavailable without a GL 4.3 context."""
    from matc.ir.context import BakeContext
    from matc.engines.evaluate import check_context, output_root

    context = context or BakeContext()
    output_root(material, output, side)
    problems = check_context(material, output, side, context, points)
    if problems:
        raise MatcError(problems)
    clear_gl_errors(gl_context())
    shader = _PointsShader(material, output, side, context, timings)
    try:
        return shader(points, timings)
    finally:
        shader.close()


class _PointsShader:
    """The ``points`` form of one output side, emitted, compiled and bound once."""

    def __init__(self, material, output, side, context, timings=None):
        import numpy as np
        from matc.backends.glsl import emit_glsl
        from matc.ir.fragments import Program

        res = emit_glsl(Program((material,)), form="points", material=material.name, output=output,
                        side=side, context=context)
        info = res.interface["points"]
        layers = {l["member"]: l["layer"] for l in res.interface["layers"]}
        self.layout = [dict(item, layer=layers.get(item["member"])) for item in info["points"]["layout"]]
        self.stride = info["points"]["stride_floats"]
        self.material, self.context = material, context
        self.ctx, self.shader = _shader(res.source, timings)
        self.textures = _bind_scene(self.shader, res.interface, material, context, np.float32)

    def __call__(self, points, timings=None):
        import numpy as np

        n = len(np.atleast_1d(points["u"]))
        records = _records(self.material, points, self.context, self.layout, n)
        return _run(self.ctx, self.shader, records, self.stride, timings)

    def close(self):
        for t in self.textures:
            t.release()
        self.textures = []


_POINTS_LOCAL = 64         # the points form's local size (matc.backends.glsl)


def _points_chunk(stride: int) -> int:
    """Points per dispatch: 2**20, fewer where a storage buffer of their
    records (``stride`` floats each) or of their colours would pass the
    driver's block size, or their work groups its group count."""
    lim = gl_limits()
    return max(1, min(1 << 20, lim.storage // (4 * max(3, stride)), lim.groups[0] * _POINTS_LOCAL))


def _run(ctx, shader, records, stride, timings):
    import numpy as np

    n = records.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    if n == 0:
        return out
    t0 = time.perf_counter()
    chunk = _points_chunk(stride)
    bin_ = ctx.buffer(reserve=max(4, min(n, chunk) * stride * 4))
    bout = ctx.buffer(reserve=min(n, chunk) * 12)
    try:
        check_gl(ctx, "to make the points' storage buffers")
        bin_.bind_to_storage_buffer(0)
        bout.bind_to_storage_buffer(1)
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            if stride:
                bin_.write(np.ascontiguousarray(records[s:e]).tobytes())
            if "matc_count" in shader:
                shader["matc_count"] = e - s
            shader.run((e - s + _POINTS_LOCAL - 1) // _POINTS_LOCAL)
            got = np.frombuffer(bout.read(size=(e - s) * 12), dtype=np.float32).reshape(-1, 3)
            check_gl(ctx, f"to evaluate {e - s} points")
            out[s:e] = got
    finally:
        bin_.release()
        bout.release()
    if timings is not None:
        timings.run_s += time.perf_counter() - t0
    return out


def bake_image_gl(material, output: str = "color", side: str = "front", *, width: int, height: int,
                  context=None, timings: Optional[Timings] = None):
    """The ``compute`` form as shipped: one dispatch writing a width x height
    rgba32f image (row 0 at the top), read back as (height, width, 3) float32.
    One sample per pixel, the bake plane of evaluate.plane_points."""
    import numpy as np
    from matc.backends.glsl import LOCAL_SIZE, emit_glsl
    from matc.ir.context import BakeContext
    from matc.ir.fragments import Program

    context = context or BakeContext()
    res = emit_glsl(Program((material,)), form="compute", material=material.name, output=output,
                    side=side, context=context)
    if image_tiles(width, height) != [(0, 0, width, height)]:
        raise GlFailure(f"the compute form as shipped fills one image, and {width}x{height} passes the OpenGL "
                       "driver's limits (the bake engine splits it; this oracle does not)")
    ctx, shader = _shader(res.source, timings)
    textures = _bind_scene(shader, res.interface, material, context, np.float32)
    img = ctx.texture((width, height), 4, dtype="f4")
    try:
        check_gl(ctx, f"to make a {width}x{height} image")
        t0 = time.perf_counter()
        img.bind_to_image(0, read=False, write=True)
        lx, ly = LOCAL_SIZE
        shader.run((width + lx - 1) // lx, (height + ly - 1) // ly)
        data = np.frombuffer(img.read(), dtype=np.float32).reshape(height, width, 4)[..., :3].copy()
        check_gl(ctx, f"to bake a {width}x{height} image")
        if timings is not None:
            timings.run_s += time.perf_counter() - t0
        return data
    finally:
        img.release()
        for t in textures:
            t.release()


# --------------------------------------------------------------------------- the bake engine

#: Set to 0 (or off, no, false) to make GL unavailable to matc: auto bakes with numpy
#: and --engine gl says why (tests use it; so can a machine whose driver misbehaves).
GL_SWITCH = "MATC_GL"

#: Points per band of a GL bake: one dispatch and one read-back each, so bigger
#: than numpy's cache-sized bands; 4 MiB of rgba32f read back at a time.
GL_BAND_POINTS = 1 << 18


def gl_refusal() -> Optional[str]:
    """Why matc cannot use GL here (None: it can).  Cheap after the first call,
    never raises and never prints: $MATC_GL=0, moderngl missing, no EGL, no
    GL 4.3 context, a context made on another thread or before a fork."""
    if os.environ.get(GL_SWITCH, "").strip().lower() in ("0", "off", "no", "false"):
        return f"turned off by ${GL_SWITCH}"
    if _CONTEXT_THREAD is not None and _CONTEXT_THREAD != threading.get_ident():
        return "the GL context belongs to another thread"
    ok, why = gl_available()
    return None if ok else why


def _unusable(settings) -> Optional[str]:
    if settings.precision != "float32":
        return f"it computes in float32 (GLSL float), not {settings.precision}"
    return gl_refusal()


class _ComputeBands:
    """One bake through the ``compute`` form, compiled once and dispatched band
    by band (samples == 1).  The shipped form fills an image the size of the
    bake; here its main is renamed and a new one offsets each invocation by the
    tile's first pixel, so tiles of any size give the same pixels as one
    dispatch over the whole plane, and memory stays bounded.  A band wider or
    taller than the driver can make an image, or dispatch work groups, is
    baked in tiles (image_tiles)."""

    def __init__(self, material, settings, context):
        import numpy as np
        from matc.backends.glsl import LOCAL_SIZE, emit_glsl
        from matc.ir.fragments import Program

        res = emit_glsl(Program((material,)), form="compute", material=material.name, output=settings.label,
                        side=settings.side, context=context)
        info = res.interface["compute"]
        self.shader = _shader(_banded(res.source, info["image"]["name"], info["function"]), None)[1]
        self.textures = _bind_scene(self.shader, res.interface, material, context, np.float32)
        self.width, self.height = settings.width, settings.height
        self.local = LOCAL_SIZE
        self.images: dict = {}          # tile (width, height) -> rgba32f texture
        self.description = f"compute form, {gl_context().info.get('GL_RENDERER', '?')}"

    def __call__(self, rows):
        import numpy as np

        y0, y1 = rows
        out = np.empty((y1 - y0, self.width, 3), dtype=np.float32)
        for x0, t0, x1, t1 in image_tiles(self.width, y1 - y0, self.local):
            out[t0:t1, x0:x1] = self._tile(x0, y0 + t0, x1 - x0, t1 - t0)
        return out

    def _tile(self, x0: int, y0: int, w: int, h: int):
        import numpy as np

        ctx = gl_context()
        img = self.images.get((w, h))
        if img is None:
            img = self.images[(w, h)] = ctx.texture((w, h), 4, dtype="f4")
            check_gl(ctx, f"to make a {w}x{h} image")
        img.bind_to_image(0, read=False, write=True)
        for name, value in ((_ORIGIN, (x0, y0)), (_WHOLE, (self.width, self.height))):
            if name in self.shader:         # a material that ignores the surface needs neither
                self.shader[name].value = value
        lx, ly = self.local
        self.shader.run((w + lx - 1) // lx, (h + ly - 1) // ly)
        rgba = np.empty((h, w, 4), dtype=np.float32)
        img.read_into(rgba)
        check_gl(ctx, f"to bake a {w}x{h} tile at ({x0}, {y0})")
        return rgba[..., :3]

    def close(self):
        for t in (*self.textures, *self.images.values()):
            t.release()
        self.textures, self.images = [], {}


_ORIGIN, _WHOLE = "matc_band_origin", "matc_band_whole"
_BAKE_SURFACE = "MatcSurface matc_bake_surface(ivec2 p, ivec2 size)"


def _banded(source: str, image: str, function: str) -> str:
    """The compute form with a main that bakes the pixels [origin, origin +
    the image's size) of a ``whole``-sized plane into the (tile-sized) image."""
    if _BAKE_SURFACE not in source or not source.startswith("#version"):
        raise ShaderError([diag("E901", "the compute form has changed shape; gl_engine._banded needs "
                                        "updating (use --engine numpy meanwhile)")])
    version, rest = source.split("\n", 1)
    return f"""{version}
#define main matc_whole_image_main
{rest}
#undef main
uniform ivec2 {_ORIGIN};      // the tile's first pixel in the whole plane
uniform ivec2 {_WHOLE};       // the whole plane's size
void main()
{{
    ivec2 q = ivec2(gl_GlobalInvocationID.xy);
    if (q.x >= imageSize({image}).x || q.y >= imageSize({image}).y)
        return;
    imageStore({image}, q, vec4({function}(matc_bake_surface(q + {_ORIGIN}, {_WHOLE})), 1.0));
}}
"""


class _PointBands:
    """A bake through the ``points`` form (supersampled bakes): the shader
    emitted and compiled once, the evaluator's surface points band by band,
    box-filtered as the numpy engine filters them."""

    def __init__(self, material, settings, context):
        self.settings, self.context = settings, context
        self.shader = _PointsShader(material, settings.label, settings.side, context)
        self.description = f"points form, {gl_context().info.get('GL_RENDERER', '?')}"

    def __call__(self, rows):
        import numpy as np
        from matc.engines.evaluate import plane_points

        s = self.settings
        pts = plane_points(s.width, s.height, context=self.context, samples=s.samples, rows=rows, side=s.side,
                           dtype=np.float32)
        vals = self.shader(pts)
        n = rows[1] - rows[0]
        if s.samples == 1:
            return vals.reshape(n, s.width, 3)
        from matc.engines.bands import sample_mean
        return sample_mean(vals.reshape(n, s.width, s.samples, 3), 2, np.float32)

    def close(self):
        self.shader.close()


def _start(material, settings, context):
    why = _unusable(settings)
    if why is not None:
        raise MatcError([diag("E901", f"--engine gl: {why}; use --engine numpy"
                              + (" (or --precision float32)" if settings.precision != "float32" else ""))])
    clear_gl_errors(gl_context())
    cls = _ComputeBands if settings.samples == 1 else _PointBands
    return cls(material, settings, context)


def gl_bake_engine(material, settings, context, rows):
    """matc.engines.bands's engine contract: the box-filtered colour of pixel rows
    ``rows``, through the GLSL of the same material on the same points.  A
    whole bake goes through ``gl_bake_engine.start`` instead (compiled once)."""
    band = _start(material, settings, context)
    try:
        return band(rows)
    finally:
        getattr(band, "close", lambda: None)()


gl_bake_engine.start = _start
gl_bake_engine.unusable = _unusable
gl_bake_engine.band_points = GL_BAND_POINTS
gl_bake_engine.thread_safe = False      # one GL context, current on one thread
