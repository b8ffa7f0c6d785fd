"""What ``matc build`` uses of the engines, through the run layer: its
distributed bake cuts a map into bands of rows, bakes them on workers and
writes the file here (matc.build.distributed).  A named surface, so that the
build imports the run layer and nothing below it (pyproject's
"through-the-run-layer" contract); the names are the engines' own."""
from matc.engines.bands import BakeSettings, bake_to_file, band_rows, resolve_engine, start_engine, to_channels

__all__ = ["BakeSettings", "bake_to_file", "band_rows", "resolve_engine", "start_engine", "to_channels"]
