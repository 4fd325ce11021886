"""A run's evaluation: the summary metrics plus the stability test of Section 5.

:func:`evaluate` is what every run folder's ``summary.json`` holds; the V(t) and ||z(t)|| series
it returns go into the recording. The metrics and V (Eq. 21, a function of X, Y and the gains
alone) hold for any law; the test of Section 5 needs Q(t, 0, 0), which the built-in laws'
closed loops give (Eqs. 10, 17), so a law of your own gets the metrics and V, and a
``stability`` section that says the test was not applied.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.error_system import reconstruct, state
from twoarm_mj.analysis.lyapunov import Stability, assess, lyapunov
from twoarm_mj.analysis.metrics import Summary, summarize
from twoarm_mj.laws import builtin_laws
from twoarm_mj.loop.result import RunResult
from twoarm_mj.model.disturbance import kind_of

__all__ = ["Evaluation", "evaluate"]


@dataclass(frozen=True)
class Evaluation:
    """summary (with its ``stability`` section), the stability report (None when not applied),
    V(t) and ||z(t)|| (N,)."""

    summary: Summary
    stability: Stability | None
    V: np.ndarray
    z_norm: np.ndarray


def evaluate(result: RunResult) -> Evaluation:
    """Summary metrics, then Eq. 18 reconstructed and the Lyapunov test applied to it."""
    summary = summarize(result)
    cfg = result.config
    if not builtin_laws(cfg):
        V, z = lyapunov(*state(result))
        note = {"applies": False, "reason": (
            f"the test of Section 5 needs Q(t,0,0) of the built-in laws' closed loops (Eqs. 10, 17); "
            f"not applied to leader.law {cfg.leader.law}, follower.law {cfg.follower.law}")}
        return Evaluation(dataclasses.replace(summary, stability=note), None, V, z)
    es = reconstruct(result)
    stability = assess(es, kind_of(cfg.disturbance), summary.verdict, cfg.sim.period)
    V, z = lyapunov(es.X, es.Y, es.C, es.G)
    return Evaluation(dataclasses.replace(summary, stability=stability.to_dict()), stability, V, z)
