"""Optional engines, one module each, named after the engine (``--engine gl``:
``gl.py``).  Each is cheap to import and defines ``installed()`` and
``register(engines)`` (matc.engines.registry finds them by listing this folder)."""
