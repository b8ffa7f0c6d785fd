"""``matc build``: bake a whole library from a manifest, remaking only what changed.

The stages, each a module:

- ``manifest``: the ``[build]`` table of ``matc.toml`` -> targets (one output
  file each: a source, a material, a map, a size, a format, bake options);
- ``record``: the build record beside the outputs (what made each output, the
  content hashes of everything it read) and the staleness test;
- ``local``: remake stale targets on this machine's cores;
- ``distributed``: the same on a Dask cluster, large bakes split into row bands.

A target runs through matc.run.runs.bake_texture, the same code path as
``matc bake``, so a built file is byte for byte what ``matc bake`` writes.
"""

#: How long a distributed build waits while the cluster has no worker before
#: it gives up with E901 (matc build --worker-wait).
WORKER_WAIT_S = 60.0
