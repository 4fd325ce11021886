"""The leader's (arm b) built-in law: computed-torque position control, Eqs. 8-10.

    tau_b = H_b* u_b + C_b*,   u_b = q_d'' - K_db E' - K_pb E,   E = q_b - q_d          (Eq. 8)
    =>  E'' + K_db E' + K_pb E = H_b*^-1 J_g^T F                                     (Eq. 10)

The disturbance D_b(t) of Eq. 8 is added by the loop, outside the law (docs/control-laws.md).
"""

from __future__ import annotations

import numpy as np

from twoarm_mj.laws.protocol import Step

__all__ = ["ComputedTorque"]


class ComputedTorque:
    """``leader.law: computed_torque``.

    Args:
        kp: (3,) diagonal of K_pb [1/s^2].  kd: (3,) diagonal of K_db [1/s].
    """

    def __init__(self, kp, kd):
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)

    def torque(self, s: Step) -> np.ndarray:
        u_b = s.qdd_des - self.kd * s.E_dot - self.kp * s.E
        return s.H_b @ u_b + s.C_b
