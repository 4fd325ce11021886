"""A run's evaluation: the summary metrics plus the stability test of Section 5.

:func:`evaluate` is what every run folder's ``summary.json`` holds, computed chunk by chunk of
the trace so that its memory does not grow with the run. The V(t) and ||z(t)|| series it
returns go into the recording, every row of a run of up to MAX_SAMPLES rows and evenly
decimated beyond (:func:`sample_rows`). The metrics and V (Eq. 21, a function of X, Y and the
gains alone) hold for any law; the test of Section 5 needs Q(t, 0, 0), which the built-in
laws' closed loops give (Eqs. 10, 17), so a law of your own gets the metrics and V, and a
``stability`` section that says the test was not applied.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.error_system import reconstruct_chunks, state
from twoarm_mj.analysis.lyapunov import Along, Stability, conclude, gain_constants, lyapunov
from twoarm_mj.analysis.metrics import Summary, summarize
from twoarm_mj.laws import builtin_laws
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import Trace
from twoarm_mj.model.disturbance import kind_of

__all__ = ["Evaluation", "evaluate", "sample_rows", "MAX_SAMPLES"]

MAX_SAMPLES = 100_000  # rows of a series the recording keeps; longer runs are decimated evenly


def sample_rows(n: int) -> np.ndarray:
    """The rows a series of a run of ``n`` rows is recorded at: all up to MAX_SAMPLES, else
    every ceil(n / MAX_SAMPLES)-th and the last."""
    stride = max(1, -(-n // MAX_SAMPLES))
    rows = np.arange(0, n, stride)
    return rows if n == 0 or rows[-1] == n - 1 else np.append(rows, n - 1)


@dataclass(frozen=True)
class Evaluation:
    """summary (with its ``stability`` section), the stability report (None when not applied),
    V(t) and ||z(t)|| at the trace rows ``rows`` (see :func:`sample_rows`)."""

    summary: Summary
    stability: Stability | None
    V: np.ndarray
    z_norm: np.ndarray
    rows: np.ndarray


def evaluate(result: RunResult) -> Evaluation:
    """Summary metrics, then Eq. 18 reconstructed and the Lyapunov test applied to it."""
    summary = summarize(result)
    cfg, tr = result.config, result.trace
    n, keep = len(tr), sample_rows(len(tr))
    V_kept, z_kept = [], []

    def sample(k0: int, V: np.ndarray, z: np.ndarray) -> None:
        local = keep[(keep >= k0) & (keep < k0 + len(z))] - k0
        V_kept.append(V[local])
        z_kept.append(z[local])

    if not builtin_laws(cfg):
        for k0, rows in tr.chunks():
            sample(k0, *lyapunov(*state(Trace(rows), cfg)))
        note = {"applies": False, "reason": (
            f"the test of Section 5 needs Q(t,0,0) of the built-in laws' closed loops (Eqs. 10, 17); "
            f"not applied to leader.law {cfg.leader.law}, follower.law {cfg.follower.law}")}
        return Evaluation(dataclasses.replace(summary, stability=note), None, *_cat(V_kept, z_kept), keep)
    peak = 0.0  # the largest ||X|| + ||Y||, for lambda_2's noise floor: a cheap first pass
    for _, rows in tr.chunks():
        X, Y, _, _ = state(Trace(rows), cfg)
        peak = max(peak, float((np.linalg.norm(X, axis=1) + np.linalg.norm(Y, axis=1)).max(initial=0.0)))
    along, k0 = Along(peak), 0
    for es in reconstruct_chunks(result):
        sample(k0, *along.add(es, k0, n, cfg.sim.period))
        k0 += len(es.time)
    C, G = np.concatenate([cfg.leader.kd, cfg.follower.kd]), np.concatenate([cfg.leader.kp, cfg.follower.kp])
    stability = conclude(gain_constants(C, G), along, kind_of(cfg.disturbance), summary.verdict)
    return Evaluation(dataclasses.replace(summary, stability=stability.to_dict()), stability,
                      *_cat(V_kept, z_kept), keep)


def _cat(V: list, z: list) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate(V), np.concatenate(z)) if V else (np.zeros(0), np.zeros(0))
