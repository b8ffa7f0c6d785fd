"""The semantics' ``xp`` namespace over numpy arrays of one dtype (the
arithmetic; matc.engines.evaluate adds the scene).  Here, beside the
semantics and the only module of them that needs numpy (imported only where
it is used), because the passes (tiling's float64 checks) and the front end
(fitting ramps) compute with it as well as the engines above them."""
from __future__ import annotations

import numpy as np


#: up to this many ramp positions, segment counts them (n comparisons) rather
#: than search (NaN: no position is <= it, so -1, where searchsorted puts it
#: past the end, also -1)
_FEW_POSITIONS = 16


class NumpyMath:
    """matc.semantics.xp's operations on numpy arrays of ``dtype``."""

    def __init__(self, dtype):
        self.dtype = np.dtype(dtype)
        self._controls: dict = {}       # id(control) -> (control, its fade parts): fade_control's
        self._counts: dict = {}         # id(part) -> (part, its count of True): of the parts above

    #: How many fade controls' parts are kept (the last ones asked): a texture set's lighting variants
    #: fade by the same mask, one after the other, and the memory they hold stays a few arrays.
    FADE_CONTROLS = 4

    def fade_control(self, c):
        """(1 - c, c == 1, c == 0) of a fade's control ``c``, computed once for every fade of one
        evaluation that reads the same array (matc.semantics.arithmetic's fade asks for them where its
        namespace has this: every lighting variant of a set (matc.run.maps) copies the fades of the
        colour, all of one mask).  The same arrays as computed each time, so the same bits."""
        if not isinstance(c, np.ndarray):
            return 1.0 - c, c == 1.0, c == 0.0
        got = self._controls.get(id(c))
        if got is None or got[0] is not c:      # an id is only its array's while the array is kept
            if len(self._controls) >= self.FADE_CONTROLS:
                for part in self._controls.pop(next(iter(self._controls)))[1][1:]:
                    self._counts.pop(id(part), None)
            got = self._controls[id(c)] = (c, (1.0 - c, c == 1.0, c == 0.0))
            # each fade's where asks how many of c == 1 and c == 0 hold, for every channel of every fade
            # by c (a set's variants: a dozen a band): counted once
            for part in got[1][1:]:
                if isinstance(part, np.ndarray) and part.ndim:
                    self._counts[id(part)] = (part, np.count_nonzero(part))
        return got[1]

    def const(self, x):
        return self.dtype.type(x)

    @staticmethod
    def div(a, b):
        return np.divide(a, b)

    @staticmethod
    def minimum(a, b):
        r = np.minimum(a, b)
        # IEEE 754-2019 minimum: of two equal values (only +-0 differ) the negative one.
        return np.where((a == b) & np.signbit(a), a, np.where(a == b, b, r))

    @staticmethod
    def maximum(a, b):
        r = np.maximum(a, b)
        return np.where((a == b) & np.signbit(a), b, np.where(a == b, a, r))

    def relu(self, a):
        return np.maximum(a, self.dtype.type(0.0))

    @staticmethod
    def sqrt(a):
        return np.sqrt(a)

    @staticmethod
    def floor(a):
        return np.floor(a)

    @staticmethod
    def isfinite(a):
        return np.isfinite(a)

    @staticmethod
    def to_int(a):
        return np.asarray(a).astype(np.int64)

    def to_float(self, n: int):
        return self.dtype.type(n)

    @staticmethod
    def imin(a, b):
        return np.minimum(a, b)

    @staticmethod
    def imod(a, b):
        return np.mod(a, b)

    @staticmethod
    def iclamp(a, low, high):
        return np.clip(a, low, high)

    def where(self, cond, a, b):
        # A number given as a Python float is one of this dtype: np.where of
        # two Python floats is float64, and a one-point ramp's colour
        # (where(isnan(v), nan, c)) carried float64 through every fragment
        # after it, so the float32 path rounded a chain of them once, not each
        # operation (brick, tiles and animated_pulse: a GPU's bits, not these).
        if isinstance(a, float):
            a = self.dtype.type(a)
        if isinstance(b, float):
            b = self.dtype.type(b)
        # Mostly the condition is the same at every point (no NaN here, no point
        # past the ramp's end): then it picks one side whole, which counting
        # finds in a tenth of where's time.  That side is the answer as it
        # is (values are never changed in place) where it already has the
        # result's shape and dtype.
        if isinstance(cond, np.ndarray) and cond.ndim:
            known = self._counts.get(id(cond))
            true = known[1] if known is not None and known[0] is cond else np.count_nonzero(cond)
            pick = b if true == 0 else a if true == cond.size else None
            if isinstance(pick, np.ndarray) and pick.shape == cond.shape and pick.dtype == np.result_type(a, b):
                return pick
        return np.where(cond, a, b)

    @staticmethod
    def isnan(a):
        return np.isnan(a)

    def segment(self, v, positions):
        pos = np.asarray(positions, dtype=self.dtype)
        v = np.asarray(v)
        if pos.size >= 2 and bool(np.all(pos[1:] >= pos[:-1])):
            # non-decreasing (no NaN): the last i with pos[i] <= v is the one segment holding v
            if pos.size <= _FEW_POSITIONS:
                i = -1 + (pos[0] <= v)      # counting is searchsorted's answer, faster when few
                for p in pos[1:]:
                    i += p <= v
            else:
                i = np.searchsorted(pos, v, side="right") - 1
            return np.where(i >= len(pos) - 1, -1, i)
        i = np.full(v.shape, -1, dtype=np.int64)
        for k in range(len(pos) - 2, -1, -1):   # descending, so the first segment wins
            i = np.where((pos[k] <= v) & (v < pos[k + 1]), k, i)
        return i

    def take(self, seq, i):
        # i is in range (the semantics' contract): wrap mode skips the bounds check
        return np.asarray(seq, dtype=self.dtype).take(i, mode="wrap")
