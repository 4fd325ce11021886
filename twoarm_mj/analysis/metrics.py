"""A run's summary: verdict, settling times and peaks, computed from its trace.

Bands: the force band is 2 % of max|F0_i| (the largest initial force component; 1 N if F0 is
zero), on |F|, the Euclidean norm of (F_x, F_y, F_phi); the position band is 1 mm on the
leader's end-position error |(x, y) - (x_des, y_des)| of the object centre. A settling time is
the first time after which the quantity stays inside its band to the end of the run.

Verdicts: ``converged`` both settled (inside their bands at the end), ``bounded`` finite but
not settled, ``diverged`` stopped by the divergence detector.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import asdict, dataclass

import numpy as np

from twoarm_mj.model.config import Config
from twoarm_mj.loop.divergence import Divergence, reason
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import col

__all__ = ["Verdict", "Summary", "summarize", "summarize_streamed", "make_summary", "force_band", "settling_time",
           "FORCE_BAND_FRACTION", "POSITION_BAND"]

FORCE_BAND_FRACTION = 0.02
POSITION_BAND = 1e-3  # [m]


class Verdict(str, enum.Enum):
    CONVERGED = "converged"
    BOUNDED = "bounded"
    DIVERGED = "diverged"
    INTERRUPTED = "interrupted"


@dataclass(frozen=True)
class Summary:
    """What ``summary.json`` holds. Times [s], forces [N], positions [m], joint errors [rad]."""

    verdict: str
    diverged_at: float | None
    reason: str
    steps: int
    simulated_time: float
    law: str  # the follower's law
    force_band: float
    position_band: float
    max_force_norm: float
    final_force_norm: float
    settling_time_force: float | None
    settling_time_position: float | None
    max_tracking_error: float
    final_tracking_error: float
    max_joint_error: float
    wall_time: float
    saturated_steps: int = 0  # control steps with at least one torque clipped
    model_mismatch: dict | None = None  # {scene key: {"plant": value, "controller": value}}
    stability: dict | None = None  # twoarm_mj.analysis.lyapunov.Stability, added by analysis.evaluate
    backend: str | None = None  # the loop that ran: "native" or "python" (twoarm_mj.loop)
    leader_law: str = "computed_torque"

    def to_dict(self) -> dict:
        return asdict(self)


def settling_time(values: np.ndarray, band: float, times: np.ndarray) -> float | None:
    """First time after which ``values`` (N,) stay <= ``band`` to the end, or None."""
    outside = np.flatnonzero(~(values <= band))  # NaN counts as outside
    if outside.size == 0:
        return float(times[0])
    last = outside[-1]
    return None if last == len(values) - 1 else float(times[last + 1])


def force_band(cfg: Config) -> float:
    """2 % of the largest initial force component (of 1 N when F0 = 0) [N]."""
    f0 = float(np.max(np.abs(cfg.task.initial_force)))
    return FORCE_BAND_FRACTION * (f0 if f0 > 0 else 1.0)


def summarize(result: RunResult) -> Summary:
    """Summary of a finished or stopped run, from its trace, a chunk at a time."""
    cfg, tr = result.config, result.trace
    band = force_band(cfg)
    last_f = last_p = -1
    max_f = max_p = max_j = final_f = final_p = float("nan")
    saturated = 0
    for k0, rows in tr.chunks():
        f = np.linalg.norm(rows[:, col["force"]], axis=1)
        p = np.linalg.norm(rows[:, col["leader_pose"]][:, :2] - rows[:, col["leader_pose_des"]][:, :2], axis=1)
        j = np.abs(rows[:, col["error"]]).max(axis=1)
        for outside, last in ((np.flatnonzero(~(f <= band)), "f"), (np.flatnonzero(~(p <= POSITION_BAND)), "p")):
            if outside.size:  # NaN counts as outside
                last_f, last_p = (k0 + outside[-1], last_p) if last == "f" else (last_f, k0 + outside[-1])
        max_f, max_p, max_j = (np.fmax(m, _finite_max(x)) for m, x in ((max_f, f), (max_p, p), (max_j, j)))
        final_f, final_p = float(f[-1]), float(p[-1])
        saturated += int(np.count_nonzero((rows[:, col["sat_leader"]] > 0) | (rows[:, col["sat_follower"]] > 0)))
    summary = _from_aggregates(cfg, len(tr), result.divergence, last_f, last_p, float(max_f), final_f, float(max_p),
                               final_p, float(max_j), saturated, result.wall_time, result.backend)
    if result.interrupted:
        t = _time_of(len(tr) - 1, cfg.sim.period) if len(tr) else 0.0
        summary = dataclasses.replace(summary, verdict=Verdict.INTERRUPTED.value,
                                      reason=f"interrupted (SIGINT) at t = {t:.4g} s after {len(tr)} of "
                                             f"{int(round(cfg.sim.duration / cfg.sim.period))} steps")
    return summary


def _time_of(k: int, period: float) -> float:
    return float(np.round(k * period, 12))  # as the trace's time column


def _from_aggregates(cfg: Config, done: int, divergence, last_f: int, last_p: int, max_f: float, final_f: float,
                     max_track: float, final_track: float, max_joint: float, saturated: int, wall_time: float,
                     backend: str | None) -> Summary:
    """The summary from a run's aggregates: the trace's (:func:`summarize`) or loop.c's streamed ones."""

    def settle(last: int) -> float | None:  # the first time after which the values stay in their band
        return _time_of(0, cfg.sim.period) if last < 0 else None if last == done - 1 else \
            _time_of(last + 1, cfg.sim.period)

    summary = make_summary(cfg, steps=done, divergence=divergence, t_force=settle(last_f), t_pos=settle(last_p),
                           max_force=max_f, final_force=final_f, max_tracking=max_track, final_tracking=final_track,
                           max_joint=max_joint, wall_time=wall_time)
    return dataclasses.replace(summary, saturated_steps=saturated, model_mismatch=model_mismatch(cfg), backend=backend)


def model_mismatch(cfg: Config) -> dict | None:
    """The scene keys on which the controllers' model differs from the plant, or None."""
    if cfg.controller_model is None:
        return None
    out = {}

    def walk(a, b, prefix):
        if isinstance(a, dict):
            for key in a:
                walk(a[key], b[key], f"{prefix}{key}.")
        elif isinstance(a, list) and a and isinstance(a[0], dict):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{prefix}{i}.")
        elif a != b:
            out[prefix.rstrip(".")] = {"plant": a, "controller": b}

    walk(cfg.scene.model_dump(mode="json"), cfg.controller_model.model_dump(mode="json"), "")
    return out

def make_summary(cfg: Config, *, steps: int, divergence, t_force, t_pos, max_force: float, final_force: float,
                 max_tracking: float, final_tracking: float, max_joint: float, wall_time: float) -> Summary:
    """The verdict and its reason from a run's aggregates (shared with the batched runner)."""
    band = force_band(cfg)
    if divergence is not None:
        verdict, reason = Verdict.DIVERGED, divergence.reason
    elif t_force is not None and t_pos is not None:
        verdict = Verdict.CONVERGED
        reason = f"|F| within {band:.3g} N after {t_force:.4g} s, position within 1 mm after {t_pos:.4g} s"
    else:
        verdict = Verdict.BOUNDED
        parts = []
        if t_force is None:
            parts.append(f"|F| = {final_force:.3g} N outside the {band:.3g} N band at the end")
        if t_pos is None:
            parts.append(f"position error {final_tracking * 1e3:.3g} mm outside the 1 mm band at the end")
        reason = "; ".join(parts)
    return Summary(
        verdict=verdict.value, diverged_at=None if divergence is None else float(divergence.time),
        reason=reason, steps=steps, simulated_time=float(steps * cfg.sim.period),
        law=cfg.follower.law, leader_law=cfg.leader.law, force_band=band, position_band=POSITION_BAND,
        max_force_norm=max_force, final_force_norm=final_force, settling_time_force=t_force,
        settling_time_position=t_pos, max_tracking_error=max_tracking, final_tracking_error=final_tracking,
        max_joint_error=max_joint, wall_time=wall_time,
    )


def summarize_streamed(cfg: Config, out, wall_time: float) -> Summary:
    """The summary of a run from loop.c's streamed aggregates (a compiled batch's
    :class:`~twoarm_mj.loop.native.NativeResults`); equal to :func:`summarize` of its trace."""
    r = out.res
    divergence = None
    if r.code:  # as the single run: MuJoCo's own account first, then the detector's
        divergence = Divergence(_time_of(r.done - 1, cfg.sim.period), r.done - 1,
                                out.warning or reason(r.code, r.value, cfg))
    finite = lambda x: float(x) if np.isfinite(x) else float("nan")  # noqa: E731
    return _from_aggregates(cfg, r.done, divergence, r.last_f, r.last_p, finite(r.max_f), r.final_f,
                            finite(r.max_track), r.final_track, finite(r.max_joint), r.saturated, wall_time, "native")


def _finite_max(x: np.ndarray) -> float:
    finite = x[np.isfinite(x)]
    return float(finite.max()) if finite.size else float("nan")
