"""Dynamics terms along a batch axis, read from a ``mujoco.batch.Batch``'s bound fields.

The batched counterpart of :mod:`twoarm_mj.dynamics`: the mass matrix from ``M`` (CSR), the
bias forces from ``qfrc_bias``, positions from ``site_xpos`` and ``ten_length``, and the
Jacobians and their derivatives from ``cdof``, ``cdof_dot``, ``cvel`` and ``subtree_com`` with
the formulas of ``mj_jac`` and ``mj_jacDot`` (tests/test_sweep.py checks them against
``mj_jacSite`` and ``mj_jacDot`` to 1e-12). The batch must sit at the velocity stage of the
state (``forward``/``step`` with ``stage=mjSTAGE_VEL``).
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.scene import SceneIndex

__all__ = ["BatchTerms", "planar_jacobians"]


def _cross_xy(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and y of a x b, for a (..., k, 3) and b (..., 3) broadcast over k."""
    b = b[..., None, :]
    return a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]


def planar_jacobians(cdof, cdof_dot, point, com, pvel_lin):
    """(J, J') of a point, planar rows (x, y, phi), from the point's dofs' cdof and cdof_dot.

    Args:
        cdof, cdof_dot: (n, k, 6) motion axes [ang; lin] of the k dofs moving the point, and
            their time derivatives, about the root's subtree CoM ``com``.
        point: (n, 3) the point in world coordinates.  com: (n, 3) the root's subtree CoM.
        pvel_lin: (n, 3) the point's linear velocity.

    Returns:
        J, Jd: (n, 3, k), as mj_jac / mj_jacDot with rows x, y of jacp and z of jacr.
    """
    offset = point - com
    ang, lin = cdof[..., :3], cdof[..., 3:]
    cx, cy = _cross_xy(ang, offset)
    J = np.stack([lin[..., 0] + cx, lin[..., 1] + cy, ang[..., 2]], axis=1)
    d_ang, d_lin = cdof_dot[..., :3], cdof_dot[..., 3:]
    ox, oy = _cross_xy(d_ang, offset)  # the motion axes turn
    vx, vy = _cross_xy(ang, pvel_lin)  # the point moves
    Jd = np.stack([d_lin[..., 0] + ox + vx, d_lin[..., 1] + oy + vy, d_ang[..., 2]], axis=1)
    return J, Jd


def _point_velocity(cvel: np.ndarray, point: np.ndarray, com: np.ndarray) -> np.ndarray:
    """Linear velocity of a point of a body with com-based velocity cvel (n, 6)."""
    w, v = cvel[:, :3], cvel[:, 3:]
    r = point - com
    return v + np.stack([w[:, 1] * r[:, 2] - w[:, 2] * r[:, 1], w[:, 2] * r[:, 0] - w[:, 0] * r[:, 2],
                         w[:, 0] * r[:, 1] - w[:, 1] * r[:, 0]], axis=1)


class BatchTerms:
    """H, C, J, J', F and F' of every simulation of a batch, refreshed by :meth:`update`.

    Args:
        batch: the batch; its fields are bound here.
        model: the batch's model (all simulations share its layout).
        kpp: (n, 3) each simulation's K_pp, the stiffness F and F' are computed with.
        rest_phi: (n,) rest angle of each simulation's rotational gripper spring.
    """

    def __init__(self, batch: mjbatch.Batch, model: mujoco.MjModel, kpp: np.ndarray, rest_phi: np.ndarray):
        self.ix = ix = SceneIndex.of(model)
        self.kpp, self.rest_phi = kpp, rest_phi
        self.qpos, self.qvel = batch.bind("qpos"), batch.bind("qvel")
        self._M, self.bias = batch.bind("M"), batch.bind("qfrc_bias")
        self._cdof, self._cdof_dot, self._cvel = batch.bind("cdof"), batch.bind("cdof_dot"), batch.bind("cvel")
        self._com, self.site, self._ten = batch.bind("subtree_com"), batch.bind("site_xpos"), batch.bind("ten_length")
        nv = model.nv
        self._rows, self._cols = np.repeat(np.arange(nv), model.M_rownnz), model.M_colind
        self.H = np.zeros((batch.nsim, nv, nv))
        self._root_b, self._root_a = model.body_rootid[ix.body_grasp], model.body_rootid[ix.body_ee_a]

    def update(self) -> "BatchTerms":
        ix = self.ix
        self.H[:, self._rows, self._cols] = self._M
        self.H[:, self._cols, self._rows] = self._M
        b, a = ix.dof_b, ix.dof_a
        self.H_b, self.H_a = self.H[:, b, b], self.H[:, a, a]
        self.C_b, self.C_a = self.bias[:, b], self.bias[:, a]
        self.qd_b, self.qd_a = self.qvel[:, b], self.qvel[:, a]
        p_a, p_g = self.site[:, ix.site_ee_a], self.site[:, ix.site_grasp]
        c_b, c_a = self._com[:, self._root_b], self._com[:, self._root_a]
        self.J_g, self.Jd_g = planar_jacobians(self._cdof[:, b], self._cdof_dot[:, b], p_g, c_b,
                                               _point_velocity(self._cvel[:, ix.body_grasp], p_g, c_b))
        self.J_a, self.Jd_a = planar_jacobians(self._cdof[:, a], self._cdof_dot[:, a], p_a, c_a,
                                               _point_velocity(self._cvel[:, ix.body_ee_a], p_a, c_a))
        F = np.empty((len(self.kpp), 3))
        F[:, :2] = self.kpp[:, :2] * (p_a[:, :2] - p_g[:, :2])
        F[:, 2] = self.kpp[:, 2] * (self._ten[:, ix.tendon_phi] - self.rest_phi)
        self.F = F
        self.Fd = self.kpp * ((self.J_a @ self.qd_a[..., None])[..., 0] - (self.J_g @ self.qd_b[..., None])[..., 0])
        return self
