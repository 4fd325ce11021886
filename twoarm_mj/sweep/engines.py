"""Running a chunk of sweep points, and the local engine that runs the chunks on this machine.

:func:`run_chunk` is module-level and free of state, so a Dask worker runs it as well as this
process. In a chunk, the points the compiled loop can run (built-in laws, ``sim.backend``
native or auto, a C compiler) run as one batch on MuJoCo's thread pool
(:func:`twoarm_mj.loop.native.run_batch`), each equal to its single run bit for bit; every
other point runs through the reference loop, as its single run does. The local engine runs
compiled chunks one after another in this process (the batch uses every core) and the others
in a pool of worker processes, one per core, the way MuJoCo's own ``rollout_test.py`` builds
its reference batch as a loop over one rollout; it takes the certificates of a compiled
chunk's points in that pool too.

A row: the summary's metrics and verdict, the gains-only constants of the paper's test, and
each certificate's verdict and whether the physics kept it (:func:`row_of`; the stability
report of :mod:`twoarm_mj.analysis.stability`, flattened). ``certificates: false`` in a sweep
file leaves the certificates out (they cost about 0.3 s a point).
"""

from __future__ import annotations

import collections
import dataclasses
import multiprocessing
import os
import signal
import sys
import time
from typing import Iterable

import numpy as np

from twoarm_mj.analysis.certificates import Certificates, certify
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.lyapunov import gain_extremes
from twoarm_mj.analysis.metrics import POSITION_BAND, Summary, force_band, summarize_streamed
from twoarm_mj.analysis.stability import forms, report
from twoarm_mj.loop import backend_for, simulate
from twoarm_mj.loop.native import run_batch
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.model.config import Config

__all__ = ["run_chunk", "LocalEngine", "row_of", "ROW_FIELDS", "RESULT_UNITS"]

# (row column, section of the stability report, its key)
ROW_FIELDS = (
    ("paper_lambda2", "paper", "lambda_2"), ("paper_lambda2_kind", "paper", "kind"),
    ("paper_threshold", "paper", "threshold"), ("paper_holds", "paper", "holds"),
    ("paper_time_unit", "paper", "time_unit"), ("paper_force_unit", "paper", "force_unit"),
    ("paper_best_lambda2", "paper", "best_lambda_2"), ("paper_best_threshold", "paper", "best_threshold"),
    ("paper_best_holds", "paper", "best_holds"), ("paper_no_units_bound", "paper", "no_units_bound"),
    ("paper_agrees", "paper", "agrees"), ("sdp_certified", "sdp", "certified"),
    ("sdp_decay_rate", "sdp", "decay_rate"), ("sdp_level", "sdp", "level"),
    ("sdp_initial_level", "sdp", "initial_level"), ("sdp_holds_initial", "sdp", "holds_initial"),
    ("sdp_max_level", "sdp", "max_level"), ("sdp_agrees", "sdp", "agrees"),
)


RESULT_UNITS = {  # the unit of each results.parquet column (``1``: a pure number; none for text and flags)
    "diverged_at": "s", "steps": "1", "simulated_time": "s", "force_band": "N", "position_band": "m",
    "max_force_norm": "N", "final_force_norm": "N", "settling_time_force": "s", "settling_time_position": "s",
    "max_tracking_error": "m", "final_tracking_error": "m", "max_joint_error": "rad", "wall_time": "s",
    "saturated_steps": "1", "lambda_c": "1/s", "lambda_mc": "1/s", "lambda_g": "1/s^2",
    "lambda_3": "mixed: max(2, lambda_mc) (docs/stability.md)", "paper_lambda2": "mixed (docs/stability.md)",
    "paper_threshold": "mixed (docs/stability.md)", "paper_time_unit": "s", "paper_force_unit": "N",
    "paper_best_lambda2": "mixed, in the best units (docs/stability.md)",
    "paper_best_threshold": "mixed, in the best units (docs/stability.md)", "paper_no_units_bound": "1",
    "sdp_decay_rate": "1/s", "sdp_level": "V (docs/stability.md)", "sdp_initial_level": "V (docs/stability.md)",
    "sdp_max_level": "V (docs/stability.md)",
}


def row_of(cfg: Config, summary: Summary, stability: dict | None) -> dict:
    """A sweep row: the summary without its nested parts, the gains-only constants, and the
    certificates' verdicts (None where not computed)."""
    row = {f.name: getattr(summary, f.name) for f in dataclasses.fields(summary)
           if f.name not in ("stability", "model_mismatch")}
    lc, lmc, lg, l3 = gain_extremes([*cfg.leader.kd, *cfg.follower.kd], [*cfg.leader.kp, *cfg.follower.kp])
    row.update(lambda_c=lc, lambda_mc=lmc, lambda_g=lg, lambda_3=l3)
    for column, section, key in ROW_FIELDS:
        value = ((stability or {}).get(section) or {}).get(key)
        row[column] = None if isinstance(value, float) and not np.isfinite(value) else value
    return row


def _kept(point: int, steps: np.ndarray, times: np.ndarray, F: np.ndarray, E: np.ndarray,
          track: np.ndarray) -> dict[str, np.ndarray]:
    out = {"point": np.full(len(steps), point), "step": steps, "time": times}
    out.update({f"force_{a}": F[:, i] for i, a in enumerate(("x", "y", "phi"))})
    out.update({f"error_q{i + 1}": E[:, i] for i in range(3)})
    out["tracking_error"] = track
    return out


def _run_native(configs: list[Config], nthread: int, trace_every: int,
                certs: list[Certificates | None]) -> tuple[list[dict], list[dict]]:
    points = [LoopParams(c, share_model=True) for c in configs]
    t0 = time.perf_counter()
    results = run_batch(points, nthread=nthread, trace_every=trace_every,
                        bands=[(force_band(c), POSITION_BAND) for c in configs],
                        forms=[None if c is None else forms(c, p.steps) for c, p in zip(certs, points)])
    wall = (time.perf_counter() - t0) / len(points)
    rows, traces = [], []
    for i, (cfg, res, cert) in enumerate(zip(configs, results, certs)):
        summary = summarize_streamed(cfg, res, wall)
        stability = None if cert is None else report(cfg, cert, summary.verdict, res.res.max_level, res.res.tail_max)
        rows.append(row_of(cfg, summary, stability))
        if res.kept is not None:
            k = res.kept[~np.isnan(res.kept[:, 0])]
            steps = k[:, 0].astype(np.int64)
            traces.append(_kept(i, steps, np.round(steps * cfg.sim.period, 12), k[:, 1:4], k[:, 4:7], k[:, 7]))
    return rows, traces


def run_chunk(config_dicts: list[Config | dict], nthread: int = 0, trace_every: int = 0, search_path: str | None = None,
              certificates: bool = True, certs: list | None = None) -> tuple[list[dict], dict | None]:
    """Run one chunk of points (Configs, or configs as plain dicts).

    Args:
        nthread: threads of the compiled batch (0: all CPUs).
        trace_every: keep every n-th step of each point's force and errors (0: none).
        search_path: a folder to import laws of your own from (the client's working folder).
        certificates: compute each point's certificates.  certs: them, computed already.

    Returns:
        (one result row per point, in order; the decimated traces as columns, or None). The
        traces' ``point`` is the index within the chunk.
    """
    if search_path and search_path not in sys.path:
        sys.path.insert(0, search_path)
    configs = [d if isinstance(d, Config) else Config.model_validate(d) for d in config_dicts]
    compiled = [i for i, c in enumerate(configs) if backend_for(c) == "native"]
    rows: list[dict | None] = [None] * len(configs)
    traces: list[dict] = []
    if compiled:
        chosen = [configs[i] for i in compiled]
        cert_list = [certs[i] for i in compiled] if certs is not None else \
            [certify(c) if certificates else None for c in chosen]
        batch_rows, batch_traces = _run_native(chosen, nthread, trace_every, cert_list)
        for i, row in zip(compiled, batch_rows):
            rows[i] = row
        for t in batch_traces:
            t["point"] = np.asarray(compiled)[t["point"]]
            traces.append(t)
    for i in sorted(set(range(len(configs))) - set(compiled)):
        result = simulate(configs[i])
        ev = evaluate(result, certificates=certificates)
        rows[i] = row_of(configs[i], ev.summary, ev.stability if certificates else None)
        if trace_every:
            tr = result.trace
            keep = np.arange(0, len(tr), trace_every)
            track = np.linalg.norm(tr["leader_pose"][keep, :2] - tr["leader_pose_des"][keep, :2], axis=1)
            traces.append(_kept(i, keep, tr["time"][keep], tr["force"][keep], tr["error"][keep], track))
    trace = {k: np.concatenate([t[k] for t in traces]) for k in traces[0]} if traces else None
    return rows, trace  # type: ignore[return-value]


def _compiled(chunk: list[Config]) -> bool:
    return all(backend_for(c) == "native" for c in chunk)


def _ignore_sigint() -> None:  # workers: Ctrl-C is the client's to handle
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool_task(args):
    slot, chunk, trace_every, search_path, certificates = args
    return slot, run_chunk(chunk, 1, trace_every, search_path, certificates)


def _certify_task(args):
    config, search_path = args
    if search_path and search_path not in sys.path:
        sys.path.insert(0, search_path)
    return certify(config)


class LocalEngine:
    """Chunks on this machine: compiled ones here on MuJoCo's thread pool, the others in a pool
    of ``workers`` processes (default: one per CPU). A context manager, like the Dask engine."""

    def __init__(self, nthread: int = 0, workers: int | None = None):
        self.nthread, self.workers = nthread, workers

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc) -> None:
        pass

    def __call__(self, payload: Iterable[list[Config]], trace_every: int = 0, certificates: bool = True):
        """(slot, result) of each chunk as it finishes; ``payload`` is taken a chunk at a time, and
        at most two chunks per worker process are waiting or running at once."""
        cwd = os.getcwd()
        pool, waiting = None, collections.deque()
        window = 2 * (self.workers or os.cpu_count() or 1)
        try:
            for slot, chunk in enumerate(payload):
                compiled = _compiled(chunk)
                if pool is None and (certificates or not compiled):
                    ctx = multiprocessing.get_context("forkserver" if sys.platform == "linux" else "spawn")
                    pool = ctx.Pool(self.workers or os.cpu_count() or 1, initializer=_ignore_sigint)
                if compiled:  # the batch here; the certificates in the pool, before it
                    certs = pool.map(_certify_task, [(c, cwd) for c in chunk]) if certificates else None
                    yield slot, run_chunk(chunk, self.nthread, trace_every, certificates=certificates, certs=certs)
                else:
                    waiting.append(pool.apply_async(_pool_task, ((slot, chunk, trace_every, cwd, certificates),)))
                while waiting and (len(waiting) >= window or waiting[0].ready()):
                    yield waiting.popleft().get()
            while waiting:
                yield waiting.popleft().get()
        finally:
            if pool is not None:
                pool.terminate()
                pool.join()
