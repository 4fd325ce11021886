"""The follower's (arm a) built-in laws: direct force control, Eqs. 11-17.

With ``v = -K_df F' - K_pf F`` and a feed-forward acceleration ``a_ff`` of the grasp point:

    tau_a = H_a J_a^-1 (K_pp^-1 v + a_ff - J_a' q_a') + J_a^T F + C_a               (Eq. 16)
    =>  F'' + K_df F' + K_pf F = K_pp (a_ff - x_g'')        (exact model, no disturbance)

``paper``:     a_ff = J_g H_b*^-1 J_g^T F, the grasp point's acceleration due to F alone; the
               leader's own commanded motion drives the force loop, the coupling of Eq. 17:
               F'' + K_df F' + K_pf F = -K_pp (J_g u_b + J_g' q_b').
``decoupled``: a_ff = J_g q_b''_pred + J_g' q_b', the whole predicted grasp-point acceleration,
               with q_b''_pred = H_b*^-1 (tau_b - C_b* + J_g^T F) the leader's acceleration under
               its own torque and the force (for computed torque, u_b + H_b*^-1 J_g^T F); then
               F'' + K_df F' + K_pf F = 0, axis by axis.

docs/control-laws.md derives both and the signs.
"""

from __future__ import annotations

import numpy as np

from twoarm_mj.laws.linalg import solve3
from twoarm_mj.laws.protocol import Step

__all__ = ["DirectForce", "FEEDFORWARDS"]


def paper_feedforward(s: Step) -> np.ndarray:
    """a_ff = J_g H_b*^-1 J_g^T F (Eq. 16)."""
    return s.J_g @ s.solve_leader(s.J_g.T @ s.F)


def decoupled_feedforward(s: Step) -> np.ndarray:
    """a_ff = J_g H_b*^-1 (tau_b - C_b* + J_g^T F) + J_g' q_b'."""
    return s.J_g @ s.solve_leader(s.tau_leader - s.C_b + s.J_g.T @ s.F) + s.J_g_dot @ s.qd_b


FEEDFORWARDS = {"paper": paper_feedforward, "decoupled": decoupled_feedforward}


class DirectForce:
    """``follower.law: paper`` or ``decoupled``.

    Args:
        kp: (3,) diagonal of K_pf [1/s^2].  kd: (3,) diagonal of K_df [1/s].
        feedforward: ``"paper"`` or ``"decoupled"``.
    """

    def __init__(self, kp, kd, feedforward: str):
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        self.feedforward = FEEDFORWARDS[feedforward]

    def torque(self, s: Step) -> np.ndarray:
        v = -self.kd * s.F_dot - self.kp * s.F
        x_acc = v / s.kpp + self.feedforward(s) - s.J_a_dot @ s.qd_a  # the end point's desired x_a''
        return s.H_a @ solve3(s.J_a, x_acc) + s.J_a.T @ s.F + s.C_a
