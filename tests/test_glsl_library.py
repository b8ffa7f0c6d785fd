"""The GLSL library files (matc/backends/glsl/lib/*.glsl), each checked on its
own by glslangValidator, and the recording namespace that prints the
semantics as GLSL."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from glsl_support import accepted_in_one_run, assert_glslang_ok
from matc.backends.glsl import emit_glsl
from matc.backends.glsl.library import ORDER, VULKAN_ORDER, VULKAN_OWN, helpers, vulkan_helpers
from matc.backends.glsl.record import Recorder
from matc.backends.glsl.scene import Needs
from matc.compiler import compile_paths
from matc.ir.context import BakeContext

LIB = Path(__file__).resolve().parent.parent / "matc" / "backends" / "glsl" / "lib"
EVERY = Path(__file__).resolve().parent / "golden" / "glsl" / "every_fragment.mat"


def _uniform_declarations() -> str:
    """Every scene uniform a shader may declare (the library files read them)."""
    src = emit_glsl(compile_paths([str(EVERY)]).program, alternative="b").source
    src += emit_glsl(compile_paths([str(EVERY)]).program).source
    return "\n".join(dict.fromkeys(line for line in src.splitlines() if line.startswith("uniform ")))


def test_every_library_file_is_emitted_and_every_helper_has_a_file():
    files = {p.stem for p in LIB.glob("*.glsl")}
    assert files == set(ORDER) - {"noise_tables"}
    for name, helper in helpers().items():
        for need in helper.needs:                  # emitted before whatever calls it
            assert ORDER.index(need) < ORDER.index(name), (name, need)


def test_library_files_are_package_data():
    text = (LIB.parent.parent.parent.parent / "pyproject.toml").read_text()
    assert '"backends/glsl/lib/*.glsl"' in text


def _alone(name: str, uniforms: str) -> str:
    """One file, after only the helpers it says it needs, in a fragment shader."""
    need = Needs()
    need.helper(name)
    code = "".join(helpers()[n].code for n in ORDER if n in need.helpers)
    return ("#version 450 core\n#define MATC_PRECISE precise\n" + uniforms + "\n" + code
            + "out vec4 harness_color;\nvoid main()\n{\n    harness_color = vec4(0.0);\n}\n")


LIBRARY_FILES = [n for n in ORDER if n != "noise_tables"]


@pytest.fixture(scope="module")
def every_file_alone():
    """({file: its shader}, those glslang accepted): every file's shader in
    one glslangValidator run (each compiled on its own; a run's start, the
    GLSL 4.50 built-ins, costs ~0.1 CPU s, more than most files)."""
    uniforms = _uniform_declarations()
    made = {name: _alone(name, uniforms) for name in LIBRARY_FILES}
    return made, accepted_in_one_run(("frag", src) for src in made.values())


@pytest.mark.parametrize("name", LIBRARY_FILES)
def test_library_file_compiles_alone(name, every_file_alone):
    """One file, after only the helpers it says it needs, in a fragment shader."""
    made, accepted = every_file_alone
    if ("frag", made[name]) not in accepted:
        assert_glslang_ok(made[name], "frag")


def test_every_vulkan_file_is_a_helper_emitted_after_what_it_needs():
    assert {p.stem for p in (LIB / "vulkan").glob("*.glsl")} == set(VULKAN_OWN)
    for name, helper in vulkan_helpers().items():
        for need in helper.needs:
            assert VULKAN_ORDER.index(need) < VULKAN_ORDER.index(name), (name, need)
        # the Vulkan dialect tests classes on the bits (x != x may be folded under fast-math)
        assert "isnan(" not in helper.code.replace("matc_isnan(", ""), name


@pytest.mark.parametrize("name", [n for n in VULKAN_ORDER if n != "noise_tables"])
def test_vulkan_library_file_compiles_alone_for_vulkan(name):
    """One Vulkan helper after only those it needs, with the scene block and
    matc_exact's zero, in a fragment shader glslang -V takes."""
    from matc.backends.glsl.dialect import VULKAN
    from shader_support import assert_vulkan_glsl_ok
    need = Needs(VULKAN.library)
    need.helper(name)
    code = "".join(vulkan_helpers()[n].code for n in VULKAN_ORDER if n in need.helpers)
    scene = emit_glsl(compile_paths([str(EVERY)]).program, form="points", dialect="vulkan").source
    decls = scene[scene.index("// The scene's values"):scene.index("// The Vulkan dialect's pins")]
    src = ("#version 450 core\n#define MATC_PRECISE precise\n" + decls + "\n" + code
           + "layout(location = 0) out vec4 harness_color;\nvoid main()\n{\n    harness_color = vec4(0.0);\n}\n")
    assert_vulkan_glsl_ok(src, "frag")


def _recorder():
    return Recorder(Needs(), BakeContext())


def test_recorder_folds_literals_in_float32():
    rec = _recorder()
    big = rec.const(16777216.0)
    assert (big + 1.0).text == "16777216.0"        # float32: the 1 is lost, as numpy's float32
    assert rec.div(rec.const(1.0), rec.const(0.0)).text == "uintBitsToFloat(0x7f800000u)"
    assert rec.lines == []


def test_recorder_prints_each_value_once():
    rec = _recorder()
    x = rec.leaf("s.view.x")
    a, b = x * 2.0, x * 2.0
    assert a is b and rec.lines == ["    MATC_PRECISE float s1 = s.view.x * 2.0;"]


def test_recorded_values_refuse_python_branching():
    x = _recorder().leaf("s.view.x")
    with pytest.raises(TypeError):
        bool(x > 0.0)


def test_semantics_and_glsl_import_no_numpy():
    code = ("import sys, matc.semantics.table, matc.backends.glsl\n"
            "assert 'numpy' not in sys.modules, 'numpy'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
