"""The run layer: from a source to a result (a baked texture, a texture set, a
preview, a benchmark).  Commands, the language server and ``matc build`` call
it and nothing below it; it calls the compiler, the engines and matc.imageio."""

# What the commands' options show before anything runs (cheap: no numpy, no
# OpenImageIO), so that a command imports the run layer and nothing below it.
from matc.imageio.tonemap import DEFAULT_CONFIG, DEFAULT_DISPLAY, DEFAULT_VIEW  # noqa: E402,F401


def engine_help() -> str:
    """--engine's help: what auto means and which engines are installed here."""
    from matc.engines.registry import help_text
    return help_text()
