"""Which bake engines this matc has, without importing any of them (numpy
included), so that ``matc bake --help`` and its errors can list them.

* ``numpy``: the reference evaluator (matc.runtime.evaluate), always present.
* a plug-in: a module ``matc/runtime/engine_<name>.py`` that defines ``installed()``
  (are its requirements importable? cheap, silent) and ``register(engines)``
  (put the engine function into matc.runtime.bake.ENGINES); ``gl`` is one.
* ``auto``: not an engine but a rule, the first of AUTO_ORDER that is
  installed and can bake the settings here (matc.runtime.bake.resolve_engine).
"""
from __future__ import annotations

import importlib
import pkgutil

AUTO = "auto"
REFERENCE = "numpy"

#: auto takes the first of these that can bake the settings (gl: the GLSL
#: compute form on a GL driver; numpy everywhere).
AUTO_ORDER = ("gl", REFERENCE)

_PREFIX = "engine_"


def plugin_names() -> list[str]:
    """The engine modules in the matc package, installed or not (not imported)."""
    from matc.runtime import __path__ as pkg_path
    return sorted(m.name[len(_PREFIX):] for m in pkgutil.iter_modules(pkg_path) if m.name.startswith(_PREFIX))


def plugin(name: str):
    """The module of plug-in engine ``name``, or None when there is none."""
    if name not in plugin_names():
        return None
    try:
        return importlib.import_module(f"matc.runtime.{_PREFIX}{name}")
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
    return (f"Evaluator. auto: {others} where it can bake the settings (a GL driver, float32), else numpy; "
            f"numpy: the reference. Installed here: {', '.join(installed())}.")
