"""A finished run, as every loop returns it."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from twoarm_mj.loop.divergence import Divergence
from twoarm_mj.loop.trace import Trace
from twoarm_mj.model.config import Config

__all__ = ["RunResult"]


@dataclass(frozen=True)
class RunResult:
    """A run: its config, trace, divergence (None if it ran to the end), wall time [s], the
    compiled plant it ran on (None for a run read back from its folder), whether Ctrl-C stopped
    it before its end, and the loop that ran it ("native" or "python")."""

    config: Config
    trace: Trace
    divergence: Divergence | None
    wall_time: float
    model: mujoco.MjModel | None = None
    interrupted: bool = False
    backend: str | None = None
