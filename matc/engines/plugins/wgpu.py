"""``matc bake --engine wgpu``: the plug-in entry that matc.engines.registry
finds by name.  Importing it is cheap (no numpy, no wgpu); the engine itself
is matc.engines.wgpu_compute.wgpu_bake_engine."""
from __future__ import annotations

import importlib.util


def installed() -> bool:
    """wgpu is importable (whether an adapter answers is the engine's question)."""
    return importlib.util.find_spec("wgpu") is not None


def register(engines: dict) -> None:
    from matc.engines.wgpu_compute import wgpu_bake_engine
    engines["wgpu"] = wgpu_bake_engine
