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

from dataclasses import dataclass
from typing import Callable

from matc.ir.fragments import Blender, BlendType, Clamp, Color, Matrix
from matc.semantics.xp import channelwise


def color_value(xp, frag: Color, inputs):
    return tuple(xp.const(c) for c in frag.rgb)


# --------------------------------------------------------------------------- blender

@dataclass(frozen=True)
class BlendOp:
    """How one blend type computes."""
    symbol: str                          # in the language and in IR dumps
    channel: Callable                    # (xp, a, b, c) -> value, per channel


def _fade(xp, a, b, c):
    mixed = a * c + b * (1.0 - c)
    return xp.where(c == 1.0, a, xp.where(c == 0.0, b, mixed))


BLEND_OPS: dict[BlendType, BlendOp] = {
    BlendType.FADE: BlendOp("mix", _fade),
    BlendType.ADD: BlendOp("+", lambda xp, a, b, c: a + b),
    BlendType.SUBTRACT: BlendOp("-", lambda xp, a, b, c: a - b),
    BlendType.MULTIPLY: BlendOp("*", lambda xp, a, b, c: a * b),
    BlendType.DIVIDE: BlendOp("/", lambda xp, a, b, c: xp.div(a, b)),
}


def blender_reads(frag: Blender, context=None) -> tuple:
    return ("data_a", "data_b", "control") if frag.type == BlendType.FADE else ("data_a", "data_b")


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


def matrix_value(xp, frag: Matrix, inputs):
    return matrix(xp, frag, inputs.get("data", (0.0, 0.0, 0.0)))
