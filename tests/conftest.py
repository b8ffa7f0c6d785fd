"""The suite's own lint cache: lint runs in tests (in-process and in child
processes, which inherit the environment) keep their cache in a temporary
folder, never in the user's cache directory."""
import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="matc-test-cache-")
os.environ.setdefault("MATC_CACHE_DIR", _CACHE)


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)
