"""The Dask engine for sweeps: each chunk of points is one task on one worker.

``--engine dask --address tcp://HOST:PORT`` uses a running cluster (start one with
``dask scheduler`` and ``dask worker tcp://HOST:8786 --nthreads 1`` on each machine, each with
twoarm-mj installed); without an address a LocalCluster of two single-threaded worker
processes is started and stopped around the sweep. The chunks and the code that runs them are
the local engine's, so the results are the same.

The engine connects when it is entered, before the sweep's folder is made, so an unreachable
scheduler leaves nothing behind. While chunks run it watches the cluster: when no worker has
been left for ``worker_timeout`` seconds (or a chunk's workers keep dying), it stops with the
workers it lost named; the chunks finished until then are on disk and ``--resume`` continues.
"""

from __future__ import annotations

import itertools
import os
import time

from twoarm_mj.errors import UserFacingError
from twoarm_mj.sweep.engines import run_chunk

__all__ = ["DaskEngine"]


class DaskEngine:
    """Maps chunks over a Dask cluster (a context manager; see the module docstring)."""

    def __init__(self, address: str | None = None, *, workers: int = 2, nthread: int = 1,
                 worker_timeout: float = 60.0, poll: float = 1.0):
        self.address, self.workers, self.nthread = address, workers, nthread
        self.worker_timeout, self.poll = worker_timeout, poll
        self.client = self.cluster = None

    def __enter__(self) -> "DaskEngine":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise UserFacingError("--engine dask needs dask[distributed]: pip install 'twoarm-mj[distributed]'") from None
        if self.address is None:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, dashboard_address=None,
                                        processes=True)
        try:
            self.client = Client(self.address if self.address is not None else self.cluster,
                                 timeout=min(10.0, self.worker_timeout))
        except (OSError, TimeoutError) as exc:
            self.__exit__()
            raise UserFacingError(f"--address {self.address}: cannot reach a Dask scheduler ({exc})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def _workers(self) -> set[str]:
        return set(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def __call__(self, payload, trace_every: int = 0, certificates: bool = True):
        """(slot, result) of each chunk of ``payload`` (an iterable of config lists, taken as the
        cluster has room) as it finishes."""
        from dask.distributed import wait

        chunks = enumerate(payload)
        futures: dict = {}
        self._seen, self._alone_since = self._workers(), None

        def submit() -> None:  # keep the cluster busy, but hold only a few chunks in the client
            window = max(4, 2 * max(1, len(self._seen)))
            for slot, chunk in itertools.islice(chunks, max(0, window - len(futures))):
                futures[self.client.submit(run_chunk, chunk, self.nthread, trace_every, os.getcwd(), certificates,
                                           pure=False)] = slot

        total, finished = len(payload), 0
        submit()
        try:
            while futures:
                try:
                    done, _ = wait(list(futures), timeout=self.poll, return_when="FIRST_COMPLETED")
                except TimeoutError:  # nothing finished in this poll
                    done = set()
                for future in done:
                    result = self._result(future, futures[future], total - finished)
                    yield futures.pop(future), result
                    finished += 1
                self._check_workers(total - finished)
                submit()
        finally:
            for future in futures:
                future.cancel()

    def _result(self, future, slot: int, left: int):
        """A finished chunk's result. It lives on the worker that ran it: if that worker dies
        before the result is fetched, the scheduler reruns the chunk, which needs a worker, so the
        wait is in polls, each followed by the check for workers."""
        while True:
            try:
                return future.result(timeout=self.poll)
            except TimeoutError:
                self._check_workers(left)
            except Exception as exc:  # noqa: BLE001 - Dask's KilledWorker and the like
                if type(exc).__name__ != "KilledWorker":
                    raise
                raise UserFacingError(f"--engine dask: the workers running chunk {slot} kept dying "
                                      f"({exc}); the finished chunks are kept, `--resume` continues") from None

    def _check_workers(self, left: int) -> None:
        """Raise when no worker has been left for ``worker_timeout`` seconds."""
        now = self._workers()
        self._seen |= now
        if now:
            self._alone_since = None
        elif self._alone_since is None:
            self._alone_since = time.monotonic()
        elif time.monotonic() - self._alone_since > self.worker_timeout:
            raise UserFacingError(
                f"--engine dask: no worker left for {self.worker_timeout:g} s (lost: {', '.join(sorted(self._seen))}); "
                f"{left} chunks did not run; the finished chunks are kept, `--resume` continues")
