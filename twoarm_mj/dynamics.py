"""Dynamics terms read from mjData each control step (Eqs. 1, 7, 13 and their derivatives).

Nothing MuJoCo provides is recomputed: the mass matrix (``mj_fullM``), bias forces
(``qfrc_bias``: Coriolis, centrifugal and gravity), site positions, Jacobians (``mj_jacSite``)
and their time derivatives (``mj_jacDot``). Planar rows are taken from MuJoCo's 3-D Jacobians:
x and y of the translational part and z of the rotational part.

The caller must have run the position and velocity stages at the current state
(``mj_fwdPosition`` then ``mj_fwdVelocity``): ``mj_jacDot`` needs ``cdof_dot`` from
``mj_comVel`` and ``qfrc_bias`` comes from ``mj_rne`` in the velocity stage. MuJoCo's RK4
leaves those fields at the last substep's state, not at the state after the step.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twoarm_mj.config import Config
from twoarm_mj.scene import SceneIndex

__all__ = ["Terms"]


class Terms:
    """Dynamics terms of both arms at the current state, in preallocated arrays.

    Arrays are allocated once; :meth:`update` refreshes them in place. Joint states and bias
    forces are views into ``mjData`` and need no refresh at all.

    Attributes:
        H_b (3, 3): leader inertia incl. the object, H_b* of Eq. 7 [kg m^2].
        C_b (3,): leader bias forces C_b* [N m].  H_a (3, 3), C_a (3,): the follower's (Eq. 1).
        J_a, Jd_a (3, 3): follower end-point Jacobian and its derivative w.r.t. q_a.
        J_g, Jd_g (3, 3): grasp-point Jacobian and its derivative w.r.t. q_b.
        q_b, qd_b, q_a, qd_a (3,): joint positions [rad] and velocities [rad/s].
        F (3,): sensor reading K_pp (x_a - x_g) (Eq. 13) [N, N, N m]; Fd (3,): its rate.
        x_b (3,): object-centre pose (x, y, phi) [m, m, rad].
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex, cfg: Config):
        self.model, self.data, self.ix = model, data, index
        nv = model.nv
        self.kpp = np.asarray(cfg.scene.gripper_stiffness, dtype=float)
        self._M = np.zeros((nv, nv))
        self._jacp = {k: np.zeros((3, nv)) for k in ("a", "g", "da", "dg")}
        self._jacr = {k: np.zeros((3, nv)) for k in ("a", "g", "da", "dg")}
        self._yaw_b = math.radians(cfg.scene.leader_base.yaw_deg)
        self._rest_phi = float(model.tendon_lengthspring[index.tendon_phi][0])
        b, a = index.dof_b, index.dof_a
        self.H_b, self.H_a = self._M[b, b], self._M[a, a]  # views: mj_fullM fills _M
        self.C_b, self.C_a = data.qfrc_bias[b], data.qfrc_bias[a]
        self.q_b, self.q_a = data.qpos[index.qpos_b], data.qpos[index.qpos_a]
        self.qd_b, self.qd_a = data.qvel[b], data.qvel[a]
        self._p_a, self._p_g = data.site_xpos[index.site_ee_a], data.site_xpos[index.site_grasp]
        self._p_o = data.site_xpos[index.site_object]
        self.J_a, self.Jd_a, self.J_g, self.Jd_g = (np.zeros((3, 3)) for _ in range(4))
        self.F, self.Fd, self.x_b = np.zeros(3), np.zeros(3), np.zeros(3)
        # M is block diagonal (two separate trees), so solving with the leader's generalised
        # force alone yields H_b*^-1 J_g^T F in the leader block.
        self._gen, self._acc = np.zeros((1, nv)), np.zeros((1, nv))

    def _planar(self, key: str, out: np.ndarray, dofs: slice) -> None:
        out[:2] = self._jacp[key][:2, dofs]
        out[2] = self._jacr[key][2, dofs]

    def update(self) -> "Terms":
        """Read every term at the data's current state (position and velocity stages done)."""
        m, d, ix = self.model, self.data, self.ix
        jp, jr, p_a, p_g = self._jacp, self._jacr, self._p_a, self._p_g
        mujoco.mj_fullM(m, d, self._M)
        mujoco.mj_jacSite(m, d, jp["a"], jr["a"], ix.site_ee_a)
        mujoco.mj_jacSite(m, d, jp["g"], jr["g"], ix.site_grasp)
        mujoco.mj_jacDot(m, d, jp["da"], jr["da"], p_a, ix.body_ee_a)
        mujoco.mj_jacDot(m, d, jp["dg"], jr["dg"], p_g, ix.body_grasp)
        self._planar("a", self.J_a, ix.dof_a)
        self._planar("da", self.Jd_a, ix.dof_a)
        self._planar("g", self.J_g, ix.dof_b)
        self._planar("dg", self.Jd_g, ix.dof_b)
        k, F = self.kpp, self.F
        F[0] = k[0] * (p_a[0] - p_g[0])
        F[1] = k[1] * (p_a[1] - p_g[1])
        F[2] = k[2] * (d.ten_length[ix.tendon_phi] - self._rest_phi)
        np.multiply(k, self.J_a @ self.qd_a - self.J_g @ self.qd_b, out=self.Fd)
        self.x_b[0], self.x_b[1] = self._p_o[0], self._p_o[1]
        self.x_b[2] = self._yaw_b + self.q_b.sum()
        return self

    def reaction(self, F: np.ndarray) -> np.ndarray:
        """H_b*^-1 J_g^T F (3,), the leader's acceleration due to a force F (Eq. 10) [rad/s^2].

        Solved with MuJoCo's own factorisation of the mass matrix (``mj_solveM``); F is the
        reading the controllers use, this model's own ``F`` or a measured one.
        """
        self._gen[0, self.ix.dof_b] = self.J_g.T @ F
        mujoco.mj_solveM(self.model, self.data, self._acc, self._gen)
        return self._acc[0, self.ix.dof_b].copy()
