"""The interval namespace's add, sub and mul, written out for speed, are its
_corners of operator.add, .sub and .mul: the same interval, ends and the
signs of zero ends included, on every pair of a grid of special values."""
import math
import operator

from matc.semantics import interval as I
from matc.semantics.interval import INF, Interval

_ENDS = (-INF, -1e308, -3.0, -0.0, 0.0, 0.5, 1e308, INF)
_INTERVALS = [Interval(lo, hi, nan) for lo in _ENDS for hi in _ENDS for nan in (False, True)]   # empty ones too


def _mul_by_corners(a, b):
    zero_inf = (a.contains(0.0) and I._has_inf(b)) or (b.contains(0.0) and I._has_inf(a))
    finite_zero = (a.contains(0.0) and I._has_finite(b)) or (b.contains(0.0) and I._has_finite(a))
    return I._corners(operator.mul, a, b, zero_inf, (0.0,) if zero_inf and finite_zero else ())


def _exactly(x: Interval) -> tuple:
    return x.lo, math.copysign(1.0, x.lo), x.hi, math.copysign(1.0, x.hi), x.may_nan


def test_add_sub_and_mul_are_their_corners():
    for a in _INTERVALS:
        for b in _INTERVALS:
            assert _exactly(I.add(a, b)) == _exactly(I._corners(operator.add, a, b)), (a, b)
            assert _exactly(I.sub(a, b)) == _exactly(I._corners(operator.sub, a, b)), (a, b)
            assert _exactly(I.mul(a, b)) == _exactly(_mul_by_corners(a, b)), (a, b)


def test_the_corners_of_a_product_with_an_infinite_end_around_zero():
    # 0 * inf is NaN; the finite values around it bound the rest, and 0 is among them
    assert I.mul(Interval(-1.0, 1.0), Interval(2.0, INF)) == Interval(-INF, INF, True)
    assert I.mul(Interval(0.0, 0.0), Interval(1.0, INF)) == Interval(0.0, 0.0, True)
    assert I.add(Interval(-INF, 0.0), Interval(0.0, INF)) == Interval(-INF, INF, True)
