"""Shared by the WGSL tests: naga's verdict on a WGSL source (through wgpu's
shader-module creation, which reports errors with line and column), and a
WebGPU device or a clean skip."""
from __future__ import annotations

import pytest


def require_wgpu():
    from matc.engines.wgpu_device import wgpu_refusal
    why = wgpu_refusal()
    if why is not None:
        pytest.skip(why)


def naga_error(source: str):
    """None when naga accepts ``source``, else its report (with the listing)."""
    from matc.engines.wgpu_device import wgpu_device
    require_wgpu()
    try:
        wgpu_device().create_shader_module(code=source)
    except Exception as e:          # wgpu's GPUValidationError: naga's message, with line:column
        listing = "\n".join(f"{i + 1:4} {l}" for i, l in enumerate(source.splitlines()))
        return f"{e}\n{listing}"
    return None


def assert_naga_ok(source: str):
    error = naga_error(source)
    assert error is None, error
