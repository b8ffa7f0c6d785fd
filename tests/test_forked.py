"""matc.system.forked: a job's parts in this process and forked ones."""
import os

import pytest

from matc.system.forked import run_parts

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork here")


def _no_children_left() -> bool:
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return True
    return False


def test_the_results_come_back_in_the_parts_order_and_nothing_is_pickled_on_the_way_in():
    # the parts and fn are closures (they do not pickle): the children inherit them
    parts = [(lambda i=i: i * i) for i in range(37)]
    assert run_parts(lambda p: [p(), "x" * p()], parts, 3) == [[i * i, "x" * (i * i)] for i in range(37)]
    assert _no_children_left()


def test_parts_a_child_fails_or_dies_on_are_run_again_here():
    me = os.getpid()

    def raising(i):
        if os.getpid() != me:
            raise RuntimeError("in a child")
        return i + 1

    def dying(i):
        if os.getpid() != me:
            os._exit(3)
        return i + 1
    assert run_parts(raising, list(range(20)), 2) == list(range(1, 21))
    assert run_parts(dying, list(range(20)), 3) == list(range(1, 21))
    assert _no_children_left()


def test_an_error_is_raised_here_as_without_children_and_no_child_outlives_it():
    def fn(i):
        if i == 5:
            raise ValueError(i)     # in the child that takes it, and then here
        return i
    with pytest.raises(ValueError):
        run_parts(fn, list(range(8)), 2)
    assert _no_children_left()


def test_nothing_to_share_is_left_to_the_caller():
    assert run_parts(str, ["a"], 2) is None          # one part
    assert run_parts(str, list(range(5)), 1) is None  # one process
    assert run_parts(str, list(range(300)), 2) is None
