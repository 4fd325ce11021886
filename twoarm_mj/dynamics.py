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

_PLANAR = (0, 1, 5)  # rows x, y of jacp and z of jacr in a stacked (6, nv) Jacobian


class Terms:
    """Preallocated dynamics terms of both arms at the current state.

    Attributes (arrays updated in place by :meth:`update`):
        H_b (3, 3): leader inertia incl. the object, H_b* of Eq. 7 [kg m^2].
        C_b (3,): leader bias forces C_b* [N m].  H_a (3, 3), C_a (3,): the follower's (Eq. 1).
        J_a, Jd_a (3, 3): follower end-point Jacobian and its derivative w.r.t. q_a.
        J_g, Jd_g (3, 3): grasp-point Jacobian and its derivative w.r.t. q_b.
        q_b, qd_b, q_a, qd_a (3,): joint positions [rad] and velocities [rad/s].
        F (3,): sensor reading K_pp (x_a - x_g) (Eq. 13) [N, N, N m]; Fd (3,): its rate.
        x_b (3,): object-centre pose (x, y, phi) [m, m, rad].
    """

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, cfg: Config):
        self.model, self.ix = model, index
        nv = model.nv
        self.kpp = np.asarray(cfg.scene.gripper_stiffness, dtype=float)
        self._M = np.zeros((nv, nv))
        self._jac = {name: np.zeros((6, nv)) for name in ("a", "g", "da", "dg")}
        self._yaw_b = math.radians(cfg.scene.leader_base.yaw_deg)
        self._rest_phi = float(model.tendon_lengthspring[index.tendon_phi][0])
        ib, ia = index.dof_b, index.dof_a
        self._blk_b = np.ix_(ib, ib)
        self._blk_a = np.ix_(ia, ia)
        for name in ("H_b", "H_a", "J_a", "Jd_a", "J_g", "Jd_g"):
            setattr(self, name, np.zeros((3, 3)))
        for name in ("C_b", "C_a", "q_b", "qd_b", "q_a", "qd_a", "F", "Fd", "x_b"):
            setattr(self, name, np.zeros(3))

    def update(self, data: mujoco.MjData) -> "Terms":
        """Read every term at ``data``'s current state (position and velocity stages done)."""
        m, ix, jac = self.model, self.ix, self._jac
        mujoco.mj_fullM(m, data, self._M)
        self.H_b[:] = self._M[self._blk_b]
        self.H_a[:] = self._M[self._blk_a]
        self.C_b[:] = data.qfrc_bias[ix.dof_b]
        self.C_a[:] = data.qfrc_bias[ix.dof_a]
        p_a = data.site_xpos[ix.site_ee_a]
        p_g = data.site_xpos[ix.site_grasp]
        mujoco.mj_jacSite(m, data, jac["a"][:3], jac["a"][3:], ix.site_ee_a)
        mujoco.mj_jacSite(m, data, jac["g"][:3], jac["g"][3:], ix.site_grasp)
        mujoco.mj_jacDot(m, data, jac["da"][:3], jac["da"][3:], p_a, ix.body_ee_a)
        mujoco.mj_jacDot(m, data, jac["dg"][:3], jac["dg"][3:], p_g, ix.body_grasp)
        self.J_a[:] = jac["a"][_PLANAR, :][:, ix.dof_a]
        self.Jd_a[:] = jac["da"][_PLANAR, :][:, ix.dof_a]
        self.J_g[:] = jac["g"][_PLANAR, :][:, ix.dof_b]
        self.Jd_g[:] = jac["dg"][_PLANAR, :][:, ix.dof_b]
        self.q_b[:] = data.qpos[ix.qpos_b]
        self.q_a[:] = data.qpos[ix.qpos_a]
        self.qd_b[:] = data.qvel[ix.dof_b]
        self.qd_a[:] = data.qvel[ix.dof_a]
        k = self.kpp
        self.F[0] = k[0] * (p_a[0] - p_g[0])
        self.F[1] = k[1] * (p_a[1] - p_g[1])
        self.F[2] = k[2] * (data.ten_length[ix.tendon_phi] - self._rest_phi)
        self.Fd[:] = k * (self.J_a @ self.qd_a - self.J_g @ self.qd_b)
        p_o = data.site_xpos[ix.site_object]
        self.x_b[0], self.x_b[1] = p_o[0], p_o[1]
        self.x_b[2] = self._yaw_b + self.q_b.sum()
        return self
