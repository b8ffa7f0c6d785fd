"""matc: a compiler for Verse material fragment graphs.

The library API (matc.api) is reachable from here, loaded on first use so
that ``import matc`` stays cheap: ``matc.compile``, ``matc.lint``,
``matc.fmt``, ``matc.import_``, ``matc.bake_texture``, ``matc.bake_set``, ``matc.render_preview``,
``matc.render_sheet``, ``matc.bench``, ``matc.Source``, ``matc.ContextOptions``, ``matc.BakeSettings``,
``matc.MapOptions``, ``matc.exit_status``.
(fmt, bake_texture and render_preview are verbs, as the commands are.)"""
from matc.version import __version__  # noqa: F401  (re-exported: matc.__version__)

_API = ("compile", "lint", "fmt", "import_", "bake_texture", "bake_set", "render_preview", "render_sheet", "bench",
        "Source",
        "ContextOptions", "exit_status")
#: Loaded only when asked for: the bake settings bring numpy.
_RUNTIME = {"BakeSettings": "matc.engines.bands", "MapOptions": "matc.run.maps"}


def __getattr__(name):
    if name in _API:
        from matc import api
        return getattr(api, name)
    if name in _RUNTIME:
        import importlib
        return getattr(importlib.import_module(_RUNTIME[name]), name)
    raise AttributeError(f"module 'matc' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API, *_RUNTIME])
