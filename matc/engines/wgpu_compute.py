"""Run matc's WGSL on a WebGPU device (matc.engines.wgpu_device): the
``compute`` and ``points`` forms of matc.backends.wgsl, bound as their
interface says (the scene struct's bytes at its offsets, bitmaps as
rgba32float textures).

This is the ``wgpu`` bake engine and the test oracle for the WGSL back-end,
as matc.engines.gl_compute is for GLSL: the same material and the same
surface points, once through the numpy evaluator and once through the
device.  numpy and wgpu are imported here only, never on ``matc compile``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.engines import wgpu_device as device      # its limits read through the module (tests replace them)
from matc.engines.shader_inputs import irradiance, scene_texture, surface_records
from matc.engines.wgpu_device import (WgpuFailure, WgpuUnavailable, adapter_description, adapter_type, guarded,
                                      image_tiles, points_chunk, wgpu_device, wgpu_refusal)

#: Points per band of a bake: one dispatch and one read-back each (4 MiB of
#: rgba32float, in cache while it is copied; the next band is baked meanwhile).
WGPU_BAND_POINTS = 1 << 18


@dataclass
class Timings:
    compile_s: float = 0.0
    run_s: float = 0.0


class ShaderError(MatcError):
    pass


def _usage(*names):
    import wgpu
    flags = 0
    for n in names:
        flags |= getattr(wgpu.BufferUsage, n)
    return flags


def _buffer(size: int, *usage: str):
    return guarded(f"to make a buffer of {size} bytes", wgpu_device().create_buffer,
                   size=max(16, -(-size // 16) * 16), usage=_usage(*usage))


def _scene_bytes(scene: dict, material, context) -> bytes:
    """The scene struct's bytes: each member's value at its offset (NaN and
    -0.0 as they are: no initialiser stands between)."""
    import numpy as np
    buf = bytearray(scene["size"])
    image_env = context.environment.kind == "image"
    for m in scene["members"]:
        value = m["value"]
        if m["name"] == "matc_env_irradiance" and image_env:
            value = irradiance(material, context, np.float32)
        if value is None:
            continue
        items = value if m["array"] else [value]
        for k, item in enumerate(items):
            off = m["offset"] + k * (m["stride"] or 0)
            dtype = {"int": np.int32, "uint": np.uint32}.get(m["type"], np.float32)
            with np.errstate(over="ignore"):
                raw = np.asarray(item, dtype=dtype).tobytes()
            buf[off:off + len(raw)] = raw
    return bytes(buf)


def _texture(pixels, what: str):
    import numpy as np
    import wgpu
    h, w = pixels.shape[:2]
    limit = device.wgpu_limits().texture
    if w > limit or h > limit:
        raise WgpuFailure(f"{what} is {w}x{h}, larger than the WebGPU device's texture size limit of "
                          f"{limit}x{limit}")
    dev = wgpu_device()
    tex = guarded(f"to make a texture of {what}", dev.create_texture, size=(w, h, 1), format="rgba32float",
                  usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST)
    data = np.ascontiguousarray(pixels, dtype=np.float32)
    guarded(f"to fill a texture of {what}", dev.queue.write_texture, {"texture": tex}, data,
            {"bytes_per_row": w * 16, "rows_per_image": h}, (w, h, 1))
    return tex


def _scene_group(interface, material, context):
    """(bind group layout entries, bind group entries, kept resources) of group 0."""
    import wgpu
    stage = wgpu.ShaderStage.COMPUTE
    layout, entries, keep = [], [], []
    scene = interface["scene"]
    if scene is not None:
        buf = _buffer(scene["size"], "STORAGE", "COPY_DST")
        wgpu_device().queue.write_buffer(buf, 0, _scene_bytes(scene, material, context))
        layout.append({"binding": scene["binding"], "visibility": stage, "buffer": {"type": "read-only-storage"}})
        entries.append({"binding": scene["binding"], "resource": {"buffer": buf}})
        keep.append(buf)
    for t in interface["textures"]:
        got = scene_texture(t["name"], context)
        tex = _texture(*got) if got is not None else _texture(_blank(), "an unused environment image")
        layout.append({"binding": t["binding"], "visibility": stage,
                       "texture": {"sample_type": "unfilterable-float", "view_dimension": "2d"}})
        entries.append({"binding": t["binding"], "resource": tex.create_view()})
        keep.append(tex)
    return layout, entries, keep


def _blank():
    import numpy as np
    return np.zeros((1, 1, 4), np.float32)


#: (source, form, layouts, constants) -> (pipeline, group layouts), the most
#: recently used last: lavapipe compiles the module when a pipeline is made
#: (~30 CPU ms), and a run of many materials passed the bound in the middle of
#: one, whose pipelines a clearing of them all made again
_PIPELINES: dict = {}
_KEPT_PIPELINES = 32


def fixed_constants(interface) -> dict:
    """The WGSL overrides that fix scene values (forms._fixed), each set to
    its scene member's value: the scene is the bake's, known when the
    pipeline is made, and lavapipe then drops the branches it does not take."""
    scene = interface["scene"]
    if scene is None:
        return {}
    values = {m.get("member"): m["value"] for m in scene["members"]}
    return {o["name"]: int(values[o["member"]]) for o in scene["overrides"]}


class _Bound:
    """A form's shader, compiled once, with its scene (group 0) bound;
    ``fix_scene`` False leaves the overrides unset, as an engine that sets
    none (the shader reads those values from the scene)."""

    def __init__(self, res, form_layout, material, context, timings=None, fix_scene=True):
        dev = wgpu_device()
        scene_layout, scene_entries, self.keep = _scene_group(res.interface, material, context)
        constants = fixed_constants(res.interface) if fix_scene else {}
        key = (res.source, repr(form_layout), repr(scene_layout), repr(sorted(constants.items())))
        got = _PIPELINES.pop(key, None)
        if got is not None:
            _PIPELINES[key] = got       # the most recently used again
        else:
            t0 = time.perf_counter()
            try:
                module = dev.create_shader_module(code=res.source)
            except Exception as e:      # naga's report, with the line and column
                raise ShaderError([diag("E901", f"the WebGPU shader compiler refused the generated WGSL: {e}")]) \
                    from None
            layouts = [guarded("to lay out the shader's resources", dev.create_bind_group_layout, entries=e)
                       for e in (scene_layout, form_layout)]
            pipeline = guarded("to make the compute pipeline", dev.create_compute_pipeline,
                               layout=dev.create_pipeline_layout(bind_group_layouts=layouts),
                               compute={"module": module, "entry_point": "main",
                                        **({"constants": constants} if constants else {})})
            if timings is not None:
                timings.compile_s += time.perf_counter() - t0
            while len(_PIPELINES) > _KEPT_PIPELINES:
                _PIPELINES.pop(next(iter(_PIPELINES)), None)       # the least recently used
            got = _PIPELINES[key] = (pipeline, layouts)
        self.pipeline, self.layouts = got
        self.scene = guarded("to bind the scene", dev.create_bind_group, layout=self.layouts[0],
                             entries=scene_entries)

    def form_group(self, form_entries, doing: str):
        return guarded(doing, wgpu_device().create_bind_group, layout=self.layouts[1], entries=form_entries)

    def dispatch(self, form_entries, groups: tuple, doing: str, then=None):
        """One dispatch, and ``then(encoder)``'s commands after it in the same
        submission (a read-back's copy); ``form_entries``: group 1's entries,
        or a bind group made of them (form_group)."""
        dev = wgpu_device()
        group = form_entries if not isinstance(form_entries, list) else self.form_group(form_entries, doing)
        enc = dev.create_command_encoder()
        cp = enc.begin_compute_pass()
        cp.set_pipeline(self.pipeline)
        cp.set_bind_group(0, self.scene)
        cp.set_bind_group(1, group)
        cp.dispatch_workgroups(*groups)
        cp.end()
        if then is not None:
            then(enc)
        guarded(doing, dev.queue.submit, [enc.finish()])

    def close(self):
        for r in self.keep:
            getattr(r, "destroy", lambda: None)()
        self.keep = []


# --------------------------------------------------------------------------- the forms


def _storage(binding: int, kind: str) -> dict:
    import wgpu
    return {"binding": binding, "visibility": wgpu.ShaderStage.COMPUTE, "buffer": {"type": kind}}


class PointsShader:
    """The ``points`` form of one output side, emitted, compiled and bound once."""

    def __init__(self, material, output, side, context, timings=None, fix_scene=True):
        from matc.backends.wgsl import emit_wgsl
        from matc.ir.fragments import Program

        res = emit_wgsl(Program((material,)), form="points", material=material.name, output=output, side=side,
                        context=context)
        info = res.interface["points"]
        layers = {l["member"]: l["layer"] for l in res.interface["layers"]}
        self.layout = [dict(item, layer=layers.get(item["member"])) for item in info["points"]["layout"]]
        self.stride = info["points"]["stride_floats"]
        self.local = info["local_size"][0]
        self.material, self.context = material, context
        form = [_storage(0, "read-only-storage"), _storage(1, "storage"), _storage(2, "uniform")]
        self.bound = _Bound(res, form, material, context, timings, fix_scene)

    def __call__(self, points, timings=None):
        import numpy as np

        n = len(np.atleast_1d(points["u"]))
        records = surface_records(self.material, points, self.context, self.layout, n)
        out = np.empty((n, 3), dtype=np.float32)
        t0 = time.perf_counter()
        chunk = points_chunk(self.stride, self.local)
        size = min(n, chunk)
        bufs = [_buffer(size * self.stride * 4, "STORAGE", "COPY_DST"), _buffer(size * 12, "STORAGE", "COPY_SRC"),
                _buffer(16, "UNIFORM", "COPY_DST")]
        queue = wgpu_device().queue
        try:
            entries = [{"binding": k, "resource": {"buffer": b}} for k, b in enumerate(bufs)]
            for s in range(0, n, chunk):
                e = min(n, s + chunk)
                queue.write_buffer(bufs[0], 0, np.ascontiguousarray(records[s:e]))
                queue.write_buffer(bufs[2], 0, np.array([e - s, 0, 0, 0], dtype=np.uint32))
                self.bound.dispatch(entries, (-(-(e - s) // self.local), 1, 1), f"to evaluate {e - s} points")
                got = guarded(f"to read back {e - s} points", queue.read_buffer, bufs[1], 0, (e - s) * 12)
                out[s:e] = np.frombuffer(got, dtype=np.float32).reshape(-1, 3)
        finally:
            for b in bufs:
                b.destroy()
        if timings is not None:
            timings.run_s += time.perf_counter() - t0
        return out

    def close(self):
        self.bound.close()


def evaluate_wgpu(material, output: str = "color", side: str = "front", *, points, context=None,
                  timings: Optional[Timings] = None, fix_scene: bool = True):
    """evaluate.evaluate on the WebGPU device: the same material, points and
    context, through the ``points`` form.  float32 only.  Raises MatcError as
    evaluate does (E700, E701), WgpuUnavailable without a device.
    ``fix_scene`` False: the shader reads every scene value from the scene
    (its overrides unset, as an engine that sets none)."""
    from matc.engines.evaluate import check_context, output_root
    from matc.ir.context import BakeContext

    context = context or BakeContext()
    output_root(material, output, side)
    problems = check_context(material, output, side, context, points)
    if problems:
        raise MatcError(problems)
    shader = PointsShader(material, output, side, context, timings, fix_scene)
    try:
        return shader(points, timings)
    finally:
        shader.close()


class _Target:
    """A w x h tile's image, bake uniform, bind group and read-back buffer,
    made once a bake and reused: a fresh read-back buffer a tile (as
    queue.read_texture makes) cost its mapping again."""

    def __init__(self, bound, bake_size: int, w: int, h: int):
        import wgpu

        self.w, self.h = w, h
        self.image = guarded(f"to make a {w}x{h} image", wgpu_device().create_texture, size=(w, h, 1),
                             format="rgba32float", usage=wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC)
        self.uniform = _buffer(bake_size, "UNIFORM", "COPY_DST")
        self.pitch = -(-w * 16 // 256) * 256         # a copy's rows are 256-byte aligned
        self.back = _buffer(self.pitch * h, "MAP_READ", "COPY_DST")
        self.group = bound.form_group([{"binding": 0, "resource": self.image.create_view()},
                                       {"binding": 1, "resource": {"buffer": self.uniform}}],
                                      f"to bind a {w}x{h} image")

    def submit(self, bound, bake: bytes, at: tuple, local: tuple):
        """Queue the tile at ``at`` (its dispatch and its copy to the read-back buffer); returns at once."""
        wgpu_device().queue.write_buffer(self.uniform, 0, bake)
        (w, h), (lx, ly) = (self.w, self.h), local
        copy = (lambda enc: enc.copy_texture_to_buffer(
            {"texture": self.image}, {"buffer": self.back, "bytes_per_row": self.pitch, "rows_per_image": h},
            (w, h, 1)))
        bound.dispatch(self.group, (-(-w // lx), -(-h // ly), 1), f"to bake a {w}x{h} tile at {at}", copy)

    def read_into(self, out):
        """Wait for the tile and copy its rgb into ``out`` straight from the mapped read-back."""
        import numpy as np

        w, h, size = self.w, self.h, self.pitch * self.h
        guarded(f"to read back a {w}x{h} tile", self.back.map_sync, "READ", 0, size)
        try:
            mapped = np.frombuffer(self.back.read_mapped(0, size, copy=False), dtype=np.float32)
            rgba = mapped.reshape(h, self.pitch // 4)[:, :w * 4].reshape(h, w, 4)
            for k in range(3):      # a channel at a time: numpy's copy of [..., :3] at once took 3x as long
                out[..., k] = rgba[..., k]
        finally:
            self.back.unmap()

    def destroy(self):
        for r in (self.image, self.uniform, self.back):
            r.destroy()


class ComputeBands:
    """One bake through the ``compute`` form, compiled once and dispatched tile
    by tile: each tile's image is the pixels [origin, origin + its size) of
    the whole plane (the form's own uniform says which), so tiles of any size
    give the pixels of one dispatch over the plane, and memory stays bounded.

    The device works while this process copies: before a tile is read back,
    the next one is queued (the next band's first, after a band's last: bands
    come in order, each as high as the one before), into the other of two
    targets of its size.  A band asked for out of that order is baked anew."""

    def __init__(self, material, settings, context, timings=None):
        import wgpu
        from matc.backends.wgsl import emit_wgsl
        from matc.ir.fragments import Program

        res = emit_wgsl(Program((material,)), form="compute", material=material.name, output=settings.label,
                        side=settings.side, context=context)
        info = res.interface["compute"]
        stage = wgpu.ShaderStage.COMPUTE
        form = [{"binding": 0, "visibility": stage,
                 "storage_texture": {"access": "write-only", "format": "rgba32float", "view_dimension": "2d"}},
                _storage(1, "uniform")]
        self.bound = _Bound(res, form, material, context, timings)
        self.bake = info["bake"]
        self.local = tuple(info["local_size"][:2])
        self.width, self.height = settings.width, settings.height
        self.targets: dict = {}         # (tile width, height, 0 or 1) -> _Target
        self.queued: list = []          # (tile, target) submitted and not read yet, oldest first
        self.turn = 0
        self.description = f"compute form, {adapter_description()}"

    def _bake_bytes(self, origin, whole) -> bytes:
        import numpy as np
        buf = bytearray(self.bake["size"])
        for m in self.bake["members"]:
            value = {"origin": origin, "whole": whole}.get(m["name"], m["value"])
            raw = np.asarray(value, dtype=np.int32 if m["type"] == "ivec2" else np.float32).tobytes()
            buf[m["offset"]:m["offset"] + len(raw)] = raw
        return bytes(buf)

    def _tiles(self, y0: int, y1: int) -> list:
        """(x0, y0, w, h) of the tiles of rows [y0, y1), in the plane's pixels."""
        return [(x0, y0 + t0, x1 - x0, t1 - t0) for x0, t0, x1, t1 in image_tiles(self.width, y1 - y0, self.local)]

    def __call__(self, rows):
        import numpy as np

        y0, y1 = rows
        out = np.empty((y1 - y0, self.width, 3), dtype=np.float32)
        tiles = self._tiles(y0, y1)
        after = self._tiles(y1, min(self.height, 2 * y1 - y0))[:1]     # the next band's first
        for k, tile in enumerate(tiles):
            target = self._queued(tile)
            for ahead in (tiles + after)[k + 1:k + 2]:
                self._submit(ahead, reading=target)
            x0, ty, w, h = tile
            target.read_into(out[ty - y0:ty - y0 + h, x0:x0 + w])
        return out

    def _queued(self, tile):
        """The target that holds ``tile`` (queued before, or now), taken off the queue."""
        if not any(t == tile for t, _ in self.queued):
            self._submit(tile)
        return self.queued.pop(next(k for k, (t, _) in enumerate(self.queued) if t == tile))[1]

    def _submit(self, tile, reading=None):
        """Queue ``tile`` into a target of its size other than the last one
        queued (it may not be read yet) and other than ``reading`` (about to be)."""
        x0, y0, w, h = tile
        self.turn = 1 - self.turn
        if reading is not None and self.targets.get((w, h, self.turn)) is reading:
            self.turn = 1 - self.turn
        key = (w, h, self.turn)
        if key not in self.targets:
            self.targets[key] = _Target(self.bound, self.bake["size"], w, h)
        target = self.targets[key]
        self.queued = [(t, q) for t, q in self.queued if q is not target] + [(tile, target)]   # its old tile is gone
        target.submit(self.bound, self._bake_bytes((x0, y0), (self.width, self.height)), (x0, y0), self.local)

    def close(self):
        for t in self.targets.values():
            t.destroy()
        self.targets, self.queued = {}, []
        self.bound.close()


def bake_image_wgpu(material, output: str = "color", side: str = "front", *, width: int, height: int,
                    context=None, timings: Optional[Timings] = None):
    """The ``compute`` form over the whole width x height plane (in tiles
    where the device needs them), read back as (height, width, 3) float32."""
    import numpy as np
    from matc.engines.bands import BakeSettings
    from matc.ir.context import BakeContext

    settings = BakeSettings(label=output, side=side, width=width, height=height, engine="wgpu")
    bands = ComputeBands(material, settings, context or BakeContext(), timings)
    try:
        t0 = time.perf_counter()
        img = np.ascontiguousarray(bands((0, height)))
        if timings is not None:
            timings.run_s += time.perf_counter() - t0
        return img
    finally:
        bands.close()


# --------------------------------------------------------------------------- the bake engine


class _PointBands:
    """A supersampled bake through the ``points`` form, box-filtered as the
    numpy engine filters."""

    def __init__(self, material, settings, context):
        self.settings, self.context = settings, context
        self.shader = PointsShader(material, settings.label, settings.side, context)
        self.description = f"points form, {adapter_description()}"

    def __call__(self, rows):
        import numpy as np
        from matc.engines.bands import sample_mean
        from matc.engines.evaluate import plane_points

        s = self.settings
        pts = plane_points(s.width, s.height, context=self.context, samples=s.samples, rows=rows, side=s.side,
                           dtype=np.float32)
        vals = self.shader(pts)
        n = rows[1] - rows[0]
        return sample_mean(vals.reshape(n, s.width, s.samples, 3), 2, np.float32)

    def close(self):
        self.shader.close()


def _unusable(settings) -> Optional[str]:
    if settings.precision != "float32":
        return f"it computes in float32 (WGSL f32), not {settings.precision}"
    return wgpu_refusal()


def _start(material, settings, context):
    why = _unusable(settings)
    if why is not None:
        raise MatcError([diag("E901", f"--engine wgpu: {why}; use --engine numpy"
                              + (" (or --precision float32)" if settings.precision != "float32" else ""))])
    cls = ComputeBands if settings.samples == 1 else _PointBands
    return cls(material, settings, context)


def wgpu_bake_engine(material, settings, context, rows):
    """matc.engines.bands's engine contract through the WGSL of the same
    material on the same points; a whole bake goes through ``start``."""
    band = _start(material, settings, context)
    try:
        return band(rows)
    finally:
        band.close()


def _auto_skip(settings) -> Optional[str]:
    """A CPU adapter (lavapipe) gains nothing on numpy's band workers and costs
    a fresh process 0.9 s CPU to open (matc.engines.registry.AUTO_ORDER): auto takes numpy."""
    if adapter_type() == "CPU":
        return f"a CPU adapter ({adapter_description()}) is no faster than numpy"
    return None


wgpu_bake_engine.start = _start
wgpu_bake_engine.auto_skip = _auto_skip
wgpu_bake_engine.unusable = _unusable
wgpu_bake_engine.band_points = WGPU_BAND_POINTS
wgpu_bake_engine.thread_safe = False        # one device and queue, dispatches in order

__all__ = ["ComputeBands", "PointsShader", "ShaderError", "Timings", "WgpuFailure", "WgpuUnavailable",
           "bake_image_wgpu", "evaluate_wgpu", "wgpu_bake_engine"]
