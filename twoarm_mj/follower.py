"""Follower (arm a): direct force control, Eqs. 11-17 (notes/control-laws.md).

With ``v = -K_df F' - K_pf F`` and a feed-forward acceleration ``a_ff`` (Eq. 16 as intended):

    tau_a = H_a J_a^-1 (K_pp^-1 v + a_ff - J_a' q_a') + J_a^T F + C_a
    =>  F'' + K_df F' + K_pf F = K_pp (a_ff - x_g'')           (exact model, no disturbance)

``paper``:     a_ff = J_g H_b*^-1 J_g^T F, the grasp-point acceleration due to F only; the
               leader's commanded motion drives the force loop (the coupling of Eq. 17):
               F'' + K_df F' + K_pf F = -K_pp (J_g u_b + J_g' q_b').
``decoupled``: a_ff = J_g (u_b + H_b*^-1 J_g^T F) + J_g' q_b', the whole predicted grasp-point
               acceleration; then F'' + K_df F' + K_pf F = 0 axis by axis.

Every function takes arrays with any leading batch shape ``...``; gains are diagonals.
"""

from __future__ import annotations

import numpy as np

from twoarm_mj.config import Law

__all__ = ["feedforward", "follower_torque"]


def _mv(A, x):
    return (A @ x[..., None])[..., 0]


def _solve(A, b):
    if A.ndim == 2:  # one 3x3 system: closed form, without np.linalg's per-call overhead
        return solve3(A, b)
    return np.linalg.solve(A, b[..., None])[..., 0]


def det3(A) -> float:
    """Determinant of one 3x3 matrix, in closed form."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def solve3(A, y):
    """x with A x = y for one 3x3 A, by the adjugate; LinAlgError if A is singular."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    y0, y1, y2 = y.tolist()
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or det != det:
        raise np.linalg.LinAlgError("singular matrix")
    x0 = (c00 * y0 + (c * h - b * i) * y1 + (b * f - c * e) * y2) / det
    x1 = (c01 * y0 + (a * i - c * g) * y1 + (c * d - a * f) * y2) / det
    x2 = (c02 * y0 + (b * g - a * h) * y1 + (a * e - b * d) * y2) / det
    return np.array([x0, x1, x2])


def feedforward(law: Law, reaction, J_g, Jd_g, u_b, qd_b):
    """Feed-forward acceleration a_ff of the grasp point for the chosen law.

    Args:
        law: ``Law.PAPER`` or ``Law.DECOUPLED``.
        reaction: (..., 3) H_b*^-1 J_g^T F, the leader's joint acceleration due to F (the
            right-hand side of Eq. 10; :func:`twoarm_mj.leader.reaction_acceleration`) [rad/s^2].
        J_g, Jd_g: (..., 3, 3) grasp-point Jacobian w.r.t. q_b and its time derivative.
        u_b: (..., 3) the leader's commanded acceleration (Eq. 8) [rad/s^2].
        qd_b: (..., 3) leader joint velocities [rad/s].

    Returns:
        a_ff (..., 3) [m/s^2, m/s^2, rad/s^2].
    """
    if law is Law.PAPER:
        return _mv(J_g, reaction)
    if law is Law.DECOUPLED:
        return _mv(J_g, u_b + reaction) + _mv(Jd_g, qd_b)
    raise ValueError(f"law must be one of {[m.value for m in Law]}, got {law!r}")


def follower_torque(H_a, C_a, J_a, Jd_a, qd_a, F, F_dot, a_ff, kpp, kp, kd):
    """Direct force law tau_a of Eq. 16.

    Args:
        H_a: (..., 3, 3) follower inertia [kg m^2].  C_a: (..., 3) its bias forces [N m].
        J_a, Jd_a: (..., 3, 3) end-point Jacobian and its time derivative.
        qd_a: (..., 3) follower joint velocities [rad/s].
        F, F_dot: (..., 3) sensor reading and its rate [N, N, N m] and per second.
        a_ff: (..., 3) feed-forward acceleration from :func:`feedforward`.
        kpp: (..., 3) gripper stiffness diag(K_pp) [N/m, N/m, N m/rad].
        kp, kd: (..., 3) diagonals of K_pf [1/s^2] and K_df [1/s].

    Returns:
        tau_a (..., 3) [N m].
    """
    v = -kd * F_dot - kp * F
    x_acc = v / kpp + a_ff - _mv(Jd_a, qd_a)  # desired end-point acceleration x_a''
    return _mv(H_a, _solve(J_a, x_acc)) + _mv(np.swapaxes(J_a, -1, -2), F) + C_a
