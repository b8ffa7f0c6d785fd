"""``matc build``: bake a whole library from a manifest, remaking only what changed.

The stages, each a module:

- ``manifest``: the ``[build]`` table of ``matc.toml`` -> targets (a source,
  a material, a size, bake options, and what ``matc bake`` makes of them: a
  single label to one file, or a texture set, a file per map, and its glTF
  and MaterialX packages);
- ``record``: the build record beside the outputs (what made each target, the
  content hashes of everything it read) and the staleness test;
- ``run``: the one place a target becomes a call of the run layer
  (``run_bake``), the same call as ``matc bake``'s, so a built file is byte
  for byte what ``matc bake`` writes;
- ``local``: remake stale targets on this machine's cores;
- ``distributed``: the same on a Dask cluster, large single bakes split into
  row bands, texture sets baked whole by a worker.
"""

#: How long a distributed build waits while the cluster has no worker before
#: it gives up with E901 (matc build --worker-wait).
WORKER_WAIT_S = 60.0
