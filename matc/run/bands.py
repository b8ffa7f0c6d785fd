"""What ``matc build`` uses of the engines, through the run layer: its
distributed bake cuts a map into bands of rows, bakes them on workers and
writes the file here (matc.build.distributed).  A named surface, so that the
build imports the run layer and nothing below it (pyproject's
"through-the-run-layer" contract); the names are the engines' own, and the run layer's writer of a single
bake, a texture set of one map."""
from matc.engines.bands import BakeSettings, band_rows, resolve_engine, start_engine, to_channels
from matc.run.set_baker import bake_to_file

__all__ = ["BakeSettings", "bake_to_file", "band_rows", "resolve_engine", "start_engine", "to_channels"]
