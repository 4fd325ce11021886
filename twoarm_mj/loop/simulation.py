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
from twoarm_mj.loop.native.single import NativeLoop
from twoarm_mj.loop.divergence import BAD_WARNINGS, Code, Divergence, mujoco_reason, reason, warning_counts
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.loop.reference import ReferenceLoop
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import COLUMNS, TraceWriter, col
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

    def run(self, *, progress: Callable[[int, int], None] | None = None, every: int = 2000,
            writer: TraceWriter | None = None, stop_requested: Callable[[], bool] | None = None) -> RunResult:
        """Step to the end, to the first sign of divergence, or to a Ctrl-C.

        Args:
            progress: called as ``progress(steps_done, steps_total)`` every ``every`` steps.
            writer: where the rows go (default: kept in memory); a :class:`TraceWriter` with a
                path streams them to Parquet, so memory does not grow with the run.
            stop_requested: asked after every window of steps; True ends the run as interrupted
                (as Ctrl-C does where Python's default handler raises KeyboardInterrupt).
        """
        p, cfg = self.params, self.cfg
        backend = backend_for(cfg)
        writer = writer if writer is not None else TraceWriter()
        d = p.initial_data()
        stop, interrupted, last_time = _Stop(), False, 0.0
        before = warning_counts(d)
        messages: list[str] = []  # MuJoCo's warnings go into the reason, not to MUJOCO_LOG.TXT
        mujoco.set_mju_user_warning(lambda text: messages.append(text.strip()))
        start = _time.perf_counter()
        try:
            loop = (NativeLoop if backend == "native" else ReferenceLoop)(p, d)
            rows = np.full((loop.window, len(COLUMNS)), np.nan)
            for win in p.windows(loop.window):
                n = len(win.times)
                rows[:n, col["leader_pose_des"]] = leader_object_pose(win.q_des, cfg)
                rows[:n, col["dist_leader"]], rows[:n, col["dist_follower"]] = win.dist_b, win.dist_a
                try:
                    stopped = loop.run_window(win, rows[:n], stop)
                finally:  # the rows done, also when Ctrl-C stops the window
                    writer.write(rows[:stop.done - win.k0])
                    if stop.done > win.k0:
                        last_time = float(rows[stop.done - win.k0 - 1, 0])
                if stopped:
                    break
                if stop_requested is not None and stop_requested() and win.k0 + n < p.steps:
                    interrupted = True
                    break
                if progress is not None and win.k0 + n < p.steps and (win.k0 + n) // every > win.k0 // every:
                    progress(stop.done, p.steps)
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
            divergence = Divergence(last_time, stop.done - 1, text or reason(stop.code, stop.value, cfg))
        if progress is not None:
            progress(p.steps if divergence is None and not interrupted else stop.done, p.steps)
        return RunResult(cfg, writer.close(), divergence, wall, p.model, interrupted, backend)


def simulate(cfg: Config, *, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Build the scene of ``cfg`` and run it; see :class:`Simulation`."""
    return Simulation(cfg).run(progress=progress)
