"""Shared by the shader-target tests: the checks each target's output gets
from the tools themselves (glslang's GLSL and HLSL front ends, spirv-val,
SPIRV-Cross), or a clean skip where a tool is not installed."""
from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from matc.backends.shaders.tools import PACKAGES

SPIRV_MAGIC = b"\x03\x02\x23\x07"
_HLSL_TYPES = {"vec2": "float2", "vec3": "float3"}


def need(*tools: str):
    """Skip unless every one of ``tools`` is on PATH."""
    for t in tools:
        if shutil.which(t) is None:
            pytest.skip(f"{t} is not installed (Debian: {PACKAGES[t]})")


def _run(args, files: dict) -> tuple[int, str]:
    with tempfile.TemporaryDirectory() as d:
        for name, data in files.items():
            (Path(d) / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
        r = subprocess.run(args, cwd=d, capture_output=True, text=True)
    return r.returncode, r.stdout + r.stderr


def assert_spirv_valid(spv: bytes):
    need("spirv-val")
    assert spv[:4] == SPIRV_MAGIC, spv[:16]
    rc, msg = _run(["spirv-val", "--target-env", "vulkan1.0", "m.spv"], {"m.spv": spv})
    assert rc == 0, msg


def assert_vulkan_glsl_ok(source: str, stage: str):
    """glslangValidator -V (GLSL for Vulkan) accepts ``source`` and spirv-val its module."""
    need("glslangValidator", "spirv-val")
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / f"s.{stage}").write_text(source)
        r = subprocess.run(["glslangValidator", "-V", "-S", stage, "-o", "s.spv", f"s.{stage}"], cwd=d,
                           capture_output=True, text=True)
        assert r.returncode == 0 and "WARNING" not in r.stdout, r.stdout + r.stderr
        assert_spirv_valid((Path(d) / "s.spv").read_bytes())


def hlsl_entry(function: dict) -> str:
    """A fragment entry point calling the pasted function, for glslang's HLSL front end."""
    params = function["parameters"]
    args = ", ".join(f"{_HLSL_TYPES[p['type']]} {p['name']} : TEXCOORD{k}" for k, p in enumerate(params))
    call = ", ".join(p["name"] for p in params)
    return (f"\nfloat4 matc_check_main({args}) : SV_Target0\n{{\n"
            f"    return float4({function['name']}({call}), 1.0);\n}}\n")


def assert_hlsl_compiles(text: str, stage: str, entry: str = "main"):
    """glslang's HLSL front end (glslangValidator -D -V) compiles ``text`` to
    SPIR-V, which spirv-val accepts."""
    need("glslangValidator", "spirv-val")
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "s.hlsl").write_text(text)
        r = subprocess.run(["glslangValidator", "-D", "-V", "-S", stage, "-e", entry, "-o", "s.spv", "s.hlsl"],
                           cwd=d, capture_output=True, text=True)
        assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
        assert_spirv_valid((Path(d) / "s.spv").read_bytes())


def assert_msl_parses(text: str, function: dict | None):
    """No Metal compiler runs on Linux: the MSL is checked for shape only.
    Brackets balance outside comments, no SPIRV-Cross entry-point scaffolding
    is left in the pasted form, and the function has its documented signature."""
    code = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)
    for o, c in ("{}", "()", "[]"):
        depth = 0
        for ch in code:
            depth += (ch == o) - (ch == c)
            assert depth >= 0, f"unbalanced {o}{c}"
        assert depth == 0, f"unbalanced {o}{c}"
    assert "#include <metal_stdlib>" in code and "using namespace metal;" in code
    if function is None:
        assert re.search(r"^(fragment|kernel) \w+ main0\(", code, re.M), "no entry point"
        return
    assert not re.search(r"\bmain0|matc_harness", code)
    params = ", ".join(f"thread const {_HLSL_TYPES[p['type']]}& {p['name']}" for p in function["parameters"])
    assert re.search(rf"^float3 {function['name']}\({re.escape(params)}[,)]", code, re.M), function["name"]


def wgpu_device():
    """A wgpu device with push constants ("immediates"), or a clean skip."""
    try:
        import wgpu
    except ImportError:
        pytest.skip("wgpu is not installed (pip install 'matc[wgpu]')")
    try:
        adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
        if adapter is None or "immediates" not in adapter.features:
            pytest.skip("no wgpu adapter with push constants (lavapipe: Debian mesa-vulkan-drivers)")
        return adapter.request_device_sync(required_features=["immediates"],
                                           required_limits={"max-immediate-size": 128})
    except RuntimeError as e:
        pytest.skip(f"no wgpu device: {e}")


def scene_block_bytes(interface: dict) -> bytes:
    """The std140 scene block filled with the interface's values, at its offsets."""
    import struct
    block = interface["vulkan"]["scene_block"]
    data = bytearray(block["size"])
    values = {u["name"]: u["value"] for u in interface["uniforms"]}
    for m in block["members"]:
        items = values[m["name"]] if m["array"] else [values[m["name"]]]
        for k, item in enumerate(items):
            off = m["offset"] + k * (m["stride"] or 0)
            if m["type"] in ("int", "uint"):
                struct.pack_into("<i", data, off, item)
            else:
                struct.pack_into(f"<{len(item)}f", data, off, *item)
    return bytes(data)


def run_points_spirv(device, spv: bytes, interface: dict, records):
    """The points form's SPIR-V on ``device``: (N, 3) float32 values of the
    (N, stride) float32 surface ``records``, bound as the interface says
    (scene block set 0 binding 0, points and values set 1, count pushed)."""
    import struct
    import numpy as np
    import wgpu
    n = records.shape[0]
    usage, stage = wgpu.BufferUsage, wgpu.ShaderStage.COMPUTE
    module = device.create_shader_module(code=spv)
    layout0, entries0 = [], []
    if interface["vulkan"]["scene_block"]:
        ubuf = device.create_buffer_with_data(data=scene_block_bytes(interface), usage=usage.UNIFORM)
        layout0.append({"binding": 0, "visibility": stage, "buffer": {"type": "uniform"}})
        entries0.append({"binding": 0, "resource": {"buffer": ubuf}})
    pbuf = device.create_buffer_with_data(data=np.ascontiguousarray(records, np.float32).tobytes(),
                                          usage=usage.STORAGE)
    vbuf = device.create_buffer(size=max(16, n * 12), usage=usage.STORAGE | usage.COPY_SRC)
    bgl0 = device.create_bind_group_layout(entries=layout0)
    bgl1 = device.create_bind_group_layout(entries=[
        {"binding": 0, "visibility": stage, "buffer": {"type": "read-only-storage"}},
        {"binding": 1, "visibility": stage, "buffer": {"type": "storage"}}])
    pushed = interface["points"]["push_constants"]["size"]
    pipeline = device.create_compute_pipeline(
        layout=device.create_pipeline_layout(bind_group_layouts=[bgl0, bgl1], immediate_size=pushed),
        compute={"module": module, "entry_point": "main"})
    groups = [device.create_bind_group(layout=bgl0, entries=entries0),
              device.create_bind_group(layout=bgl1, entries=[{"binding": 0, "resource": {"buffer": pbuf}},
                                                             {"binding": 1, "resource": {"buffer": vbuf}}])]
    enc = device.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipeline)
    for k, g in enumerate(groups):
        cp.set_bind_group(k, g)
    count = struct.pack("<I", n).ljust(pushed, b"\0")
    cp.set_immediates(0, count, 0, pushed)
    cp.dispatch_workgroups(-(-n // interface["points"]["local_size"][0]))
    cp.end()
    device.queue.submit([enc.finish()])
    return np.frombuffer(device.queue.read_buffer(vbuf), np.float32)[:n * 3].reshape(n, 3)
