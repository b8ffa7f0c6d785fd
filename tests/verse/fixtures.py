"""pytest fixtures for the Verse tests (loaded by tests/conftest.py through
``pytest_plugins``, so every test file can ask for them):

* ``verse_host``: a running VerseHost on a free 127.0.0.1 port, accepting any login;
* ``verse_host_factory(**options)``: more hosts, with options (accounts=, mode=, ...);
  all are stopped at the end of the test;
* ``lossy_proxy``: a LossyProxy (10 % drop, 5 % duplicates, 5 % reordered, seed 22)
  in front of ``verse_host``; clients connect to ``lossy_proxy.server``.
"""
import pytest

from verse.host import VerseHost
from verse.proxy import LossyProxy


@pytest.fixture
def verse_host_factory():
    made = []

    def make(**options) -> VerseHost:
        host = VerseHost(**options).start()
        made.append(host)
        return host
    yield make
    for host in made:
        host.stop()


@pytest.fixture
def verse_host(verse_host_factory) -> VerseHost:
    return verse_host_factory()


@pytest.fixture
def lossy_proxy(verse_host):
    with LossyProxy(verse_host.address) as proxy:
        yield proxy
