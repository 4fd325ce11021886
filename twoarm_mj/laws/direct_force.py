"""The follower's (arm a) built-in laws: direct force control, Eqs. 11-17.

With ``v = -K_df F' - K_pf F``, a feed-forward acceleration ``a_ff`` of the grasp point, and
``c`` the part of the end point's velocity-product acceleration J_a' q_a' the law cancels:

    tau_a = H_a J_a^-1 (K_pp^-1 v + a_ff - c) + J_a^T F + C_a                     (Eq. 16)

``paper`` (Eq. 16 as printed, with its signs corrected): a_ff = J_g H_b*^-1 J_g^T F, the grasp
               point's acceleration due to F alone, and c = J_a' J_a^-1 K_pp^-1 F', only the
               part of J_a' q_a' that comes from F' (q_a' = J_a^-1 (x_g' + K_pp^-1 F')). The rest,
               J_a' J_a^-1 J_g q_b', and the leader's own commanded motion drive the force loop,
               the coupling of Eq. 17:
               F'' + K_df F' + K_pf F = -K_pp (J_g u_b + J_g' q_b' - J_a' J_a^-1 J_g q_b').
``decoupled``: a_ff = J_g q_b''_pred + J_g' q_b', the whole predicted grasp-point acceleration,
               with q_b''_pred = H_b*^-1 (tau_b - C_b* + J_g^T F) the leader's acceleration under
               its own torque and the force (for computed torque, u_b + H_b*^-1 J_g^T F), and
               c = J_a' q_a', all of it; then F'' + K_df F' + K_pf F = 0, axis by axis.

docs/control-laws.md derives both and the signs.
"""

from __future__ import annotations

import numpy as np

from twoarm_mj.laws.linalg import solve3
from twoarm_mj.laws.protocol import Step

__all__ = ["DirectForce", "FEEDFORWARDS"]


def paper_feedforward(s: Step) -> np.ndarray:
    """a_ff - c = J_g H_b*^-1 J_g^T F - J_a' J_a^-1 K_pp^-1 F' (Eq. 16)."""
    return s.J_g @ s.solve_leader(s.J_g.T @ s.F) - s.J_a_dot @ solve3(s.J_a, s.F_dot / s.kpp)


def decoupled_feedforward(s: Step) -> np.ndarray:
    """a_ff - c = J_g H_b*^-1 (tau_b - C_b* + J_g^T F) + J_g' q_b' - J_a' q_a'."""
    return s.J_g @ s.solve_leader(s.tau_leader - s.C_b + s.J_g.T @ s.F) + s.J_g_dot @ s.qd_b - s.J_a_dot @ s.qd_a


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
        x_acc = v / s.kpp + self.feedforward(s)  # K_pp^-1 v + a_ff - c
        return s.H_a @ solve3(s.J_a, x_acc) + s.J_a.T @ s.F + s.C_a
