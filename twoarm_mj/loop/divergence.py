"""Divergence: the codes, their reasons and the check, one home for both loops.

A run stops at the first of (in this order, after the row is recorded): a non-finite state, a
joint speed above ``sim.max_joint_velocity``, a force component above ``sim.max_force``, a
near-singular follower Jacobian (``|det J_a| / (l1 l2) < sim.singular_tolerance``, or a sign
change of det J_a since the start, which a fast arm can pass between two samples), a
non-finite torque; and, after the physics step, a MuJoCo warning (bad qpos, qvel, qacc or
ctrl: MuJoCo zeroes a bad ctrl and carries on, which must not pass as a run). The MJCF
disables MuJoCo's auto-reset, so nothing is ever reset silently. ``loop.c`` gets the codes and
the warning table from here (``native/layout.py`` writes them into ``run.h``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["Code", "Divergence", "BAD_WARNINGS", "reason", "check", "warning_counts", "mujoco_reason"]


class Code(enum.IntEnum):
    NON_FINITE = 1
    VELOCITY = 2
    FORCE = 3
    NEAR_SINGULAR = 4
    CROSSED = 5
    BAD_TORQUE = 6
    MUJOCO_WARNING = 7


BAD_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQPOS: "bad qpos (NaN, Inf or huge)",
    mujoco.mjtWarning.mjWARN_BADQVEL: "bad qvel (NaN, Inf or huge)",
    mujoco.mjtWarning.mjWARN_BADQACC: "bad qacc (NaN, Inf or huge)",
    mujoco.mjtWarning.mjWARN_BADCTRL: "bad ctrl (NaN, Inf or huge)",
}


@dataclass(frozen=True)
class Divergence:
    """Where and why a run was stopped: ``time`` [s], ``step`` (last recorded row), ``reason``."""

    time: float
    step: int
    reason: str


def reason(code: int, value: float, cfg) -> str:
    """The text of a divergence code for a run of ``cfg``."""
    sim = cfg.sim
    if code == Code.NON_FINITE:
        return "non-finite state (NaN or Inf in joint positions or velocities)"
    if code == Code.VELOCITY:
        return f"joint velocity {value:.4g} rad/s above sim.max_joint_velocity = {sim.max_joint_velocity:g}"
    if code == Code.FORCE:
        return f"force component {value:.4g} above sim.max_force = {sim.max_force:g}"
    if code in (Code.NEAR_SINGULAR, Code.CROSSED):
        what = "near-singular" if code == Code.NEAR_SINGULAR else "crossed a singularity since the start"
        return (f"follower Jacobian {what}: det(J_a)/(l1 l2) = {value:.3g} (tolerance "
                f"sim.singular_tolerance = {sim.singular_tolerance:g})")
    if code == Code.BAD_TORQUE:  # value: 1 the leader's law, 2 the follower's
        arm = "follower" if value == 2 else "leader"
        return f"non-finite torque from {arm}.law {getattr(cfg, arm).law} (e.g. a singular matrix)"
    if code == Code.MUJOCO_WARNING:  # the callers give MuJoCo's own text first
        return "MuJoCo warning (bad qpos, qvel, qacc or ctrl)"
    raise ValueError(f"unknown divergence code {code}")


def check(qpos, qvel, F, tau_b, tau_a, det: float, det0: float, vmax: float, fmax: float,
          det_tol: float) -> tuple[int, float]:
    """The divergence code (0: none) and value of the state at the start of a step."""
    vel = np.abs(qvel).max()
    force = np.abs(F).max()
    qsum = qpos.sum()
    if not (vel <= vmax and math.isfinite(qsum)):  # NaN fails every comparison
        return (Code.VELOCITY, float(vel)) if math.isfinite(vel) and math.isfinite(qsum) else (Code.NON_FINITE, 0.0)
    if not force <= fmax:
        return Code.FORCE, float(force)
    if abs(det) < det_tol or det * det0 < 0:
        return (Code.NEAR_SINGULAR if abs(det) < det_tol else Code.CROSSED), float(det)
    if not math.isfinite(tau_b.sum()):  # the leader's law (a follower law may pass its torque on)
        return Code.BAD_TORQUE, 1.0
    if not math.isfinite(tau_a.sum()):  # the follower's law
        return Code.BAD_TORQUE, 2.0
    return 0, 0.0


_BAD = np.array([int(w) for w in BAD_WARNINGS])


def warning_counts(d: mujoco.MjData) -> list[int]:
    """How often each of BAD_WARNINGS has been raised on ``d``."""
    return d.warning.number[_BAD].tolist()


def mujoco_reason(counts: list[int], before: list[int], lastinfo: list[int], messages: list[str] = ()) -> str | None:
    """MuJoCo's own account of a bad state, if a count of BAD_WARNINGS rose since ``before``."""
    for what, now, then, info in zip(BAD_WARNINGS.values(), counts, before, lastinfo):
        if now > then:
            said = f" ({messages[0]})" if messages else ""
            return f"MuJoCo warning: {what} at dof {info}{said}"
    return None
