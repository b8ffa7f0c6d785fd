"""The suite's own lint cache: lint runs in tests (in-process and in child
processes, which inherit the environment) keep their cache in a temporary
folder, never in the user's cache directory.  Each pytest-xdist worker has a
folder of its own: a worker inherits the environment of the process that
started it, and two workers sharing one cache would see each other's runs."""
import os
import shutil
import tempfile

import pytest

import cli_support

_CACHE = tempfile.mkdtemp(prefix="matc-test-cache-")
# The folder this file chose (in this process or in the one that started a
# worker) is replaced; one the user chose is kept.
if os.environ.get("MATC_CACHE_DIR", _CACHE) == os.environ.get("MATC_TEST_CACHE_DIR", _CACHE):
    os.environ["MATC_CACHE_DIR"] = os.environ["MATC_TEST_CACHE_DIR"] = _CACHE


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)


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
