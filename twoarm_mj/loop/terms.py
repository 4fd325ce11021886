"""Dynamics terms read from mjData each control step (Eqs. 1, 7, 13 and their rates).

Nothing MuJoCo provides is recomputed: the mass matrix (``mj_fullM``), bias forces
(``qfrc_bias``: Coriolis, centrifugal and gravity), site positions, Jacobians (``mj_jacSite``)
and their rates (``mj_jacDot``), and solves with the mass matrix (``mj_solveM``, MuJoCo's own
factorisation). Planar rows are taken from MuJoCo's 3-D Jacobians: x and y of the
translational part and z of the rotational part. ``loop.c``'s ``terms`` is the same, call for call.

The caller must have run the position and velocity stages at the current state
(``mj_fwdPosition`` then ``mj_fwdVelocity``): ``mj_jacDot`` needs ``cdof_dot`` from
``mj_comVel``, and ``qfrc_bias`` comes from ``mj_rne`` in the velocity stage. MuJoCo's RK4
leaves those fields at its last substep's state, not at the state after the step.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twoarm_mj.model.scene import SceneIndex

__all__ = ["Terms"]


class Terms:
    """The terms of both arms at ``data``'s state, in arrays allocated once and refreshed by
    :meth:`update`; joint states and bias forces are views into mjData.

    Attributes:
        H_b (3, 3), C_b (3,): leader inertia with the object, H_b* (Eq. 7) [kg m^2], bias C_b* [N m].
        H_a (3, 3), C_a (3,): the follower's (Eq. 1).
        J_a, J_a_dot (3, 3): follower end-point Jacobian w.r.t. q_a and its rate.
        J_g, J_g_dot (3, 3): grasp-point Jacobian w.r.t. q_b and its rate.
        q_b, qd_b, q_a, qd_a (3,): joint positions [rad] and velocities [rad/s].
        F (3,): K_pp (x_a - x_g) (Eq. 13) [N, N, N m]; F_dot (3,): K_pp (J_a qd_a - J_g qd_b).
        x_b (3,): object-centre pose (x, y, phi) [m, m, rad].

    Args:
        kpp: (3,) the K_pp these terms are computed with.  rest_phi: the rotational spring's
            rest angle [rad].  yaw_b: the leader base's heading [rad].
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex, kpp: np.ndarray,
                 rest_phi: float, yaw_b: float):
        self.model, self.data, self.ix = model, data, index
        nv = model.nv
        self.kpp, self._rest_phi, self._yaw_b = kpp, rest_phi, yaw_b
        self._M = np.zeros((nv, nv))
        self._jacp, self._jacr = np.zeros((3, nv)), np.zeros((3, nv))
        b, a = index.dof_b, index.dof_a
        self.H_b, self.H_a = self._M[b, b], self._M[a, a]  # views: mj_fullM fills _M
        self.C_b, self.C_a = data.qfrc_bias[b], data.qfrc_bias[a]
        self.q_b, self.q_a = data.qpos[index.qpos_b], data.qpos[index.qpos_a]
        self.qd_b, self.qd_a = data.qvel[b], data.qvel[a]
        self._p_a, self._p_g = data.site_xpos[index.site_ee_a], data.site_xpos[index.site_grasp]
        self._p_o = data.site_xpos[index.site_object]
        self.J_a, self.J_a_dot, self.J_g, self.J_g_dot = (np.zeros((3, 3)) for _ in range(4))
        self.F, self.F_dot, self.x_b = np.zeros(3), np.zeros(3), np.zeros(3)
        self._gen, self._acc = np.zeros((1, nv)), np.zeros((1, nv))

    def _planar(self, out: np.ndarray, dofs: slice) -> None:
        out[:2] = self._jacp[:2, dofs]
        out[2] = self._jacr[2, dofs]

    def update(self) -> "Terms":
        """Read every term at the data's current state (position and velocity stages done)."""
        m, d, ix = self.model, self.data, self.ix
        jp, jr, p_a, p_g = self._jacp, self._jacr, self._p_a, self._p_g
        mujoco.mj_fullM(m, d, self._M)
        mujoco.mj_jacSite(m, d, jp, jr, ix.site_ee_a)
        self._planar(self.J_a, ix.dof_a)
        mujoco.mj_jacSite(m, d, jp, jr, ix.site_grasp)
        self._planar(self.J_g, ix.dof_b)
        mujoco.mj_jacDot(m, d, jp, jr, p_a, ix.body_ee_a)
        self._planar(self.J_a_dot, ix.dof_a)
        mujoco.mj_jacDot(m, d, jp, jr, p_g, ix.body_grasp)
        self._planar(self.J_g_dot, ix.dof_b)
        k, F = self.kpp, self.F
        F[0] = k[0] * (p_a[0] - p_g[0])
        F[1] = k[1] * (p_a[1] - p_g[1])
        F[2] = k[2] * (d.ten_length[ix.tendon_phi] - self._rest_phi)
        np.multiply(k, self.J_a @ self.qd_a - self.J_g @ self.qd_b, out=self.F_dot)
        self.x_b[0], self.x_b[1] = self._p_o[0], self._p_o[1]
        self.x_b[2] = self._yaw_b + self.q_b.sum()
        return self

    def _solve(self, y: np.ndarray, dofs: slice) -> np.ndarray:
        # M is block diagonal (two separate trees): a generalised force on one arm's dofs only
        # gives that arm's block of M^-1 y
        self._gen[0] = 0.0
        self._gen[0, dofs] = y
        mujoco.mj_solveM(self.model, self.data, self._acc, self._gen)
        return self._acc[0, dofs].copy()

    def solve_leader(self, y: np.ndarray) -> np.ndarray:
        """H_b*^-1 y (3,)."""
        return self._solve(y, self.ix.dof_b)

    def solve_follower(self, y: np.ndarray) -> np.ndarray:
        """H_a^-1 y (3,)."""
        return self._solve(y, self.ix.dof_a)
