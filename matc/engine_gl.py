"""``matc bake --engine gl``: bake.get_engine imports this module by name; the
engine itself is matc.gl_engine.gl_bake_engine."""
from .bake import ENGINES
from .gl_engine import gl_bake_engine

ENGINES["gl"] = gl_bake_engine
