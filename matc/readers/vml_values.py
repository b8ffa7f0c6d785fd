"""How VML writes values: numbers in the many formats real files use, ids
such as f3 and n4, and the short forms messages quote them in."""
from __future__ import annotations

import difflib
import math
import re
from typing import Optional

from matc.display import display
from matc.limits import MAX_LISTED_IDS

_ID = re.compile(r"[a-z]?([0-9]{1,12})\Z")   # f3, n4, or a bare 3; longer numbers fit no id

_PLAIN = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")
_MSVC = re.compile(r"([+-]?)\d+(\.\d*)?#(INF|IND|QNAN|SNAN)\d*\Z", re.I)
_SPECIAL = {"nan": math.nan, "+nan": math.nan, "-nan": math.nan, "inf": math.inf, "+inf": math.inf,
            "-inf": -math.inf, "infinity": math.inf, "+infinity": math.inf, "-infinity": -math.inf}


def read_real(text: str) -> tuple[Optional[float], Optional[str]]:
    """A VML number: (value, None) for a plain decimal, (value, how) for an odd
    format read anyway, (None, why) for text that is no number."""
    t = text.strip()
    if _PLAIN.match(t):
        return float(t), None
    low = t.lower()
    if low in _SPECIAL:
        return _SPECIAL[low], None
    m = _MSVC.match(t)
    if m:   # Microsoft C runtime's printf of inf and NaN: 1.#INF, -1.#IND, 1.#QNAN
        kind = m.group(3).upper()
        v = math.nan if kind != "INF" else (-math.inf if m.group(1) == "-" else math.inf)
        return v, f"'{t}' is how Microsoft's C library printed {'infinity' if kind == 'INF' else 'NaN'}"
    if t[-1:] in ("f", "F") and _PLAIN.match(t[:-1]):
        return float(t[:-1]), f"'{t}' has a C float suffix"
    if t.count(",") == 1 and "." not in t and _PLAIN.match(t.replace(",", ".")):
        return float(t.replace(",", ".")), f"'{t}' uses a decimal comma"
    if re.match(r"[+-]?0[xX]", t):
        try:
            if re.match(r"[+-]?0[xX][0-9a-fA-F]+\Z", t):
                return float(int(t, 16)), f"'{t}' is a hexadecimal integer"
            return float.fromhex(t), f"'{t}' is a C99 hexadecimal float"
        except (ValueError, OverflowError):
            pass
    if not t:
        return None, "is empty"
    return None, f"'{_short(t)}' is not a number"


def _short(t: str) -> str:
    return display(t if len(t) <= 30 else t[:27] + "...")


def _listed(words) -> str:
    """Words joined with commas, at most MAX_LISTED_IDS of them (a message
    repeated for each of n fragments must not list all n)."""
    words = list(words)
    if not words:
        return "none"
    more = len(words) - MAX_LISTED_IDS
    return ", ".join(words[:MAX_LISTED_IDS]) + (f" and {more} more" if more > 0 else "")


def _id_number(text: str) -> Optional[int]:
    """The number of an id such as f3 or n4 (or a bare 3); None if it is none."""
    m = _ID.match(text)
    return int(m.group(1)) if m else None


def _hint(word: str, candidates) -> str:
    # Compare what differs: every fragment element starts "fragment-", every
    # blend name "VN_M_BLEND_", and that shared prefix would make anything look close.
    cands = sorted(candidates)
    pre = _common_prefix(cands) if len(cands) > 1 else ""
    if not word.startswith(pre):
        pre = ""
    tails = {c[len(pre):]: c for c in cands}
    close = difflib.get_close_matches(word[len(pre):], sorted(tails), n=1, cutoff=0.75)
    return f"; did you mean '{tails[close[0]]}'?" if close else ""


def _common_prefix(words) -> str:
    import os.path
    pre = os.path.commonprefix(list(words))
    return pre[:pre.rfind("_") + 1] if "_" in pre else pre[:pre.rfind("-") + 1]
