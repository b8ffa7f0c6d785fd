"""``matc bake --engine gl`` (and auto's first choice): the plug-in entry that
matc.engines.registry finds by name.  Importing it is cheap (no numpy, no moderngl);
the engine itself is matc.engines.gl_compute.gl_bake_engine."""
from __future__ import annotations

import importlib.util


def installed() -> bool:
    """moderngl is importable (whether a GL driver answers is gl_engine's question)."""
    return importlib.util.find_spec("moderngl") is not None


def register(engines: dict) -> None:
    from matc.engines.gl_compute import gl_bake_engine
    engines["gl"] = gl_bake_engine
