"""The runner: the paper's closed loop stepped in MuJoCo, with divergence detection.

Each control step (every ``sim.control_period``, by default every physics step; the torques
are held in between):

1. ``mj_fwdPosition`` + ``mj_fwdVelocity`` bring kinematics, the mass matrix, ``qfrc_bias``
   and ``cdof_dot`` to the current state (after an RK4 ``mj_step`` they describe the last
   substep, not the new state);
2. :class:`~twoarm_mj.dynamics.Terms` reads H, C, J, J', F, F' from mjData; with a
   ``controller_model`` the controllers read H, C, J, J' from their own model at the measured
   state instead, and F through the sensor model of :mod:`twoarm_mj.sensing`;
3. the leader law (Eqs. 8-10) and the follower law (Eqs. 15-17) give the torques, clipped by
   any torque limits, to which the disturbances D_b(t), D_a(t) are added (precomputed);
4. the row is recorded and ``mj_step`` advances the physics by the control period.

This module's loop is the readable reference; ``sim.backend`` (default ``auto``) runs the same
steps compiled (:mod:`twoarm_mj.native`, ``native/loop.c``), which fills the same trace to
about 1e-11 at about the cost of ``mj_step`` alone.

Ctrl-C (SIGINT) ends the loop cleanly: the rows done so far are returned, marked interrupted
(the compiled loop sees it between chunks of ``every`` steps, about 20 ms).

Divergence is never reset silently: the MJCF disables MuJoCo's auto-reset, and the run stops
at the first of: a MuJoCo warning (bad qpos/qvel/qacc/ctrl), a non-finite state or torque, a
joint velocity above ``sim.max_joint_velocity``, a force component above ``sim.max_force``, or
a near-singular follower Jacobian (``|det J_a| / (l1 l2) < sim.singular_tolerance``, or a
sign change of det J_a since the start, which a fast arm can pass between two samples: the
follower law inverts J_a).
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from twoarm_mj import native
from twoarm_mj.config import Config
from twoarm_mj.disturbance import disturbance_series
from twoarm_mj.dynamics import Terms
from twoarm_mj.follower import det3, feedforward, follower_torque
from twoarm_mj.kinematics import initial_state, leader_ik, leader_object_pose
from twoarm_mj.leader import leader_acceleration, leader_torque
from twoarm_mj.scene import SceneIndex, build_model
from twoarm_mj.sensing import ForceSensor, TorqueLimits
from twoarm_mj.trace import COLUMNS, Trace, col
from twoarm_mj.trajectory import cubic

__all__ = ["Divergence", "RunResult", "simulate", "Simulation"]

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


@dataclass(frozen=True)
class RunResult:
    """A finished run: its config, trace, divergence (None if it ran to the end), wall time [s],
    the compiled plant it ran on (None for a run read back from its folder), whether it was
    interrupted (SIGINT) before its end, and the loop that ran it ("native" or "python")."""

    config: Config
    trace: Trace
    divergence: Divergence | None
    wall_time: float
    model: mujoco.MjModel | None = None
    interrupted: bool = False
    backend: str | None = None


class Simulation:
    """A model, its data at the initial state, and the precomputed reference of one config."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.model = build_model(cfg)
        self.data = mujoco.MjData(self.model)
        self.index = SceneIndex.of(self.model)
        self.steps = max(1, int(round(cfg.sim.duration / cfg.sim.period)))
        q_b0, q_a0 = initial_state(cfg)
        self.data.qpos[self.index.qpos_b] = q_b0
        self.data.qpos[self.index.qpos_a] = q_a0
        self.data.qvel[:] = 0.0
        self.times = np.round(np.arange(self.steps) * cfg.sim.period, 12)  # k T, no float fuzz
        self.q_b0, self.q_goal = q_b0, leader_ik(cfg.task.object_goal, cfg)
        self.q_des, self.qd_des, self.qdd_des = cubic(q_b0, self.q_goal, cfg.task.move_time, self.times)
        self.dist_b = disturbance_series(cfg.disturbance, "leader", self.times)  # D_b(t), Eq. 8
        self.dist_a = disturbance_series(cfg.disturbance, "follower", self.times)  # D_a(t), Eq. 16
        l1, l2 = cfg.scene.links[0].length, cfg.scene.links[1].length
        self.det_scale = 1.0 / (l1 * l2)
        # the controllers' own model when they do not know the plant exactly (controller_model)
        self.belief = None if cfg.controller_model is None else cfg.model_copy(update={"scene": cfg.controller_model})
        if self.belief is not None:
            self.cmodel = build_model(self.belief)
            self.cdata = mujoco.MjData(self.cmodel)

    def run(self, *, progress: Callable[[int, int], None] | None = None, every: int = 2000) -> RunResult:
        """Step to the end, to the first sign of divergence, or to a Ctrl-C (SIGINT).

        Runs the compiled loop or the Python one, as ``sim.backend`` says
        (:mod:`twoarm_mj.native`); both fill the same trace.

        Args:
            progress: called as ``progress(steps_done, steps_total)`` every ``every`` steps.
        """
        cfg, d = self.cfg, self.data
        rows = np.full((self.steps, len(COLUMNS)), np.nan)
        state = _LoopState()
        backend = "native" if native.use_native(cfg) else "python"
        loop = self._loop_native if backend == "native" else self._loop_python
        warn0 = _warnings(d)
        start = _time.perf_counter()
        # MuJoCo's own warnings become part of the divergence reason instead of MUJOCO_LOG.TXT
        messages: list[str] = []
        mujoco.set_mju_user_warning(lambda text: messages.append(text.strip()))
        try:
            loop(rows, state, progress, every)
        except KeyboardInterrupt:  # Ctrl-C: keep the rows done so far; the caller marks the run
            state.interrupted = True
        finally:
            mujoco.set_mju_user_warning(None)
        done, divergence, interrupted = state.done, None, state.interrupted
        limits_div = (cfg.sim.max_joint_velocity, cfg.sim.max_force, cfg.sim.singular_tolerance)
        if state.code:
            reason = _mujoco_reason(d, warn0, messages) or divergence_reason(state.code, state.value, *limits_div)
            divergence = Divergence(float(self.times[done - 1]), done - 1, reason)
        wall = _time.perf_counter() - start
        if progress is not None:
            progress(self.steps if divergence is None and not interrupted else done, self.steps)
        rows = rows[:done]
        rows[:, col["leader_pose_des"]] = leader_object_pose(self.q_des[:done], cfg)
        rows[:, col["dist_leader"]] = self.dist_b[:done]
        rows[:, col["dist_follower"]] = self.dist_a[:done]
        return RunResult(cfg, Trace(rows), divergence, wall, self.model, interrupted, backend)

    def _loop_native(self, rows: np.ndarray, state: "_LoopState", progress, every: int) -> None:
        """The compiled loop (twoarm_mj/native/loop.c), in chunks of ``every`` steps so that
        progress is reported and Ctrl-C is seen between chunks."""
        cfg, m, d = self.cfg, self.model, self.data
        lib = native.load()
        sensor = ForceSensor(cfg, self.steps)
        r = native.fill(native.RunStruct(), cfg, m, self.index, self.q_b0, self.q_goal,
                        d.qpos[self.index.qpos_a], self.belief)
        if self.belief is not None:
            native.controller(r, self.cmodel, self.cdata)
        keep = [np.ascontiguousarray(a, dtype=float) for a in (self.dist_b, self.dist_a, self.times)]
        noise = None if sensor.noise is None else np.ascontiguousarray(sensor.noise)
        r.dist_b, r.dist_a, r.times = (native.ptr(a) for a in keep)
        r.noise, r.rows = native.ptr(noise), native.ptr(rows)
        m_ptr, d_ptr, r_ref = m._address, d._address, ctypes.byref(r)
        for k1 in range(every, self.steps + every, every):
            code = lib.tm_run_steps(m_ptr, d_ptr, r_ref, min(k1, self.steps))
            state.done = r.done
            if code:
                state.code, state.value = code, r.value
                return
            if progress is not None and k1 < self.steps:
                progress(state.done, self.steps)

    def _loop_python(self, rows: np.ndarray, state: "_LoopState", progress, every: int) -> None:
        """The reference loop, one control step per iteration."""
        cfg, m, d, ix = self.cfg, self.model, self.data, self.index
        terms = Terms(m, d, ix, cfg)
        ctl = terms if self.belief is None else Terms(self.cmodel, self.cdata, SceneIndex.of(self.cmodel), self.belief)
        sensor, limits = ForceSensor(cfg, self.steps), TorqueLimits(cfg)
        kpb, kdb = np.asarray(cfg.leader.kp), np.asarray(cfg.leader.kd)
        kpf, kdf = np.asarray(cfg.follower.kp), np.asarray(cfg.follower.kd)
        kpp, law, nsub = ctl.kpp, cfg.follower.law, cfg.sim.substeps
        limits_div = (cfg.sim.max_joint_velocity, cfg.sim.max_force, cfg.sim.singular_tolerance)
        c_force, c_fdot, c_err, c_edot = col["force"], col["force_dot"], col["error"], col["error_dot"]
        c_pose, c_tb, c_ta = col["leader_pose"], col["tau_leader"], col["tau_follower"]
        c_qb, c_qdb, c_qa, c_qda, c_det = (col[g] for g in ("leader_q", "leader_qd", "follower_q",
                                                             "follower_qd", "follower_det"))
        c_meas, c_sb, c_sa = col["force_meas"], col["sat_leader"].start, col["sat_follower"].start
        det0, warn0 = None, _warnings(d)
        for k in range(self.steps):
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            terms.update()
            if ctl is not terms:  # the controllers' model at the measured state
                self.cdata.qpos[:], self.cdata.qvel[:] = d.qpos, d.qvel
                mujoco.mj_fwdPosition(self.cmodel, self.cdata)
                mujoco.mj_fwdVelocity(self.cmodel, self.cdata)
                ctl.update()
            F, Fd = sensor.read(k, terms.F, ctl.Fd) if sensor.active else (terms.F, ctl.Fd)
            react = ctl.reaction(F)
            e = terms.q_b - self.q_des[k]
            e_dot = terms.qd_b - self.qd_des[k]
            u_b = leader_acceleration(e, e_dot, self.qdd_des[k], kpb, kdb)
            tau_b = leader_torque(ctl.H_b, ctl.C_b, u_b)
            det = det3(ctl.J_a) * self.det_scale
            try:
                a_ff = feedforward(law, react, ctl.J_g, ctl.Jd_g, u_b, terms.qd_b)
                tau_a = follower_torque(ctl.H_a, ctl.C_a, ctl.J_a, ctl.Jd_a, terms.qd_a, F, Fd, a_ff, kpp,
                                        kpf, kdf)
            except np.linalg.LinAlgError:
                tau_a = np.full(3, np.nan)
            row = rows[k]
            row[c_sb] = row[c_sa] = 0.0
            if limits.active:
                tau_b, tau_a, row[c_sb], row[c_sa] = limits.apply(tau_b, tau_a)
            row[0] = self.times[k]
            row[c_force], row[c_fdot], row[c_err], row[c_edot] = terms.F, terms.Fd, e, e_dot
            row[c_pose], row[c_tb], row[c_ta] = terms.x_b, tau_b, tau_a
            row[c_qb], row[c_qdb], row[c_qa], row[c_qda] = terms.q_b, terms.qd_b, terms.q_a, terms.qd_a
            row[c_det] = det
            row[c_meas] = F
            state.done = k + 1
            if det0 is None:
                det0 = det
            code, value = _check(d, terms.F, tau_b, tau_a, det, det0, *limits_div)
            if code:
                state.code, state.value = code, value
                return
            d.ctrl[ix.ctrl_b] = tau_b + self.dist_b[k]
            d.ctrl[ix.ctrl_a] = tau_a + self.dist_a[k]
            mujoco.mj_step(m, d, nsub)
            if _warnings(d) != warn0:  # the step raised a MuJoCo warning: row k diverged
                state.code = MUJOCO_WARNING
                return
            if progress is not None and state.done % every == 0:
                progress(state.done, self.steps)


@dataclass
class _LoopState:
    """How far a loop got: rows done, divergence code and value (0: none), Ctrl-C seen."""

    done: int = 0
    code: int = 0
    value: float = 0.0
    interrupted: bool = False


def _warnings(d: mujoco.MjData) -> dict:
    return {w: d.warning[w].number for w in BAD_WARNINGS}


def _mujoco_reason(d: mujoco.MjData, warn0: dict, messages: list[str] | None = None) -> str | None:
    """MuJoCo's own account of a bad state, if its warning counters rose since ``warn0``.

    The loops read the counters after every step: with auto-reset disabled a bad qpos, qvel
    or qacc leaves a NaN, Inf or |x| > 1e10 in the state, but a bad ctrl is zeroed and the
    simulation goes on, which must not pass as a run.
    """
    for w, what in BAD_WARNINGS.items():
        if d.warning[w].number > warn0[w]:
            said = f" ({messages[0]})" if messages else ""
            return f"MuJoCo warning: {what} at dof {d.warning[w].lastinfo}{said}"
    return None


# divergence codes (native/loop.c has the same)
NON_FINITE, VELOCITY, FORCE, NEAR_SINGULAR, CROSSED, BAD_TORQUE, MUJOCO_WARNING = range(1, 8)


def divergence_reason(code: int, value: float, vmax: float, fmax: float, det_tol: float) -> str:
    """The text of a divergence code, shared by the single-run and the batched runner."""
    if code == NON_FINITE:
        return "non-finite state (NaN or Inf in joint positions or velocities)"
    if code == VELOCITY:
        return f"joint velocity {value:.4g} rad/s above sim.max_joint_velocity = {vmax:g}"
    if code == FORCE:
        return f"force component {value:.4g} above sim.max_force = {fmax:g}"
    if code in (NEAR_SINGULAR, CROSSED):
        what = "near-singular" if code == NEAR_SINGULAR else "crossed a singularity since the start"
        return (f"follower Jacobian {what}: det(J_a)/(l1 l2) = {value:.3g} (tolerance "
                f"sim.singular_tolerance = {det_tol:g})")
    if code == BAD_TORQUE:
        return "non-finite torque (singular matrix in a control law)"
    if code == MUJOCO_WARNING:  # the callers give MuJoCo's own text first
        return "MuJoCo warning (bad qpos, qvel, qacc or ctrl)"
    raise ValueError(f"unknown divergence code {code}")


def _check(d: mujoco.MjData, F, tau_b, tau_a, det, det0, vmax, fmax, det_tol) -> tuple[int, float]:
    """The divergence code (0: none) and value of the state at the start of this step."""
    code, value = 0, 0.0
    vel = np.abs(d.qvel).max()
    force = np.abs(F).max()
    if not (vel <= vmax and math.isfinite(d.qpos.sum())):  # NaN fails every comparison
        finite = math.isfinite(vel) and math.isfinite(d.qpos.sum())
        code, value = (VELOCITY, vel) if finite else (NON_FINITE, 0.0)
    elif not force <= fmax:
        code, value = FORCE, force
    elif abs(det) < det_tol or det * det0 < 0:
        code, value = (NEAR_SINGULAR if abs(det) < det_tol else CROSSED), det
    elif not (math.isfinite(tau_b.sum()) and math.isfinite(tau_a.sum())):
        code = BAD_TORQUE
    return code, float(value)


def simulate(cfg: Config, *, progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Build the scene of ``cfg`` and run it; see :class:`Simulation`."""
    return Simulation(cfg).run(progress=progress)
