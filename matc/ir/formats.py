"""What the two interchange formats call things, written by the back-ends
(matc.backends.wire, matc.backends.json_graph) and read by the readers
(matc.readers.wire, matc.readers.json_graph): here, below both, so that
neither side imports the other.

The protocol bytes are Verse material commands as the reference
implementation (protocol release 6) speaks them (shared/spec/wire-format.md);
the JSON graph is matc's own format, matc-graph (its schema is
matc/data/matc-graph.schema.json)."""
from __future__ import annotations

import math

from matc.ir.fragments import FragmentType

# --------------------------------------------------------------------------- protocol bytes

CMD_NODE_CREATE = 10
CMD_FRAGMENT_CREATE = 68
NODE_TYPE_MATERIAL = 2
NO_LINK = 0xFFFF
U32_ANY = 0xFFFFFFFF          # "server chooses": never a usable node id here
#: How a real64 field's bytes may be ordered: the reference implementation's word order, or plain big-endian.
REAL64_ORDERS = ("reference", "big-endian")

# --------------------------------------------------------------------------- matc JSON

FORMAT = "matc-graph"
VERSION = 1
SPECIAL_REALS = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "-0.0": -0.0}
TYPE_NAMES = {t: t.name.lower() for t in FragmentType}
TYPES_BY_NAME = {v: k for k, v in TYPE_NAMES.items()}
POINT_KEYS = ("pos", "red", "green", "blue")
