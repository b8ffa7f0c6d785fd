"""What every test shares: the runners of the ``matc`` command (fixtures
``matc_inprocess``, ``matc_subprocess``, ``matc_start``: cli_support's, the
only ways tests run it), ``material``, ``compiled``, ``compiled_file`` and ``codes``, and the set-up below.

The suite's own lint cache: lint runs in tests (in-process and in child
processes, which inherit the environment) keep their cache in a temporary
folder, never in the user's cache directory.  Each pytest-xdist worker has a
folder of its own: a worker inherits the environment of the process that
started it, and two workers sharing one cache would see each other's runs."""
import os
import shutil
import signal
import tempfile

import pytest

import cli_support

# verse_host, verse_host_factory, lossy_proxy: the test-side Verse host (tests/verse/README.md)
pytest_plugins = ["verse.fixtures"]

# Mesa's software drivers (llvmpipe for GL, lavapipe for Vulkan) compile each
# shader with LLVM, and on a fresh machine Mesa's shader cache is empty: there
# the GL and WebGPU tests spent ~290 of the suite's ~790 CPU s compiling.
# Four-wide (SSE) code instead of eight-wide (AVX2) compiles in two thirds of
# the time (tests/test_shaders, test_wgpu_engine and test_glsl_gl with an empty
# cache: 375 -> 250 CPU s) and runs every shader the same per invocation: the
# bit-for-bit tests against the evaluator pass either way.  A width the
# person running the tests chose is kept; child processes inherit it.
os.environ.setdefault("LP_NATIVE_VECTOR_WIDTH", "128")

_CACHE = tempfile.mkdtemp(prefix="matc-test-cache-")
# The folder this file chose (in this process or in the one that started a
# worker) is replaced; one the user chose is kept.
if os.environ.get("MATC_CACHE_DIR", _CACHE) == os.environ.get("MATC_TEST_CACHE_DIR", _CACHE):
    os.environ["MATC_CACHE_DIR"] = os.environ["MATC_TEST_CACHE_DIR"] = _CACHE


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.hookimpl(tryfirst=True)
def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker more than the cores this process may use.  The
    suite waits on sockets, timers and child processes (a Verse host's resends,
    a Dask worker's heartbeat, a signal's delivery: ~100 s of its tests' wall
    time on the 2-core machine): with a worker a core, a core idles through
    each wait; a worker more fills them.  PYTEST_XDIST_AUTO_NUM_WORKERS, as
    pytest-xdist reads it, still decides where it is set."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores + 1


def pytest_collection_modifyitems(session, config, items):
    """The files that hold a test marked slow first, each file's tests
    together and in their order (so a fixture of a file's scope is made
    once): run on pytest-xdist's workers, a test of 10-40 s that came last
    kept one worker busy while the others had nothing left; the short ones
    now fill the end."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items[:] = sorted(items, key=lambda item: item.path not in slow)


# The in-process runs stand for a matc process, so the worker's cyclic
# collector is tuned as matc tunes its own (matc.system.collector): at
# CPython's defaults its passes walked the worker's whole heap, half the CPU
# of an 80,000-deep lint (7.1 s, against 4.3 s tuned).  A library caller's
# settings are left alone: tests/test_collector.py checks that in a process
# of its own.
from matc.system import collector  # noqa: E402
collector.tune()

# A background job of a non-interactive shell (`nohup pytest ... &`) starts
# with SIGINT (and, under nohup, SIGHUP) ignored, and a process a test starts
# inherits that, so the tests that interrupt a run would see it ignore the
# signal.  Handlers, unlike SIG_IGN, are not inherited: Ctrl-C stops pytest
# again, a hang-up still does not, and children start with the defaults.
for _name, _handler in (("SIGINT", signal.default_int_handler), ("SIGHUP", lambda signum, frame: None)):
    if hasattr(signal, _name) and signal.getsignal(getattr(signal, _name)) == signal.SIG_IGN:
        signal.signal(getattr(signal, _name), _handler)


@pytest.fixture(scope="session")
def matc_inprocess():
    """``matc_inprocess(*args, input=, cwd=, env=, text=)``: ``matc.cli.main``
    in this process (cli_support.matc), the fast way to run a command."""
    return cli_support.matc


@pytest.fixture(scope="session")
def matc_subprocess():
    """``matc_subprocess(*args, input=, cwd=, env=, program=, timeout=, text=)``:
    a real ``python -m matc`` process (cli_support.process), for signals,
    streams, exit statuses and the console script."""
    return cli_support.process


@pytest.fixture(scope="session")
def matc_start():
    """``matc_start(*args, cwd=, env=, stdin=, stdout=, stderr=)``: the process
    matc_subprocess runs, started and not waited for (a ``subprocess.Popen``),
    for a test that signals it or talks to it (cli_support.start)."""
    return cli_support.start


@pytest.fixture(scope="session")          # a function: hypothesis tests may take it too
def material():
    """``material(source, name="m.mat", warnings=False)``: the first material
    of the ``.mat`` text ``source`` as the front end lowers it (no passes), with
    no diagnostics (``warnings=True`` allows all but errors)."""
    from matc.frontend.loader import load_source

    def first(source: str, name: str = "m.mat", warnings: bool = False):
        r = load_source(source, name)
        unwanted = [d for d in r.diagnostics if not warnings or d.code.startswith("E")]
        assert not unwanted, [f"{d.code} {d.message}" for d in unwanted]
        return r.materials[0]
    return first


@pytest.fixture(scope="session")
def compiled_file():
    """``compiled_file(path)``: the first material of the ``.mat`` file at
    ``path`` compiled where it lies (its imports found beside it) through
    every pass (matc.compiler.compile_paths), as a bake or preview of that
    file gets it; the compile must succeed."""
    from matc.compiler import compile_paths

    def first(path):
        res = compile_paths([str(path)])
        assert res.program is not None, res.diagnostics
        return res.program.materials[0]
    return first


@pytest.fixture(scope="session")
def compiled(compiled_file):
    """``compiled(source, directory, name="m.mat")``: compiled_file of the
    ``.mat`` text ``source`` written to ``directory/name``."""
    def first(source: str, directory, name: str = "m.mat"):
        p = directory / name
        p.write_text(source, encoding="utf-8")
        return compiled_file(p)
    return first


@pytest.fixture(scope="session")
def codes():
    """``codes(x)``: the diagnostic codes, in order, of ``x``: a result with
    ``.diagnostics`` or the diagnostics themselves."""
    return lambda x: [d.code for d in getattr(x, "diagnostics", x)]
