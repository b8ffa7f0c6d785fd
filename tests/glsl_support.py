"""Shared by the GLSL tests: running glslangValidator, and a GL context or a
clean skip."""
from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

GLSLANG = shutil.which("glslangValidator")

#: the suffix glslangValidator reads the stage from, for each form
STAGE = {"fragment": "frag", "compute": "comp", "points": "comp"}


def functions_harness(source: str, version: str, function_names) -> str:
    """A minimal fragment shader around the ``functions`` form, calling each
    function (glslang checks only what a complete shader contains)."""
    calls = " + ".join(f"{n}(s)" for n in function_names) or "vec3(0.0)"
    return (f"#version {version} core\n{source}\nout vec4 harness_color;\n"
            f"void main()\n{{\n    MatcSurface s;\n    s.position = vec3(0.0);\n"
            f"    harness_color = vec4({calls}, 1.0);\n}}\n")


def function_harness(source: str, version: str, function: dict) -> str:
    """A minimal fragment shader around the ``function`` form (its interface
    entry ``function``), calling the wrapper with zero arguments."""
    args = ", ".join(f"{p['type']}(0.0)" for p in function["parameters"])
    return (f"#version {version} core\n{source}\nout vec4 harness_color;\n"
            f"void main()\n{{\n    harness_color = vec4({function['name']}({args}), 1.0);\n}}\n")


def glslang(source: str, stage: str) -> tuple[int, str]:
    """(exit status, messages) of glslangValidator on ``source`` as ``stage``
    (frag/comp), OpenGL GLSL semantics (the code is shipped as GLSL source
    for OpenGL drivers, not as SPIR-V)."""
    if GLSLANG is None:
        pytest.skip("glslangValidator is not installed (Debian: glslang-tools)")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"shader.{stage}"
        p.write_text(source)
        r = subprocess.run([GLSLANG, "-S", stage, str(p)], capture_output=True, text=True)
    return r.returncode, r.stdout + r.stderr


def assert_glslang_all_ok(sources: list, stage: str):
    """Many shaders of one stage in one glslangValidator run (each file is
    compiled on its own; a run costs more than a shader)."""
    if GLSLANG is None:
        pytest.skip("glslangValidator is not installed (Debian: glslang-tools)")
    if not sources:
        return
    with tempfile.TemporaryDirectory() as d:
        paths = []
        for i, src in enumerate(sources):
            p = Path(d) / f"shader{i}.{stage}"
            p.write_text(src)
            paths.append(str(p))
        r = subprocess.run([GLSLANG, "-S", stage, *paths], capture_output=True, text=True)
    msg = r.stdout + r.stderr
    if r.returncode != 0 or "WARNING" in msg:
        for src in sources:       # find the culprit, with its listing
            assert_glslang_ok(src, stage)
        raise AssertionError(msg)


def _glslang_files(by_stage: dict) -> subprocess.CompletedProcess:
    """One glslangValidator run (OpenGL semantics) over each stage's sources,
    each file's stage read from its suffix, as -S would set it."""
    with tempfile.TemporaryDirectory() as d:
        paths = []
        for stage, sources in by_stage.items():
            for i, src in enumerate(sources):
                (Path(d) / f"shader{i}.{stage}").write_text(src)
                paths.append(f"shader{i}.{stage}")
        return subprocess.run([GLSLANG, *paths], cwd=d, capture_output=True, text=True)


def accepted_in_one_run(shaders) -> frozenset:
    """The (stage, source) pairs of ``shaders`` (many tests' shaders), all
    through one glslangValidator run, as assert_glslang_stages_ok runs each
    test's (OpenGL semantics compile each file on its own; a run's start, the
    built-in tables of each #version, costs more than most materials'
    shaders): all of them where that run is clean, none where it is not (each
    test then runs its own, to name the culprit)."""
    if GLSLANG is None:
        return frozenset()
    shaders = sorted(set(shaders))
    by_stage: dict = {}
    for stage, src in shaders:
        by_stage.setdefault(stage, []).append(src)
    r = _glslang_files(by_stage)
    return frozenset(shaders) if r.returncode == 0 and "WARNING" not in r.stdout + r.stderr else frozenset()


def assert_glslang_stages_ok(by_stage: dict, accepted: frozenset = frozenset()):
    """assert_glslang_all_ok for each stage's sources (``{stage: sources}``),
    all in one glslangValidator run: it reads each file's stage from its
    suffix, as -S would set it, and a run's start (its built-in tables) costs
    about what a material's shaders do.  Those in ``accepted`` (from
    accepted_in_one_run) glslang has already passed so."""
    if GLSLANG is None:
        pytest.skip("glslangValidator is not installed (Debian: glslang-tools)")
    if all((stage, src) in accepted for stage, sources in by_stage.items() for src in sources):
        return
    r = _glslang_files(by_stage)
    msg = r.stdout + r.stderr
    if r.returncode != 0 or "WARNING" in msg:
        for stage, sources in by_stage.items():     # find the culprit, with its listing
            for src in sources:
                assert_glslang_ok(src, stage)
        raise AssertionError(msg)


def assert_glslang_ok(source: str, stage: str):
    rc, msg = glslang(source, stage)
    assert rc == 0, msg + "\n" + "\n".join(f"{i + 1:4} {l}" for i, l in enumerate(source.splitlines()))
    assert "WARNING" not in msg, msg


def require_gl():
    from matc.engines.gl_compute import gl_available
    ok, why = gl_available()
    if not ok:
        pytest.skip(why)
