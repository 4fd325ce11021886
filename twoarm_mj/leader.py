"""Leader (arm b): computed-torque position control, Eqs. 8-10 (notes/control-laws.md).

    tau_b = H_b* u_b + C_b*,   u_b = q_d'' - K_db E' - K_pb E,   E = q_b - q_d          (Eq. 8)
    =>  E'' + K_db E' + K_pb E = H_b*^-1 J_g^T F                                     (Eq. 10)

The disturbance D_b(t) of Eq. 8 enters as an extra torque added by the caller.
Every function takes arrays with any leading batch shape ``...``; gains are diagonals.
"""

from __future__ import annotations

import numpy as np

__all__ = ["leader_acceleration", "leader_torque", "reaction_acceleration"]


def leader_acceleration(e, e_dot, qdd_des, kp, kd):
    """Commanded joint acceleration u_b of Eq. 8.

    Args:
        e: (..., 3) joint error E = q_b - q_d [rad].
        e_dot: (..., 3) its rate E' [rad/s].
        qdd_des: (..., 3) desired joint acceleration q_d'' [rad/s^2].
        kp: (..., 3) diagonal of K_pb [1/s^2].
        kd: (..., 3) diagonal of K_db [1/s].

    Returns:
        u_b (..., 3) [rad/s^2].
    """
    return qdd_des - kd * e_dot - kp * e


def leader_torque(H_b, C_b, u_b):
    """Computed torque tau_b = H_b* u_b + C_b* of Eq. 8.

    Args:
        H_b: (..., 3, 3) leader inertia including the object, H_b* [kg m^2].
        C_b: (..., 3) leader bias forces C_b* (Coriolis, centrifugal, gravity) [N m].
        u_b: (..., 3) commanded acceleration from :func:`leader_acceleration` [rad/s^2].

    Returns:
        tau_b (..., 3) [N m].
    """
    return (H_b @ u_b[..., None])[..., 0] + C_b


def reaction_acceleration(H_b, J_g, F):
    """H_b*^-1 J_g^T F, the leader's joint acceleration caused by the force (Eq. 10's right side).

    Args:
        H_b: (..., 3, 3) H_b* [kg m^2].  J_g: (..., 3, 3) grasp-point Jacobian.
        F: (..., 3) sensor reading [N, N, N m].

    Returns:
        (..., 3) [rad/s^2]. A single run gets the same from MuJoCo's factorised mass matrix
        (``mj_solveM`` in :class:`twoarm_mj.dynamics.Terms`).
    """
    rhs = (np.swapaxes(J_g, -1, -2) @ F[..., None])
    return np.linalg.solve(H_b, rhs)[..., 0]
