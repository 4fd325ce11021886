"""Running a chunk of sweep points, and the local engine that runs the chunks on this machine.

:func:`run_chunk` is module-level and free of state, so a Dask worker runs it as well as this
process. In a chunk, the points the compiled loop can run (built-in laws, ``sim.backend``
native or auto, a C compiler) run as one batch on MuJoCo's thread pool
(:func:`twoarm_mj.loop.native.run_batch`), each equal to its single run bit for bit; every
other point runs through the reference loop, as its single run does. The local engine runs
compiled chunks one after another in this process (the batch uses every core) and the others
in a pool of worker processes, one per core, the way MuJoCo's own ``rollout_test.py`` builds
its reference batch as a loop over one rollout.

A row: the summary's metrics and verdict, the gains-only constants of the stability test
(``Lambda_2`` and friends), ``lambda_2`` along the run (for points whose controllers know the
plant and read its force as it is: the compiled batch streams it, the reference path takes it
from :func:`twoarm_mj.analysis.evaluate.evaluate`) and ``condition_holds``.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import time

import numpy as np

from twoarm_mj.analysis.error_system import desired_motion_q
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.lyapunov import NOISE_FLOOR, gain_constants
from twoarm_mj.analysis.metrics import POSITION_BAND, Summary, force_band, summarize_streamed
from twoarm_mj.loop import backend_for, simulate
from twoarm_mj.loop.native import run_batch
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.model.config import Config
from twoarm_mj.model.disturbance import disturbance_series

__all__ = ["run_chunk", "LocalEngine", "exact"]

_Q0_BUDGET = 256 * 2**20  # bytes of Q(t,0,0) series kept for streaming lambda_2 in one chunk


def exact(cfg: Config) -> bool:
    """Whether the controllers know the plant and read its force as it is (lambda_2 along the
    run then measures the physics' coupling)."""
    return cfg.controller_model is None and cfg.sensing == type(cfg.sensing)() and \
        cfg.actuation == type(cfg.actuation)()


def _row(cfg: Config, summary: Summary, lam2: float | None) -> dict:
    row = summary.to_dict()
    for key in ("stability", "model_mismatch"):
        row.pop(key, None)
    k = gain_constants([*cfg.leader.kd, *cfg.follower.kd], [*cfg.leader.kp, *cfg.follower.kp])
    row.update(lambda_c=k.lambda_c, lambda_mc=k.lambda_mc, lambda_g=k.lambda_g, lambda_3=k.lambda_3,
               Lambda_2=k.Lambda_2)
    row["lambda_2"] = None if lam2 is None or np.isnan(lam2) else float(lam2)
    row["condition_holds"] = None if row["lambda_2"] is None else bool(row["lambda_2"] < k.Lambda_2)
    return row


def _kept(point: int, steps: np.ndarray, times: np.ndarray, F: np.ndarray, E: np.ndarray,
          track: np.ndarray) -> dict[str, np.ndarray]:
    out = {"point": np.full(len(steps), point), "step": steps, "time": times}
    out.update({f"force_{a}": F[:, i] for i, a in enumerate(("x", "y", "phi"))})
    out.update({f"error_q{i + 1}": E[:, i] for i in range(3)})
    out["tracking_error"] = track
    return out


def _streamed_q0(points: list[LoopParams]) -> list[np.ndarray | None]:
    """Q(t,0,0) of every exact point, once per distinct scene, task, law, disturbance and timing."""
    cache: dict[str, np.ndarray] = {}
    out: list[np.ndarray | None] = []
    for p in points:
        c = p.cfg
        if not exact(c):
            out.append(None)
            continue
        key = json.dumps([c.scene.model_dump(mode="json"), c.task.model_dump(mode="json"), c.follower.law,
                          c.disturbance.model_dump(mode="json"), p.period, p.steps], sort_keys=True)
        if key not in cache:
            if (len(cache) + 1) * p.steps * 6 * 8 > _Q0_BUDGET:
                out.append(None)  # too many distinct desired motions to keep: lambda_2 is not streamed
                continue
            times = np.round(np.arange(p.steps) * p.period, 12)
            cache[key] = np.ascontiguousarray(desired_motion_q(
                c, p.model, p.index, times, disturbance_series(c.disturbance, "leader", times),
                disturbance_series(c.disturbance, "follower", times), grid_step=0.005))
        out.append(cache[key])
    return out


def _run_native(configs: list[Config], nthread: int, trace_every: int) -> tuple[list[dict], list[dict]]:
    points = [LoopParams(c) for c in configs]
    t0 = time.perf_counter()
    results = run_batch(points, nthread=nthread, trace_every=trace_every, noise_floor=NOISE_FLOOR,
                        bands=[(force_band(c), POSITION_BAND) for c in configs], q0=_streamed_q0(points))
    wall = (time.perf_counter() - t0) / len(points)
    rows, traces = [], []
    for i, (cfg, res) in enumerate(zip(configs, results)):
        rows.append(_row(cfg, summarize_streamed(cfg, res, wall), res.res.lambda_2))
        if res.kept is not None:
            k = res.kept[~np.isnan(res.kept[:, 0])]
            steps = k[:, 0].astype(np.int64)
            traces.append(_kept(i, steps, np.round(steps * cfg.sim.period, 12), k[:, 1:4], k[:, 4:7], k[:, 7]))
    return rows, traces


def run_chunk(config_dicts: list[dict], nthread: int = 0, trace_every: int = 0,
              search_path: str | None = None) -> tuple[list[dict], dict | None]:
    """Run one chunk of points (configs as plain dicts).

    Args:
        nthread: threads of the compiled batch (0: all CPUs).
        trace_every: keep every n-th step of each point's force and errors (0: none).
        search_path: a folder to import laws of your own from (the client's working folder).

    Returns:
        (one result row per point, in order; the decimated traces as columns, or None). The
        traces' ``point`` is the index within the chunk.
    """
    if search_path and search_path not in sys.path:
        sys.path.insert(0, search_path)
    configs = [Config.model_validate(d) for d in config_dicts]
    compiled = [i for i, c in enumerate(configs) if backend_for(c) == "native"]
    rows: list[dict | None] = [None] * len(configs)
    traces: list[dict] = []
    if compiled:
        batch_rows, batch_traces = _run_native([configs[i] for i in compiled], nthread, trace_every)
        for i, row in zip(compiled, batch_rows):
            rows[i] = row
        for t in batch_traces:
            t["point"] = np.asarray(compiled)[t["point"]]
            traces.append(t)
    for i in sorted(set(range(len(configs))) - set(compiled)):
        result = simulate(configs[i])
        ev = evaluate(result)
        stab = ev.stability
        rows[i] = _row(configs[i], ev.summary, stab.lambda_2 if stab is not None and exact(configs[i]) else None)
        if trace_every:
            tr = result.trace
            keep = np.arange(0, len(tr), trace_every)
            track = np.linalg.norm(tr["leader_pose"][keep, :2] - tr["leader_pose_des"][keep, :2], axis=1)
            traces.append(_kept(i, keep, tr["time"][keep], tr["force"][keep], tr["error"][keep], track))
    trace = {k: np.concatenate([t[k] for t in traces]) for k in traces[0]} if traces else None
    return rows, trace  # type: ignore[return-value]


def _compiled(chunk: list[dict]) -> bool:
    return all(backend_for(Config.model_validate(d)) == "native" for d in chunk)


def _ignore_sigint() -> None:  # workers: Ctrl-C is the client's to handle
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_task(args):
    slot, chunk, trace_every, search_path = args
    return slot, run_chunk(chunk, 1, trace_every, search_path)


class LocalEngine:
    """Chunks on this machine: compiled ones here on MuJoCo's thread pool, the others in a pool
    of ``workers`` processes (default: one per CPU). A context manager, like the Dask engine."""

    def __init__(self, nthread: int = 0, workers: int | None = None):
        self.nthread, self.workers = nthread, workers

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc) -> None:
        pass

    def __call__(self, payload: list[list[dict]], trace_every: int = 0):
        """(slot, result) of each chunk as it finishes."""
        reference = [(slot, chunk, trace_every, os.getcwd()) for slot, chunk in enumerate(payload)
                     if not _compiled(chunk)]
        pool = None
        try:
            if reference:
                ctx = multiprocessing.get_context("forkserver" if sys.platform == "linux" else "spawn")
                pool = ctx.Pool(min(self.workers or os.cpu_count() or 1, len(reference)), initializer=_ignore_sigint)
                pending = pool.imap_unordered(_pool_task, reference)
            done = {slot for slot, *_ in reference}
            for slot, chunk in enumerate(payload):
                if slot not in done:
                    yield slot, run_chunk(chunk, self.nthread, trace_every)
            if pool is not None:
                yield from pending
        finally:
            if pool is not None:
                pool.terminate()
                pool.join()
