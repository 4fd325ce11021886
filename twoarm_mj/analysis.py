"""A run's evaluation: the summary metrics plus the stability test of Section 5.

:func:`evaluate` is what every run folder's ``summary.json`` holds; the V(t) and ||z(t)||
series it returns go into the recording.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twoarm_mj.disturbance import kind_of
from twoarm_mj.error_system import reconstruct
from twoarm_mj.lyapunov import Stability, assess, lyapunov
from twoarm_mj.metrics import Summary, summarize
from twoarm_mj.runner import RunResult

__all__ = ["Evaluation", "evaluate"]


@dataclass(frozen=True)
class Evaluation:
    """summary (with its ``stability`` section), the stability report, V(t) and ||z(t)|| (N,)."""

    summary: Summary
    stability: Stability
    V: np.ndarray
    z_norm: np.ndarray


def evaluate(result: RunResult) -> Evaluation:
    """Summary metrics, then Eq. 18 reconstructed and the Lyapunov test applied to it."""
    summary = summarize(result)
    es = reconstruct(result)
    stability = assess(es, kind_of(result.config.disturbance), summary.verdict, result.config.sim.period)
    V, z = lyapunov(es)
    return Evaluation(dataclasses.replace(summary, stability=stability.to_dict()), stability, V, z)
