"""The Dask engine for sweeps: each chunk of points is one Batch on one worker.

``--engine dask --address tcp://HOST:PORT`` uses a running cluster (start one with
``dask scheduler`` and ``dask worker tcp://HOST:8786 --nthreads 1`` on each machine, each with
twoarm-mj installed); without an address a LocalCluster of two single-threaded worker
processes is started and stopped around the sweep. The chunks and the code that runs them are
the local engine's, so the results are the same.
"""

from __future__ import annotations

import os

from twoarm_mj.errors import UserFacingError
from twoarm_mj.sweep.engines import run_chunk

__all__ = ["dask_engine"]


def dask_engine(address: str | None = None, *, workers: int = 2, nthread: int = 1):
    """An engine for :meth:`twoarm_mj.sweep.Sweep.run` that maps chunks over a Dask cluster."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise UserFacingError("--engine dask needs dask[distributed]: pip install 'twoarm-mj[distributed]'") from None

    def engine(payload: list[list[dict]], trace_every: int = 0):
        cluster = None
        if address is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None, processes=True)
        try:
            client = Client(address if address is not None else cluster)
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            raise UserFacingError(f"--address {address}: cannot reach a Dask scheduler ({exc})") from None
        try:
            futures = {client.submit(run_chunk, chunk, nthread, trace_every, os.getcwd(), pure=False): slot
                       for slot, chunk in enumerate(payload)}
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    return engine
