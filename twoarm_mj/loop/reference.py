"""The reference loop: the paper's closed loop stepped in MuJoCo, one control step at a time.

Each control step (every ``sim.control_period``, by default every physics step; the torques
are held in between):

1. ``mj_fwdPosition`` + ``mj_fwdVelocity`` bring kinematics, the mass matrix, ``qfrc_bias``
   and ``cdof_dot`` to the current state (after an RK4 ``mj_step`` they describe its last
   substep, not the new state);
2. :class:`~twoarm_mj.loop.terms.Terms` reads H, C, J, J', F, F' from mjData; with a
   ``controller_model`` the controllers get H, C, J, J', F' from their own model at the
   measured state instead, and F through the sensor (:mod:`twoarm_mj.loop.sensing`);
3. the leader's law and then the follower's (:mod:`twoarm_mj.laws`) give the torques, which
   the torque limits clip and to which the disturbances D_b(t), D_a(t) are added;
4. the row is recorded, the divergence check runs (:mod:`twoarm_mj.loop.divergence`), and
   ``mj_step`` advances the physics by the control period.

This loop is plain on purpose: it is the reference that ``native/loop.c`` follows for the
built-in laws, and it runs any law of a researcher's own. A law's torque must be 3 finite
numbers; another shape is bad input, NaN or Inf a divergence, an exception the law's own error.
"""

from __future__ import annotations

import traceback

import mujoco
import numpy as np

from twoarm_mj.errors import ConfigError, UserFacingError
from twoarm_mj.laws import RunInfo, Step, make_laws
from twoarm_mj.laws.linalg import det3
from twoarm_mj.loop.divergence import Code, check, warning_counts
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.loop.sensing import ForceSensor, clip
from twoarm_mj.loop.terms import Terms
from twoarm_mj.loop.trace import col

__all__ = ["ReferenceLoop", "LawError"]

_NAN3 = np.full(3, np.nan)


class LawError(UserFacingError):
    """A law of the researcher's own raised an exception (the message names it and where)."""


def _torque(law, step: Step, arm: str, ref: str) -> np.ndarray:
    try:
        tau = law.torque(step)
    except np.linalg.LinAlgError:
        return _NAN3.copy()  # a singular matrix: a non-finite torque, which the check reports
    except (KeyboardInterrupt, ConfigError):
        raise
    except Exception as exc:  # noqa: BLE001 - the user's code: say where it failed
        where = traceback.extract_tb(exc.__traceback__)[-1]
        raise LawError(f"{arm}.law {ref} raised {type(exc).__name__}: {exc} at step {step.k} (t = {step.t:g} s), "
                       f"{where.filename}:{where.lineno}") from exc
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (3,):
        raise ConfigError([f"{arm}.law: {ref}.torque returned shape {tau.shape} at step {step.k}; "
                           "expected (3,), the arm's joint torques [N m]"])
    return tau


class ReferenceLoop:
    """The reference loop on ``p`` from ``d``'s state, run a window of inputs at a time."""

    window = 500  # control steps per call of run_window

    def __init__(self, p: LoopParams, d: mujoco.MjData):
        cfg = p.cfg
        self.p, self.d = p, d
        self.plant = self.ctl = Terms(p.model, d, p.index, p.kpp, p.rest_phi, p.yaw_b)
        self.cd = None
        if p.controller_model is not None:
            self.cd = p.initial_data(p.controller_model)
            self.ctl = Terms(p.controller_model, self.cd, p.index, p.controller_kpp, p.controller_rest_phi, p.yaw_b)
        self.leader, self.follower = make_laws(cfg)
        for law in (self.leader, self.follower):
            if callable(reset := getattr(law, "reset", None)):
                reset(RunInfo(cfg, p.period, p.steps))
        self.step = step = Step(self.ctl.solve_leader, self.ctl.solve_follower)
        step.period, step.kpp = p.period, p.controller_kpp
        step.q_b, step.qd_b, step.q_a, step.qd_a = self.plant.q_b, self.plant.qd_b, self.plant.q_a, self.plant.qd_a
        for name in ("H_b", "C_b", "J_g", "J_g_dot", "H_a", "C_a", "J_a", "J_a_dot"):
            setattr(step, name, getattr(self.ctl, name))
        self.sensor = ForceSensor(p.bias, p.alpha)
        self.limited = bool(np.isfinite(p.limit_b).any() or np.isfinite(p.limit_a).any())
        self.det0, self.before = None, warning_counts(d)

    def run_window(self, win, rows: np.ndarray, stop) -> bool:
        """Run the window's steps into ``rows`` (row j is step win.k0 + j); True if the run stopped."""
        p, d, m, ix, cfg = self.p, self.d, self.p.model, self.p.index, self.p.cfg
        plant, ctl, step = self.plant, self.ctl, self.step
        c = _COLUMNS
        for j, t in enumerate(win.times):
            k = win.k0 + j
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            plant.update()
            if self.cd is not None:  # the controllers' model at the measured state
                self.cd.qpos[:], self.cd.qvel[:] = d.qpos, d.qvel
                mujoco.mj_fwdPosition(p.controller_model, self.cd)
                mujoco.mj_fwdVelocity(p.controller_model, self.cd)
                ctl.update()
            step.F, step.F_dot = self.sensor.read(plant.F, ctl.F_dot, None if win.noise is None else win.noise[j])
            step.k, step.t = k, t
            step.q_des, step.qd_des, step.qdd_des = win.q_des[j], win.qd_des[j], win.qdd_des[j]
            step.E, step.E_dot = plant.q_b - step.q_des, plant.qd_b - step.qd_des
            step.tau_leader = _NAN3
            step.tau_leader = _torque(self.leader, step, "leader", cfg.leader.law)
            tau_a = _torque(self.follower, step, "follower", cfg.follower.law)
            tau_b, sat_b = clip(step.tau_leader, p.limit_b) if self.limited else (step.tau_leader, 0)
            tau_a, sat_a = clip(tau_a, p.limit_a) if self.limited else (tau_a, 0)
            det = det3(ctl.J_a) * p.det_scale
            row = rows[j]
            row[c["time"]], row[c["force"]], row[c["force_dot"]] = t, plant.F, plant.F_dot
            row[c["error"]], row[c["error_dot"]], row[c["leader_pose"]] = step.E, step.E_dot, plant.x_b
            row[c["tau_leader"]], row[c["tau_follower"]], row[c["force_meas"]] = tau_b, tau_a, step.F
            row[c["leader_q"]], row[c["leader_qd"]] = plant.q_b, plant.qd_b
            row[c["follower_q"]], row[c["follower_qd"]] = plant.q_a, plant.qd_a
            row[c["follower_det"]], row[c["sat_leader"]], row[c["sat_follower"]] = det, sat_b, sat_a
            stop.done = k + 1
            if self.det0 is None:
                self.det0 = det
            stop.code, stop.value = check(d.qpos, d.qvel, plant.F, tau_b, tau_a, det, self.det0, p.vmax, p.fmax,
                                          p.det_tol)
            if stop.code:
                return True
            d.ctrl[ix.ctrl_b] = tau_b + win.dist_b[j]
            d.ctrl[ix.ctrl_a] = tau_a + win.dist_a[j]
            mujoco.mj_step(m, d, p.substeps)
            if warning_counts(d) != self.before:  # the step raised a MuJoCo warning: row k diverged
                stop.code = Code.MUJOCO_WARNING
                return True
        return False


_COLUMNS = {g: (s.start if s.stop - s.start == 1 else s) for g, s in col.items()}
