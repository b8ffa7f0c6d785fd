"""matc: a compiler for Verse material fragment graphs.

The library API (matc.api) is reachable from here, loaded on first use so
that ``import matc`` stays cheap: ``matc.compile``, ``matc.lint``,
``matc.fmt``, ``matc.import_``, ``matc.bake_texture``, ``matc.bake_set``, ``matc.render_preview``,
``matc.render_sheet``, ``matc.bench``, ``matc.exit_status``, and every type matc.api exports
(``matc.Source``, ``matc.ContextOptions``, ``matc.BakeSettings``, ``matc.MapOptions``, ...).
(fmt, bake_texture and render_preview are verbs, as the commands are.)"""
from matc.version import __version__  # noqa: F401  (re-exported: matc.__version__)

_API = ("compile", "lint", "fmt", "import_", "bake_texture", "bake_set", "render_preview", "render_sheet", "bench",
        "Source", "ContextOptions", "exit_status", "BakeSettings", "MapOptions", "PreviewSettings")


def __getattr__(name):
    # the functions above and every type matc.api exports (capitalised, so that
    # ``from matc import cli`` looks for a submodule without loading the API)
    if name in _API or name[:1].isupper():
        from matc import api
        if name in api.__all__:
            return getattr(api, name)
    raise AttributeError(f"module 'matc' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
