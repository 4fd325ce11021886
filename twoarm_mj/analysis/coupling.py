"""The coupling Q(t, X, Y) of Eq. 18 at any state of the error system, not only along one run.

    X = [E; F],  Y = X' = [E'; F'],  X'' + C X' + G X = Q(t, X, Y)

:class:`Coupling` builds the plant's state from (t, X, Y): the leader at q_d(t) + E moving at
q_d'(t) + E', the follower's end point at the grasp point plus K_pp^-1 F (Eq. 13, its elbow up,
its last joint setting the moment), moving so that K_pp (x_a' - x_g') = F'. The run's own laws
give the torques there, the disturbances D(t) are added, and MuJoCo's forward dynamics give
X'' (the sensors of :mod:`~twoarm_mj.analysis.plant`),
so Q = X'' + C Y + G X is the physics' own, whatever the law. A state the follower cannot
reach (no inverse kinematics, or a singular Jacobian) has no Q: it is outside the state space,
and marked invalid. Where a law's torque is not finite or beyond HUGE, Q is infinite.

A law with its own state (one with ``reset``, such as an integral) makes Q depend on that state
too: :func:`applies` says so, and no certificate is computed for it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twoarm_mj.analysis.plant import analysis_model, coupling_of, relative_acceleration, sensor_addresses
from twoarm_mj.laws import BUILTIN, Step, load_class, make_laws
from twoarm_mj.laws.linalg import solve3
from twoarm_mj.loop.params import LoopParams
from twoarm_mj.loop.sensing import clip
from twoarm_mj.loop.terms import Terms
from twoarm_mj.model.config import Config
from twoarm_mj.model.disturbance import disturbance_series
from twoarm_mj.model.kinematics import Unreachable, follower_ik, grasp_pose, phi_offset
from twoarm_mj.model.scene import SceneIndex
from twoarm_mj.model.trajectory import cubic

__all__ = ["Coupling", "applies", "HUGE"]

HUGE = 1e9  # a torque beyond this [N m] is a law that blows up there: Q is infinite


def applies(cfg: Config) -> str | None:
    """Why Q is not a function of (t, X, Y) for ``cfg`` (None: it is)."""
    s = cfg.sensing
    if any(s.force_noise) or s.filter_tau > 0:
        return "the force sensor's noise or filter makes Q depend on more than (t, X, Y)"
    for arm in ("leader", "follower"):
        law = getattr(cfg, arm).law
        if law not in BUILTIN[arm] and callable(getattr(load_class(law), "reset", None)):
            return (f"{arm}.law {law} keeps a state of its own (it has reset), so Q depends on more "
                    "than (t, X, Y)")
    return None


class Coupling:
    """Q(t, X, Y) for a config (see the module docstring); ``disturbed=False`` leaves D(t) out."""

    def __init__(self, cfg: Config, *, disturbed: bool = True):
        self.cfg, self.p, self.disturbed = cfg, LoopParams(cfg), disturbed
        self.model = analysis_model(cfg)  # the plant with acceleration sensors
        self.ix = SceneIndex.of(self.model)
        self.data = mujoco.MjData(self.model)
        self.plant = self.ctl = Terms(self.model, self.data, self.ix, self.p.kpp, self.p.rest_phi, self.p.yaw_b)
        self.cdata = None
        if self.p.controller_model is not None:
            self.cdata = mujoco.MjData(self.p.controller_model)
            self.ctl = Terms(self.p.controller_model, self.cdata, self.ix, self.p.controller_kpp,
                             self.p.controller_rest_phi, self.p.yaw_b)
        self.adr = sensor_addresses(self.model)
        self.C = np.concatenate([cfg.leader.kd, cfg.follower.kd])
        self.G = np.concatenate([cfg.leader.kp, cfg.follower.kp])
        self._jp, self._jr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        self.laws = make_laws(cfg)
        self.limited = bool(np.isfinite(self.p.limit_b).any() or np.isfinite(self.p.limit_a).any())
        self.step = step = Step(self.ctl.solve_leader, self.ctl.solve_follower)
        step.period, step.kpp = self.p.period, self.p.controller_kpp
        step.q_b, step.qd_b, step.q_a, step.qd_a = self.plant.q_b, self.plant.qd_b, self.plant.q_a, self.plant.qd_a
        for name in ("H_b", "C_b", "J_g", "J_g_dot", "H_a", "C_a", "J_a", "J_a_dot"):
            setattr(step, name, getattr(self.ctl, name))

    def _planar(self, site: int, dofs: slice) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, site)
        return np.vstack([self._jp[:2], self._jr[2:]])[:, dofs]

    def _state(self, q_b, qd_b, x_g, F, F_dot) -> bool:
        """Set the data to the state with these leader joints and force (position and velocity
        stages done); False if the follower cannot be there."""
        cfg, ix, m, d = self.cfg, self.ix, self.model, self.data
        kpp = self.p.kpp
        try:
            q_a = follower_ik(x_g + F / kpp, cfg)
        except Unreachable:
            return False
        q_a[2] = F[2] / kpp[2] - phi_offset(cfg) + q_b.sum() - q_a[0] - q_a[1]
        d.qpos[ix.qpos_b], d.qpos[ix.qpos_a], d.qvel[:] = q_b, q_a, 0.0
        d.qvel[ix.dof_b] = qd_b
        mujoco.mj_fwdPosition(m, d)
        J_g, J_a = self._planar(ix.site_grasp, ix.dof_b), self._planar(ix.site_ee_a, ix.dof_a)
        try:
            d.qvel[ix.dof_a] = solve3(J_a, J_g @ qd_b + F_dot / kpp)
        except np.linalg.LinAlgError:
            return False
        mujoco.mj_fwdVelocity(m, d)
        return True

    def __call__(self, t: np.ndarray, X: np.ndarray, Y: np.ndarray,
                 dist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Q (N, 6) at the states (t (N,), X (N, 6), Y (N, 6)), and which of them exist (N,) bool;
        ``dist`` (6,) [D_b; D_a], if given, is the disturbance at every state instead of D(t)."""
        cfg, p = self.cfg, self.p
        t = np.asarray(t, float)
        q_d, qd_d, qdd_d = cubic(p.q_start, p.q_goal, cfg.task.move_time, t)
        if dist is not None:
            dist_b, dist_a = np.tile(dist[:3], (len(t), 1)), np.tile(dist[3:], (len(t), 1))
        elif self.disturbed:
            dist_b, dist_a = disturbance_series(cfg.disturbance, "leader", t), disturbance_series(cfg.disturbance,
                                                                                                  "follower", t)
        else:
            dist_b = dist_a = np.zeros((len(t), 3))
        Q, valid = np.full((len(t), 6), np.nan), np.zeros(len(t), bool)
        mujoco.set_mju_user_warning(lambda text: None)  # far states may warn; their Q says so
        try:
            self._fill(t, X, Y, (q_d, qd_d, qdd_d), dist_b, dist_a, Q, valid)
        finally:
            mujoco.set_mju_user_warning(None)
        return Q, valid

    def _fill(self, t, X, Y, desired, dist_b, dist_a, Q, valid) -> None:
        ix, m, d, kpp = self.ix, self.model, self.data, self.p.kpp
        q_d, qd_d, qdd_d = desired
        q_b, qd_b = q_d + X[:, :3], qd_d + Y[:, :3]
        x_g = grasp_pose(q_b, self.cfg)
        for n in range(len(t)):
            if not self._state(q_b[n], qd_b[n], x_g[n], X[n, 3:], Y[n, 3:]):
                continue
            tau_b, tau_a = self._torques(float(t[n]), q_d[n], qd_d[n], qdd_d[n])
            valid[n] = True
            tau = np.concatenate([tau_b + dist_b[n], tau_a + dist_a[n]])
            if not (np.isfinite(tau).all() and np.abs(tau).max() < HUGE):  # the law blows up here
                Q[n] = np.inf
                continue
            d.ctrl[ix.ctrl_b], d.ctrl[ix.ctrl_a] = tau[:3], tau[3:]
            mujoco.mj_forward(m, d)
            rel = relative_acceleration(d.sensordata, self.adr)
            Q[n] = coupling_of(d.qacc[ix.dof_b], qdd_d[n], rel, kpp, X[n], Y[n], self.C, self.G)[1]

    def _torques(self, t: float, q_des, qd_des, qdd_des) -> tuple[np.ndarray, np.ndarray]:
        """The laws' torques at the data's state (clipped by the torque limits)."""
        p = self.p
        self.plant.update()
        if self.cdata is not None:
            self.cdata.qpos[:], self.cdata.qvel[:] = self.data.qpos, self.data.qvel
            mujoco.mj_fwdPosition(p.controller_model, self.cdata)
            mujoco.mj_fwdVelocity(p.controller_model, self.cdata)
            self.ctl.update()
        s, plant, ctl = self.step, self.plant, self.ctl
        s.k, s.t = int(round(t / p.period)), t
        s.F, s.F_dot = plant.F + p.bias, ctl.F_dot.copy()
        s.q_des, s.qd_des, s.qdd_des = q_des, qd_des, qdd_des
        s.E, s.E_dot = plant.q_b - q_des, plant.qd_b - qd_des
        s.tau_leader = np.full(3, math.nan)
        try:
            s.tau_leader = np.asarray(self.laws[0].torque(s), float)
            tau_a = np.asarray(self.laws[1].torque(s), float)
        except np.linalg.LinAlgError:
            return np.full(3, math.nan), np.full(3, math.nan)
        if self.limited:
            return clip(s.tau_leader, p.limit_b)[0], clip(tau_a, p.limit_a)[0]
        return s.tau_leader, tau_a
