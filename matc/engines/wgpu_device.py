"""The WebGPU device of the ``wgpu`` engine (matc.engines.wgpu_compute):
made once through wgpu (wgpu-native: Vulkan, Metal or DX12; Mesa's lavapipe,
a CPU Vulkan driver, here), why there is none, its limits, and the split of
a bake's work to them (work groups per dispatch, texture size, storage
binding and buffer sizes): what the device cannot take at once is baked in
tiles and chunks, never read back as garbage."""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

from matc.diagnostics import MatcError, diag
from matc.engines.shader_inputs import quiet_stderr

#: Set to 0 (or off, no, false) to make wgpu unavailable to matc: auto passes it
#: over and --engine wgpu says why (tests use it).
WGPU_SWITCH = "MATC_WGPU"
INSTALL = "pip install 'matc[wgpu]'"
DRIVER_HINT = ("a Vulkan, Metal or DX12 driver; without a GPU on Linux, Mesa's lavapipe: Debian "
               "mesa-vulkan-drivers")

_DEVICE = None
_ERROR: Optional[str] = None
_PID: Optional[int] = None          # a device is of no use in a forked child


class WgpuUnavailable(RuntimeError):
    """No WebGPU device could be made (wgpu missing, no adapter)."""


class WgpuFailure(MatcError):
    """The adapter refused something or failed: E901; under ``--engine auto``
    the next engine bakes instead (``reason``: what went wrong, for its note)."""

    def __init__(self, reason: str):
        super().__init__([diag("E901", f"--engine wgpu: {reason}; use --engine numpy")])
        self.reason = reason

    def __reduce__(self):
        return WgpuFailure, (self.reason,)


@dataclass(frozen=True)
class WgpuLimits:
    """What the device can do at once (the bake splits its work to fit)."""
    texture: int            # max-texture-dimension-2d: an image's width and height
    groups: int             # max-compute-workgroups-per-dimension: work groups per dispatch, per axis
    storage: int            # max-storage-buffer-binding-size: bytes one storage binding may hold
    buffer: int             # max-buffer-size: bytes of one buffer (a read-back too)


def _open():
    """(device, adapter description) or raises WgpuUnavailable."""
    try:
        import wgpu
    except ImportError:
        raise WgpuUnavailable(f"wgpu is not installed ({INSTALL})") from None
    with quiet_stderr() as said:
        try:
            primary_backends_only()
            adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
            device = None
            if adapter is not None:
                wanted = ("max-storage-buffer-binding-size", "max-buffer-size")
                device = adapter.request_device_sync(required_limits={k: adapter.limits[k] for k in wanted})
        except Exception as e:      # wgpu raises plain RuntimeErrors for a missing driver
            adapter, device, error = None, None, e
        else:
            error = "no adapter"
    if device is None:
        extra = " ".join(said()[-1:])
        raise WgpuUnavailable(f"no WebGPU device ({DRIVER_HINT}): {error}" + (f" ({extra})" if extra else ""))
    info = adapter.info
    desc = f"{info.get('device', '?')}, {info.get('description', '')}, {info.get('backend_type', '?')}"
    return device, desc.replace(", ,", ","), str(info.get("adapter_type", ""))


def primary_backends_only() -> None:
    """Vulkan, Metal and DX12, never wgpu's GL backend: that makes its own EGL
    context current on this thread, and the GL engine's moderngl context
    stops working under it ("cannot create texture")."""
    global _BACKENDS_CHOSEN
    if _BACKENDS_CHOSEN == os.getpid():
        return                  # wgpu makes one instance a process; its extras are set once, before it
    try:
        from wgpu.backends.wgpu_native.extras import set_instance_extras
    except ImportError:         # another wgpu backend: nothing to choose
        return
    set_instance_extras(backends=["Primary"])
    _BACKENDS_CHOSEN = os.getpid()


_BACKENDS_CHOSEN = None     # the process that chose them (wgpu's instance is the process's)


def wgpu_device():
    """The shared WebGPU device, made on first use; WgpuUnavailable with the reason when there is none."""
    global _DEVICE, _ERROR, _PID
    if _DEVICE is not None:
        if _PID != os.getpid():
            raise WgpuUnavailable("the WebGPU device was made before this process forked")
        return _DEVICE[0]
    if _ERROR is not None:
        raise WgpuUnavailable(_ERROR)
    try:
        _DEVICE = _open()
    except WgpuUnavailable as e:
        _ERROR = str(e)
        raise
    _PID = os.getpid()
    return _DEVICE[0]


def adapter_description() -> str:
    """The adapter, its driver and its API ("llvmpipe (LLVM 15.0.6, 256 bits), Mesa 22.3.6, Vulkan")."""
    wgpu_device()
    return _DEVICE[1]


def adapter_type() -> str:
    """wgpu's adapter type: DiscreteGPU, IntegratedGPU, CPU (lavapipe), Unknown."""
    wgpu_device()
    return _DEVICE[2]


def wgpu_refusal() -> Optional[str]:
    """Why matc cannot use wgpu here (None: it can); never raises or prints."""
    if os.environ.get(WGPU_SWITCH, "").strip().lower() in ("0", "off", "no", "false"):
        return f"turned off by ${WGPU_SWITCH}"
    try:
        wgpu_device()
    except WgpuUnavailable as e:
        return str(e)
    return None


def wgpu_limits() -> WgpuLimits:
    lim = wgpu_device().limits
    return WgpuLimits(int(lim["max-texture-dimension-2d"]), int(lim["max-compute-workgroups-per-dimension"]),
                      int(lim["max-storage-buffer-binding-size"]), int(lim["max-buffer-size"]))


def image_tiles(width: int, height: int, local=(8, 8)) -> list:
    """(x0, y0, x1, y1) tiles of a width x height image, row by row, each an
    image the device can make, fill in one dispatch and read back in one buffer."""
    lx, ly = local
    lim = wgpu_limits()
    tw = max(1, min(width, lim.texture, lim.groups * lx))
    row_bytes = -(-tw * 16 // 256) * 256       # a read-back's rows are 256-byte aligned
    th = max(1, min(lim.texture, lim.groups * ly, lim.buffer // row_bytes))
    return [(x0, y0, min(width, x0 + tw), min(height, y0 + th))
            for y0 in range(0, height, th) for x0 in range(0, width, tw)]


def points_chunk(stride_floats: int, local: int = 64) -> int:
    """Points per dispatch: 2**20, fewer where their records or values would
    pass a storage binding or a buffer, or their work groups the group count."""
    lim = wgpu_limits()
    per_point = 4 * max(3, stride_floats)
    return max(1, min(1 << 20, min(lim.storage, lim.buffer) // per_point, lim.groups * local))


def guarded(doing: str, fn, *args, **kw):
    """``fn(*args, **kw)``; what wgpu raises becomes WgpuFailure naming ``doing``."""
    try:
        return fn(*args, **kw)
    except MatcError:
        raise
    except Exception as e:      # wgpu's GPUValidationError, GPUOutOfMemoryError, driver RuntimeErrors
        first = str(e).strip().splitlines()
        raise WgpuFailure(f"the WebGPU device failed {doing} ({first[0] if first else type(e).__name__})") \
            from None
