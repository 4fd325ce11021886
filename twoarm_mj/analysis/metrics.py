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
    """Summary of a finished or stopped run."""
    cfg, tr = result.config, result.trace
    times = tr["time"]
    band = force_band(cfg)
    force = np.linalg.norm(tr["force"], axis=1)
    pos_err = np.linalg.norm(tr["leader_pose"][:, :2] - tr["leader_pose_des"][:, :2], axis=1)
    summary = make_summary(
        cfg, steps=len(tr), divergence=result.divergence,
        t_force=settling_time(force, band, times), t_pos=settling_time(pos_err, POSITION_BAND, times),
        max_force=_finite_max(force), final_force=float(force[-1]),
        max_tracking=_finite_max(pos_err), final_tracking=float(pos_err[-1]),
        max_joint=_finite_max(np.abs(tr["error"]).max(axis=1)), wall_time=result.wall_time)
    saturated = int(np.count_nonzero((tr["sat_leader"] > 0) | (tr["sat_follower"] > 0)))
    changes: dict = {"saturated_steps": saturated, "model_mismatch": model_mismatch(cfg), "backend": result.backend}
    if result.interrupted:
        t = float(times[-1]) if len(times) else 0.0
        changes.update(verdict=Verdict.INTERRUPTED.value,
                       reason=f"interrupted (SIGINT) at t = {t:.4g} s after {len(tr)} of "
                              f"{int(round(cfg.sim.duration / cfg.sim.period))} steps")
    return dataclasses.replace(summary, **changes)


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
    """The summary of a run from its streamed aggregates (a compiled batch's
    :class:`~twoarm_mj.loop.native.NativeResults`); equal to :func:`summarize` of its trace."""
    r, period = out.res, cfg.sim.period

    def time_of(k: int) -> float:
        return float(np.round(k * period, 12))  # as the trace's time column

    divergence = None
    if r.code:  # as the single run: MuJoCo's own account first, then the detector's
        divergence = Divergence(time_of(r.done - 1), r.done - 1, out.warning or reason(r.code, r.value, cfg))

    def settle(last: int) -> float | None:
        return time_of(0) if last < 0 else None if last == r.done - 1 else time_of(last + 1)

    def finite(x: float) -> float:
        return float(x) if np.isfinite(x) else float("nan")

    summary = make_summary(cfg, steps=r.done, divergence=divergence, t_force=settle(r.last_f),
                           t_pos=settle(r.last_p), max_force=finite(r.max_f), final_force=r.final_f,
                           max_tracking=finite(r.max_track), final_tracking=r.final_track,
                           max_joint=finite(r.max_joint), wall_time=wall_time)
    return dataclasses.replace(summary, saturated_steps=r.saturated, model_mismatch=model_mismatch(cfg),
                               backend="native")


def _finite_max(x: np.ndarray) -> float:
    finite = x[np.isfinite(x)]
    return float(finite.max()) if finite.size else float("nan")
