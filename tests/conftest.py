"""The suite's own lint cache: lint runs in tests (in-process and in child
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

_CACHE = tempfile.mkdtemp(prefix="matc-test-cache-")
# The folder this file chose (in this process or in the one that started a
# worker) is replaced; one the user chose is kept.
if os.environ.get("MATC_CACHE_DIR", _CACHE) == os.environ.get("MATC_TEST_CACHE_DIR", _CACHE):
    os.environ["MATC_CACHE_DIR"] = os.environ["MATC_TEST_CACHE_DIR"] = _CACHE


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)

# A background job of a non-interactive shell (`nohup pytest ... &`) starts
# with SIGINT (and, under nohup, SIGHUP) ignored, and a process a test starts
# inherits that, so the tests that interrupt a run would see it ignore the
# signal.  Handlers, unlike SIG_IGN, are not inherited: Ctrl-C stops pytest
# again, a hang-up still does not, and children start with the defaults.
for _name, _handler in (("SIGINT", signal.default_int_handler), ("SIGHUP", lambda signum, frame: None)):
    if hasattr(signal, _name) and signal.getsignal(getattr(signal, _name)) == signal.SIG_IGN:
        signal.signal(getattr(signal, _name), _handler)


@pytest.fixture
def matc_inprocess():
    """``matc_inprocess(*args, input=, cwd=, env=, text=)``: ``matc.cli.main``
    in this process (cli_support.matc), the fast way to run a command."""
    return cli_support.matc


@pytest.fixture
def matc_subprocess():
    """``matc_subprocess(*args, input=, cwd=, env=, program=, timeout=, text=)``:
    a real ``python -m matc`` process (cli_support.process), for signals,
    streams, exit statuses and the console script."""
    return cli_support.process
