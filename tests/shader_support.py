"""Shared by the shader-target tests: the checks each target's output gets
from the tools themselves (glslang's GLSL and HLSL front ends, spirv-val,
SPIRV-Cross), or a clean skip where a tool is not installed."""
from __future__ import annotations

import functools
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
    assert_vulkan_glsl_stages_ok({stage: source})


def assert_vulkan_glsl_stages_ok(by_stage: dict):
    """assert_vulkan_glsl_ok for one shader a stage (``{stage: source}``), all
    in one glslangValidator -V run: it reads each file's stage from its suffix,
    as -S sets it, and writes each stage's module as <stage>.spv; its start
    (the GLSL built-ins' tables, ~0.1 CPU s) costs about what a shader does.
    (Two shaders of one stage would be linked into one module: not here.)"""
    need("glslangValidator", "spirv-val")
    with tempfile.TemporaryDirectory() as d:
        for stage, source in by_stage.items():
            (Path(d) / f"s.{stage}").write_text(source)
        r = subprocess.run(["glslangValidator", "-V", *(f"s.{stage}" for stage in by_stage)], cwd=d,
                           capture_output=True, text=True)
        assert r.returncode == 0 and "WARNING" not in r.stdout, r.stdout + r.stderr
        for stage in by_stage:
            assert_spirv_valid((Path(d) / f"{stage}.spv").read_bytes())


def hlsl_entry(function: dict) -> str:
    """A fragment entry point calling the pasted function, for glslang's HLSL front end."""
    params = function["parameters"]
    args = ", ".join(f"{_HLSL_TYPES[p['type']]} {p['name']} : TEXCOORD{k}" for k, p in enumerate(params))
    call = ", ".join(p["name"] for p in params)
    return (f"\nfloat4 matc_check_main({args}) : SV_Target0\n{{\n"
            f"    return float4({function['name']}({call}), 1.0);\n}}\n")


def assert_hlsl_compiles(text: str, stage: str, entry: str = "main"):
    """glslang's HLSL front end (glslangValidator -D -V) compiles ``text`` to
    SPIR-V, which spirv-val accepts.  Without glslang's optimiser (-Od): its
    HLSL legalisation was 85 % of a run's CPU and checks glslang, not the
    HLSL (parsed and typed in full either way); the points form's module,
    which naga reads, is legalised (hlsl_points_spirv)."""
    need("glslangValidator", "spirv-val")
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "s.hlsl").write_text(text)
        r = subprocess.run(["glslangValidator", "-D", "-V", "-Od", "-S", stage, "-e", entry, "-o", "s.spv", "s.hlsl"],
                           cwd=d, capture_output=True, text=True)
        assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
        assert_spirv_valid((Path(d) / "s.spv").read_bytes())


def assert_msl_parses(text: str, function: dict | None):
    """No Metal compiler runs on Linux: the MSL is checked for shape only.
    Brackets balance outside comments, no SPIRV-Cross entry-point scaffolding
    is left in the pasted form, and the function has its documented signature."""
    code = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)
    brackets = re.sub(r"[^{}()\[\]]+", "", code)     # what else there is moves no depth (and was most of the time)
    for o, c in ("{}", "()", "[]"):
        depth = 0
        for ch in brackets:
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


@functools.lru_cache(maxsize=None)
def wgpu_device():
    """A wgpu device with push constants ("immediates"), or a clean skip; one
    for the process (each asked for an adapter and a device anew, ~10 CPU ms,
    and made the pipelines of one test's SPIR-V again for the next: a
    pipeline is a device's)."""
    try:
        import wgpu
    except ImportError:
        pytest.skip("wgpu is not installed (pip install 'matc[wgpu]')")
    # The instance matc's wgpu engine makes (Vulkan, Metal, DX12; never wgpu's GL
    # backend): wgpu has one per process, and whichever asks first sets its backends.
    from matc.engines.wgpu_device import primary_backends_only
    primary_backends_only()
    try:
        adapter = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
        if adapter is None or "immediates" not in adapter.features:
            pytest.skip("no wgpu adapter with push constants (lavapipe: Debian mesa-vulkan-drivers)")
        return adapter.request_device_sync(required_features=["immediates"],
                                           required_limits={"max-immediate-size": 128})
    except RuntimeError as e:
        pytest.skip(f"no wgpu device: {e}")


def scene_block_bytes(interface: dict, values: dict | None = None) -> bytes:
    """The std140 scene block filled with the interface's values (``values``
    by name instead, where given), at its offsets."""
    import struct
    block = interface["vulkan"]["scene_block"]
    data = bytearray(block["size"])
    values = {**{u["name"]: u["value"] for u in interface["uniforms"]}, **(values or {})}
    for m in block["members"]:
        items = values[m["name"]] if m["array"] else [values[m["name"]]]
        for k, item in enumerate(items):
            off = m["offset"] + k * (m["stride"] or 0)
            if m["type"] in ("int", "uint"):
                struct.pack_into("<i", data, off, item)
            else:
                struct.pack_into(f"<{len(item)}f", data, off, *item)
    return bytes(data)


def _image_irradiance(interface: dict, material, context) -> dict:
    """An image environment's irradiance (not in the interface: the engine computes it)."""
    if context is None or context.environment.kind != "image":
        return {}
    from matc.engines.shader_inputs import irradiance
    return {"matc_env_irradiance": irradiance(material, context, __import__("numpy").float32)}


def scene_resources(interface: dict, context=None, material=None) -> dict:
    """{(set, binding): (kind, bytes)} of a form's scene, as the interface lays
    them out: the scene block; each sampled image ("texture", its RGBA texels)
    as the wgpu engine fills it from ``context`` (a 1x1 blank where the context
    uses no image environment), and an image environment's irradiance,
    ``material``'s as the engine has it; matc_exact's zero
    (interface["vulkan"]["exact_zero"]) a buffer of zeros."""
    import numpy as np
    from matc.engines.shader_inputs import scene_texture
    res = {}
    if interface["vulkan"]["scene_block"]:
        res[(0, 0)] = ("uniform", scene_block_bytes(interface, _image_irradiance(interface, material, context)))
    for image in interface["vulkan"]["samplers"]:
        got = scene_texture(image["name"], context) if context is not None else None
        res[(image["set"], image["binding"])] = ("texture", got[0] if got else np.zeros((1, 1, 4), np.float32))
    exact = interface["vulkan"]["exact_zero"]      # matc_exact's zero: 0, as every engine binds it
    res[(exact["set"], exact["binding"])] = ("read-only-storage", bytes(max(16, exact["size"])))
    return res


def points_resources(interface: dict, records, context=None, material=None) -> tuple[dict, bytes]:
    """({(set, binding): (buffer kind, bytes or a size)}, push constants) of
    matc's own points-form SPIR-V: its scene (scene_resources), the records
    and the values set 1, the count pushed."""
    import struct
    import numpy as np
    n = records.shape[0]
    res = {(1, 0): ("read-only-storage", np.ascontiguousarray(records, np.float32).tobytes()),
           (1, 1): ("storage", n * 12), **scene_resources(interface, context, material)}
    pushed = interface["points"]["push_constants"]["size"]
    return res, struct.pack("<I", n).ljust(pushed, b"\0")


def run_points_spirv(device, spv: bytes, interface: dict, records, context=None, material=None):
    """The points form's SPIR-V on ``device``: (N, 3) float32 values of the
    (N, stride) float32 surface ``records``, bound as the interface says
    (scene block set 0 binding 0, images after it, points and values set 1,
    count pushed, matc_exact's zero after the images)."""
    resources, pushed = points_resources(interface, records, context, material)
    return run_compute(device, spv, resources, pushed, records.shape[0], interface["points"]["local_size"][0])


def _bound(device, resources: dict):
    """(each bind group layout's entries, the bind groups' entries, the one output) of ``resources``
    ({(set, binding): (kind, bytes or a size)}: "texture", RGBA texels, a
    sampled image; "storage-image", (width, height), the output image; a
    buffer kind with bytes, or with a size for the output buffer)."""
    import wgpu
    usage, stage = wgpu.BufferUsage, wgpu.ShaderStage.COMPUTE
    kinds = {"uniform": usage.UNIFORM, "read-only-storage": usage.STORAGE, "storage": usage.STORAGE | usage.COPY_SRC}
    sets = max(k[0] for k in resources) + 1
    layouts, entries, out = [[] for _ in range(sets)], [[] for _ in range(sets)], None
    for (group, binding), (kind, data) in sorted(resources.items()):
        if kind in ("texture", "storage-image"):
            if kind == "texture":
                layout, tex = {"texture": {"sample_type": "unfilterable-float", "view_dimension": "2d"}}, \
                    _texture(device, data)
            else:
                layout = {"storage_texture": {"access": "write-only", "format": "rgba32float",
                                              "view_dimension": "2d"}}
                tex = out = device.create_texture(size=(*data, 1), format="rgba32float",
                                                  usage=wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC)
            layouts[group].append({"binding": binding, "visibility": stage, **layout})
            entries[group].append({"binding": binding, "resource": tex.create_view()})
            continue
        if isinstance(data, int):
            buf = out = device.create_buffer(size=max(16, data), usage=kinds[kind])
        else:
            buf = device.create_buffer_with_data(data=data, usage=kinds[kind])
        layouts[group].append({"binding": binding, "visibility": stage, "buffer": {"type": kind}})
        entries[group].append({"binding": binding, "resource": {"buffer": buf}})
    return layouts, entries, out


#: (device, SPIR-V, bind group layouts, push constant bytes) -> (bind group
#: layouts, pipeline): one module dispatched over several point sets and scenes
#: (a material's plane and extremes, with and without a sky) is made into a
#: pipeline once.  On lavapipe making one compiles the module with LLVM, most of
#: a dispatch's CPU; a pipeline is a function of what it is made from.
_PIPELINES: dict = {}


def _pipeline(device, spv: bytes, layouts: list, pushed: int):
    key = (id(device), spv, repr(layouts), pushed)
    got = _PIPELINES.get(key)
    if got is None or got[0] is not device:
        bgls = [device.create_bind_group_layout(entries=e) for e in layouts]
        pipeline = device.create_compute_pipeline(
            layout=device.create_pipeline_layout(bind_group_layouts=bgls, immediate_size=pushed),
            compute={"module": device.create_shader_module(code=spv), "entry_point": "main"})
        if len(_PIPELINES) >= 8:
            _PIPELINES.clear()
        got = _PIPELINES[key] = (device, bgls, pipeline)
    return got[1], got[2]


def _dispatch(device, spv: bytes, resources: dict, pushed: bytes, groups: tuple):
    """``spv``'s main dispatched over ``groups`` work groups; its output (buffer or image)."""
    layouts, entries, out = _bound(device, resources)
    bgls, pipeline = _pipeline(device, spv, layouts, len(pushed))
    enc = device.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipeline)
    for k, (bgl, e) in enumerate(zip(bgls, entries)):
        cp.set_bind_group(k, device.create_bind_group(layout=bgl, entries=e))
    if pushed:
        cp.set_immediates(0, pushed, 0, len(pushed))
    cp.dispatch_workgroups(*groups)
    cp.end()
    device.queue.submit([enc.finish()])
    return out


def run_compute(device, spv: bytes, resources: dict, pushed: bytes, n: int, local: int):
    """Dispatch ``spv``'s main over ``n`` points, ``local`` a work group, with
    ``resources`` ({(set, binding): (kind, bytes or a size)}; the one "storage"
    buffer is read back as (n, 3) float32) and ``pushed`` as push constants."""
    import numpy as np
    out = _dispatch(device, spv, resources, pushed, (-(-n // local), 1, 1))
    return np.frombuffer(device.queue.read_buffer(out), np.float32)[:n * 3].reshape(n, 3)


def run_image_spirv(device, spv: bytes, interface: dict, width: int, height: int, context=None, material=None):
    """The compute form's SPIR-V on ``device``: the (height, width, 3) float32
    image it bakes (row 0 the top), bound as the interface says (the image set
    1 binding 0; the scene block, images and matc_exact's zero as for the
    points form; the bake's normal, eye and view pushed at their offsets)."""
    import struct
    import numpy as np
    resources = scene_resources(interface, context, material)
    info = interface["compute"]
    resources[(1, info["image"]["binding"])] = ("storage-image", (width, height))
    push = bytearray(info["push_constants"]["size"])
    values = {u["name"]: u["value"] for u in info["uniforms"]}
    for m in info["push_constants"]["members"]:
        struct.pack_into(f"<{len(values[m['name']])}f", push, m["offset"], *values[m["name"]])
    lx, ly = info["local_size"][:2]
    img = _dispatch(device, spv, resources, bytes(push), (-(-width // lx), -(-height // ly), 1))
    data = device.queue.read_texture({"texture": img}, {"bytes_per_row": width * 16, "rows_per_image": height},
                                     (width, height, 1))
    return np.frombuffer(data, np.float32).reshape(height, width, 4)[..., :3].copy()


def _texture(device, pixels):
    """An rgba32float texture of (H, W, 4) float32 ``pixels``."""
    import numpy as np
    import wgpu
    h, w = pixels.shape[:2]
    tex = device.create_texture(size=(w, h, 1), format="rgba32float",
                                usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST)
    device.queue.write_texture({"texture": tex}, np.ascontiguousarray(pixels, np.float32),
                               {"bytes_per_row": w * 16, "rows_per_image": h}, (w, h, 1))
    return tex


def hlsl_points_spirv(text: str) -> tuple[bytes, dict]:
    """The HLSL points form compiled back by glslang's HLSL front end, and
    where its buffers landed (name -> (set, binding), SPIRV-Cross's reflection)."""
    import json
    need("glslangValidator", "spirv-val", "spirv-cross")
    with tempfile.TemporaryDirectory() as d:
        # HLSL's registers are per kind (t, u, b): shifted apart, as Vulkan has one binding space
        # (glslang shifts a u register's ByteAddressBuffer as an SSBO, with the t ones: moved here)
        (Path(d) / "s.hlsl").write_text(re.sub(r"register\(u(\d+)\)", lambda m: f"register(u{int(m[1]) + 8})", text))
        r = subprocess.run(["glslangValidator", "-D", "-V", "-S", "comp", "-e", "main", "--shift-UBO-binding", "4",
                            "--auto-map-bindings", "-o", "s.spv", "s.hlsl"], cwd=d, capture_output=True, text=True)
        assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
        spv = (Path(d) / "s.spv").read_bytes()
        assert_spirv_valid(spv)
        r = subprocess.run(["spirv-cross", "s.spv", "--reflect"], cwd=d, capture_output=True, text=True)
    got = json.loads(r.stdout)
    return spv, {b["name"]: (b["set"], b["binding"]) for b in got.get("ssbos", []) + got.get("ubos", [])}
