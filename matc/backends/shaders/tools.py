"""The external shader tools the SPIR-V, HLSL and MSL targets run: each found
on PATH, each missing one a usage error (exit 2) naming its Debian package,
each run in a temporary directory so that nothing but the requested output is
ever written."""
from __future__ import annotations

import shutil
import subprocess
import tempfile
import threading
from collections import OrderedDict
from pathlib import Path

from matc.diagnostics import MatcError, diag

#: tool -> the Debian package that installs it
PACKAGES = {"glslangValidator": "glslang-tools", "spirv-val": "spirv-tools", "spirv-cross": "spirv-cross"}
#: what each target runs
NEEDED = {"glsl": (), "glsl-vulkan": (), "spirv": ("glslangValidator", "spirv-val"),
          "hlsl": ("glslangValidator", "spirv-val", "spirv-cross"),
          "msl": ("glslangValidator", "spirv-val", "spirv-cross"), "wgsl": ()}
#: a shader the tools take longer than this on is refused, not waited for
TIMEOUT_S = 300
#: Runs remembered, by tool, arguments and input bytes: emitting HLSL and MSL of
#: one material (a Unity and an Apple build, say) compiles and validates the
#: same SPIR-V, and a tool's answer is a function of what it was given.  Only
#: successful runs; the oldest goes first.
_REMEMBERED = 16
_RUNS: OrderedDict = OrderedDict()
_RUNS_LOCK = threading.Lock()


def _error(msg: str) -> MatcError:
    return MatcError([diag("E901", msg)])


def find(name: str, target: str) -> str:
    """The path of tool ``name``, or the error saying what to install."""
    path = shutil.which(name)
    if path is None:
        pkg = PACKAGES[name]
        raise _error(f"--target {target} needs {name}, which is not on PATH: install Debian's {pkg} "
                     f"(apt-get install {pkg}) or your system's package of it")
    return path


def check_tools(target: str) -> None:
    """Every tool ``target`` runs is there (before any work is done)."""
    for name in NEEDED.get(target, ()):
        find(name, target)


def _key(exe: str, args: list, inputs: dict, output: str) -> tuple:
    return exe, tuple(args), tuple(sorted(inputs.items())), output


def run(name: str, target: str, args: list, inputs: dict, output: str = "") -> bytes:
    """Run tool ``name`` with ``args`` in a fresh directory holding ``inputs``
    (file name -> bytes); the bytes of ``output`` there ("" : its standard
    output).  A tool that fails is an error quoting its first lines."""
    exe = find(name, target)
    key = _key(exe, args, inputs, output)
    got = _recalled(key)
    if got is None:
        stdout, files = _run(exe, name, target, args, inputs, (output,) if output else ())
        got = files[0] if output else stdout
        _keep(key, got)
    return got


def recall(name: str, target: str, args: list, inputs: dict, output: str = ""):
    """What ``run`` would answer from what it remembers (None: it would run the tool)."""
    return _recalled(_key(find(name, target), args, inputs, output))


def remember(name: str, target: str, args: list, inputs: dict, output: str, got: bytes) -> None:
    """``got`` is ``run``'s answer to these (a run of its own, or a part of
    one run that answered several: run_outputs)."""
    _keep(_key(find(name, target), args, inputs, output), got)


def _recalled(key: tuple):
    with _RUNS_LOCK:
        got = _RUNS.get(key)
        if got is not None:
            _RUNS.move_to_end(key)
    return got


def _keep(key: tuple, got: bytes) -> None:
    with _RUNS_LOCK:
        _RUNS[key] = got
        _RUNS.move_to_end(key)
        while len(_RUNS) > _REMEMBERED:
            _RUNS.popitem(last=False)


def run_outputs(name: str, target: str, args: list, inputs: dict, outputs: tuple) -> list:
    """``run`` of a tool that writes several files: the bytes of each of
    ``outputs`` (nothing remembered: the caller remembers each part as the
    answer of a run of its own)."""
    return _run(find(name, target), name, target, args, inputs, outputs)[1]


def _run(exe: str, name: str, target: str, args: list, inputs: dict, outputs: tuple) -> tuple:
    """(standard output, each of ``outputs``' bytes) of one run."""
    with tempfile.TemporaryDirectory(prefix="matc-shader-") as d:
        for fname, data in inputs.items():
            (Path(d) / fname).write_bytes(data)
        try:
            r = subprocess.run([exe, *args], cwd=d, capture_output=True, timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise _error(f"{name} took more than {TIMEOUT_S} s on the shader; nothing written") from None
        except OSError as e:
            raise _error(f"{name} could not be run: {e.strerror or e}") from None
        said = (r.stdout + r.stderr).decode("utf-8", "replace").strip().splitlines()
        if r.returncode != 0:
            # matc's own shader refused: a matc bug, reported as such, never a traceback
            head = "; ".join(line.strip() for line in said if line.strip())[:600]
            raise _error(f"{name} refused the shader matc made for --target {target} "
                         f"(please report it): {head}")
        return r.stdout, [(Path(d) / output).read_bytes() for output in outputs]
