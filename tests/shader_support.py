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
