"""matc: a compiler for Verse material fragment graphs.

The library API (matc.api) is reachable from here, loaded on first use so
that ``import matc`` stays cheap: ``matc.compile``, ``matc.lint``,
``matc.fmt``, ``matc.import_``, ``matc.bake_texture``, ``matc.render_preview``,
``matc.bench``, ``matc.Source``, ``matc.ContextOptions``, ``matc.exit_status``.
(``matc.format``, ``matc.bake`` and ``matc.preview`` are the modules of the
same names, hence fmt, bake_texture and render_preview.)"""
__version__ = "0.1.0"

_API = ("compile", "lint", "fmt", "import_", "bake_texture", "render_preview", "bench", "Source",
        "ContextOptions", "exit_status")


def __getattr__(name):
    if name in _API:
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'matc' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
