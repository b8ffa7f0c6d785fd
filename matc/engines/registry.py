"""Which bake engines this matc has, without importing any of them (numpy
included), so that ``matc bake --help`` and its errors can list them.

* ``numpy``: the reference evaluator (matc.engines.evaluate), always present.
* a plug-in: a module ``matc/engines/plugins/<name>.py`` that defines ``installed()``
  (are its requirements importable? cheap, silent) and ``register(engines)``
  (put the engine function into matc.engines.bands.ENGINES); ``gl`` is one.
* ``auto``: not an engine but a rule, the first of AUTO_ORDER that is
  installed and can bake the settings here (matc.engines.bands.resolve_engine).
"""
from __future__ import annotations

import importlib
import pkgutil

AUTO = "auto"
REFERENCE = "numpy"

#: auto takes the first of these that can bake the settings (gl: the GLSL
#: compute form on a GL driver; wgpu: the WGSL one on a WebGPU adapter, where
#: there is no GL (macOS, Windows), but not on a CPU adapter; numpy everywhere).
#: Measured here (2 cores, loaded), 2048² of bench/materials/noise_ramp_light.mat,
#: CPU time (wall times swing with the load): gl on llvmpipe 0.38-0.45 s, wgpu on
#: lavapipe (a CPU Vulkan driver) 0.30-0.35 s, numpy in one process 0.47-0.65 s;
#: but opening lavapipe costs a fresh process 0.9 s CPU more, more than a bake of
#: that size saves, so a CPU adapter is passed over (wgpu_compute's auto_skip).
AUTO_ORDER = ("gl", "wgpu", REFERENCE)

def plugin_names() -> list[str]:
    """The engine modules in the matc package, installed or not (not imported)."""
    from matc.engines.plugins import __path__ as pkg_path
    return sorted(m.name for m in pkgutil.iter_modules(pkg_path))


def plugin(name: str):
    """The module of plug-in engine ``name``, or None when there is none."""
    if name not in plugin_names():
        return None
    try:
        return importlib.import_module(f"matc.engines.plugins.{name}")
    except ImportError:
        return None


def installed() -> list[str]:
    """The engines ``--engine`` accepts here, auto first, then numpy, then the
    plug-ins whose requirements are installed."""
    names = [AUTO, REFERENCE]
    for name in plugin_names():
        mod = plugin(name)
        if mod is not None and mod.installed():
            names.append(name)
    return names


def help_text() -> str:
    """--engine's help: what auto means and what is installed here."""
    others = " or ".join(n for n in AUTO_ORDER if n != REFERENCE)
    return (f"Evaluator. auto: {others} where it can bake the settings (a GL driver or a GPU WebGPU adapter, "
            "float32), else numpy; "
            f"numpy: the reference. Installed here: {', '.join(installed())}.")
