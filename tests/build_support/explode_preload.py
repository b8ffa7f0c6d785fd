"""A Dask worker preload for tests/test_build_dask.py: on this worker, a band
of a material named ``explode`` raises, as a worker bug would."""
import matc.build.distributed as distributed

_real = distributed.bake_band


def _exploding(job, engine, key, rows):
    if job.material.name == "explode":
        raise RuntimeError("this worker cannot bake 'explode'")
    return _real(job, engine, key, rows)


def dask_setup(worker):
    distributed.bake_band = _exploding
