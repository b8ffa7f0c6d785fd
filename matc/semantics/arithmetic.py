"""Color, blender, clamp and matrix: the fragments that compute from their
inputs alone.

Choices where the published text is open (documented in matc-language(7)):

* FADE selects exactly: control == 1 gives A, control == 0 gives B, unchanged,
  so an inf or NaN on the input that is faded out does not leak through
  (``inf * 0``).  Otherwise ``A*c + B*(1-c)``.  Only FADE reads its control.
* MATRIX uses the 3x3 upper-left block of the row-major matrix (the fourth
  input element is 0, so the fourth column never contributes) and skips
  coefficients that are exactly 0: the matrix is a compile-time constant, so
  ``0 * inf`` would only be an accident of the encoding.  A row is summed left
  to right starting from its first non-zero term; a row of zeros gives +0.0.
  So the identity matrix is exactly the identity, NaN and -0.0 included, and
  a matrix of zeros does not read its input.
* CLAMP is IEEE 754-2019 minimum/maximum: NaN in gives NaN out, and -0.0 is
  below +0.0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

from matc.ir.fragments import Blender, BlendType, Clamp, Color, Matrix
from matc.semantics.xp import channelwise

#: Looks up a link's constant value: its triple, or None when not constant.
ConstantOf = Callable[[Optional[int]], Optional[tuple]]


def color_value(xp, frag: Color, inputs):
    return tuple(xp.const(c) for c in frag.rgb)


# --------------------------------------------------------------------------- blender

def _all(value, pred) -> bool:
    return value is not None and all(pred(c) for c in value)


def _one(x: float) -> bool:
    return x == 1.0


def _pos_zero(x: float) -> bool:
    return x == 0.0 and math.copysign(1.0, x) > 0


def _neg_zero(x: float) -> bool:
    return x == 0.0 and math.copysign(1.0, x) < 0


@dataclass(frozen=True)
class BlendOp:
    """How one blend type computes, and what follows from it."""
    #: the language's infix operator for it (``a + b``); None: written as a call (``mix``)
    operator: Optional[str]
    channel: Callable                    # (xp, a, b, c) -> value, per channel
    #: the value reads the control link (only a fade mixes by it)
    reads_control: bool = False
    #: x op c == x bit for bit, NaN and -0.0 included, for every x, when c
    #: (a channel of B) passes this test; and c op x == x (a channel of A)
    right_identity: Optional[Callable[[float], bool]] = None
    left_identity: Optional[Callable[[float], bool]] = None
    #: whether the value is an affine function of the inputs in ``varying``
    #: (the others held fixed): (a, b, c varying) -> bool
    affine: Callable[[bool, bool, bool], bool] = lambda a, b, c: False


def _fade(xp, a, b, c):
    # A namespace may keep a control's parts for the fades that share it (numpy_xp's fade_control: a
    # set's lighting variants fade by one mask); the others compute them here, in this order (the
    # recorder binds its temporaries as they come).
    parts = getattr(xp, "fade_control", None)
    if parts is not None:
        rest, is_one, is_zero = parts(c)
        return xp.where(is_one, a, xp.where(is_zero, b, a * c + b * rest))
    mixed = a * c + b * (1.0 - c)
    return xp.where(c == 1.0, a, xp.where(c == 0.0, b, mixed))


# Not identities, deliberately: x + (+0) (-0.0 + 0.0 is +0.0), x - (-0) (the
# same sum), x * 0 (NaN and inf), 0 / x.
BLEND_OPS: dict[BlendType, BlendOp] = {
    BlendType.FADE: BlendOp(None, _fade, reads_control=True,
                            affine=lambda a, b, c: not c),   # for a fixed control
    BlendType.ADD: BlendOp("+", lambda xp, a, b, c: a + b, right_identity=_neg_zero, left_identity=_neg_zero,
                           affine=lambda a, b, c: True),
    BlendType.SUBTRACT: BlendOp("-", lambda xp, a, b, c: a - b, right_identity=_pos_zero,
                                affine=lambda a, b, c: True),
    BlendType.MULTIPLY: BlendOp("*", lambda xp, a, b, c: a * b, right_identity=_one, left_identity=_one,
                                affine=lambda a, b, c: not (a and b)),
    BlendType.DIVIDE: BlendOp("/", lambda xp, a, b, c: xp.div(a, b), right_identity=_one,
                              affine=lambda a, b, c: not b),
}


def blend_op(frag: Blender) -> Optional[BlendOp]:
    """The blend type's op; None for a type that is not one (an invalid graph,
    which the validator reports)."""
    try:
        return BLEND_OPS.get(frag.type)
    except TypeError:               # an unhashable value in the type field
        return None


def blender_reads(frag: Blender, context=None) -> tuple:
    op = blend_op(frag)
    return ("data_a", "data_b", "control") if op is not None and op.reads_control else ("data_a", "data_b")


def is_sum(frag) -> bool:
    """Whether ``frag`` is an add blender (A + B)."""
    return isinstance(frag, Blender) and frag.type == BlendType.ADD


def blender_identity(frag: Blender, constant: ConstantOf) -> Optional[str]:
    """The link field whose value ``frag``'s is bit for bit, given its
    constant inputs, or None (a fade with a control exactly 1 gives A, exactly
    0 gives B: ``-0.0 == 0`` selects B in _fade too)."""
    op = blend_op(frag)
    if op is None:
        return None
    if op.reads_control:
        cc = constant(frag.control)
        if _all(cc, lambda c: c == 1.0):
            return "data_a"
        return "data_b" if _all(cc, lambda c: c == 0.0) else None
    if op.right_identity is not None and _all(constant(frag.data_b), op.right_identity):
        return "data_a"
    if op.left_identity is not None and _all(constant(frag.data_a), op.left_identity):
        return "data_b"
    return None


def blender_affine(frag: Blender, varying) -> bool:
    op = blend_op(frag)
    return op is not None and op.affine(*(n in varying for n in ("data_a", "data_b", "control")))


def blend(xp, frag: Blender, a, b, c):
    """``a``, ``b``, ``c``: triples (missing links read as black)."""
    op = BLEND_OPS[frag.type].channel
    return channelwise(lambda ai, bi, ci: op(xp, ai, bi, ci), a, b, c)


def blender_value(xp, frag: Blender, inputs):
    black = (0.0, 0.0, 0.0)
    return blend(xp, frag, inputs["data_a"], inputs["data_b"], inputs.get("control", black))


# --------------------------------------------------------------------------- clamp

def clamp(xp, frag: Clamp, x):
    f = xp.minimum if frag.min else xp.maximum
    return tuple(f(x[i], xp.const(lim)) for i, lim in enumerate(frag.limit))


def clamp_value(xp, frag: Clamp, inputs):
    return clamp(xp, frag, inputs["data"])


def clamp_identity(frag: Clamp, constant: ConstantOf) -> Optional[str]:
    """``min(x, +inf)`` and ``max(x, -inf)`` are x, bit for bit."""
    bound = math.inf if frag.min else -math.inf
    return "data" if all(x == bound for x in frag.limit) else None


# --------------------------------------------------------------------------- matrix

def matrix_rows(frag: Matrix):
    """Per output channel, the (input channel, coefficient) terms that count."""
    m = frag.matrix
    return tuple(tuple((j, m[4 * i + j]) for j in range(3) if m[4 * i + j] != 0.0)
                 for i in range(3))


def matrix_reads(frag: Matrix, context=None) -> tuple:
    return ("data",) if any(matrix_rows(frag)) else ()


def matrix(xp, frag: Matrix, x):
    out = []
    for terms in matrix_rows(frag):
        acc = None
        for j, k in terms:
            t = x[j] * xp.const(k) if k != 1.0 else x[j]
            acc = t if acc is None else acc + t
        out.append(xp.const(0.0) if acc is None else acc)
    return tuple(out)


_IDENTITY_ROWS = (((0, 1.0),), ((1, 1.0),), ((2, 1.0),))


def matrix_identity(frag: Matrix, constant: ConstantOf) -> Optional[str]:
    """A matrix whose 3x3 block is the identity is exact (see ``matrix``)."""
    return "data" if matrix_rows(frag) == _IDENTITY_ROWS else None


def matrix_value(xp, frag: Matrix, inputs):
    return matrix(xp, frag, inputs.get("data", (0.0, 0.0, 0.0)))
