"""One run of a config, on the compiled loop or the reference loop, as ``sim.backend`` says.

``native`` runs ``native/loop.c`` and fails, saying why, where it cannot be built; ``python``
runs :mod:`twoarm_mj.loop.reference`; ``auto`` (the default) runs native for the built-in laws
where a C compiler is found, and the reference loop otherwise (with one notice on stderr when
the compiler is what is missing). Both fill the same trace; they agree to about 1e-11 of each
column, not bit for bit, because C and numpy round sums differently.

Ctrl-C (SIGINT) ends a run cleanly: the rows done so far are returned, marked interrupted (the
compiled loop sees it between windows of 4000 steps, about 40 ms).
"""

from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from twoarm_mj.laws import builtin_laws
from twoarm_mj.loop.native.build import NativeUnavailable, load
from twoarm_mj.loop.native.single import run_single
from twoarm_mj.loop.divergence import BAD_WARNINGS, Code, Divergence, mujoco_reason, reason, warning_counts
from twoarm_mj.loop.params import LoopParams, Window
from twoarm_mj.loop.reference import run_reference
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import COLUMNS, Trace, col
from twoarm_mj.model.config import Backend, Config
from twoarm_mj.model.kinematics import leader_object_pose

__all__ = ["Simulation", "simulate", "backend_for"]

_NOTICED = False


def backend_for(cfg: Config) -> str:
    """"native" or "python": the loop that runs ``cfg`` here (see the module docstring)."""
    global _NOTICED
    if cfg.sim.backend is Backend.PYTHON or not builtin_laws(cfg):
        return "python"
    try:
        load()
        return "native"
    except NativeUnavailable as exc:
        if cfg.sim.backend is Backend.NATIVE:
            raise
        if not _NOTICED:
            print(f"twoarm-mj: running the Python loop ({exc})", file=sys.stderr)
            _NOTICED = True
        return "python"


@dataclass
class _Stop:
    """How far a loop got: rows done, divergence code and value (0: none)."""

    done: int = 0
    code: int = 0
    value: float = 0.0


class Simulation:
    """A config's parameters (:class:`~twoarm_mj.loop.params.LoopParams`), ready to run."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.params = LoopParams(cfg)
        self.model, self.steps = self.params.model, self.params.steps

    def run(self, *, progress: Callable[[int, int], None] | None = None, every: int = 2000) -> RunResult:
        """Step to the end, to the first sign of divergence, or to a Ctrl-C.

        Args:
            progress: called as ``progress(steps_done, steps_total)`` every ``every`` steps.
        """
        p, cfg = self.params, self.cfg
        backend = backend_for(cfg)
        d = p.initial_data()
        rows = np.full((p.steps, len(COLUMNS)), np.nan)
        stop, interrupted = _Stop(), False

        def fill_window(win: Window) -> None:
            k = slice(win.k0, win.k0 + len(win.times))
            rows[k, col["leader_pose_des"]] = leader_object_pose(win.q_des, cfg)
            rows[k, col["dist_leader"]], rows[k, col["dist_follower"]] = win.dist_b, win.dist_a

        before = warning_counts(d)
        messages: list[str] = []  # MuJoCo's warnings go into the reason, not to MUJOCO_LOG.TXT
        mujoco.set_mju_user_warning(lambda text: messages.append(text.strip()))
        start = _time.perf_counter()
        try:
            loop = run_single if backend == "native" else run_reference
            loop(p, d, rows, stop, fill_window, progress, every)
        except KeyboardInterrupt:  # keep the rows done so far; the caller marks the run
            interrupted = True
        finally:
            mujoco.set_mju_user_warning(None)
        wall = _time.perf_counter() - start
        divergence = None
        if stop.code:
            text = None
            if stop.code == Code.MUJOCO_WARNING:
                lastinfo = [d.warning[w].lastinfo for w in BAD_WARNINGS]
                text = mujoco_reason(warning_counts(d), before, lastinfo, messages)
            text = text or reason(stop.code, stop.value, cfg)
            divergence = Divergence(float(rows[stop.done - 1, 0]), stop.done - 1, text)
        if progress is not None:
            progress(p.steps if divergence is None and not interrupted else stop.done, p.steps)
        return RunResult(cfg, Trace(rows[:stop.done]), divergence, wall, p.model, interrupted, backend)


def simulate(cfg: Config, *, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Build the scene of ``cfg`` and run it; see :class:`Simulation`."""
    return Simulation(cfg).run(progress=progress)
