"""The paper's direct force law (Eq. 16) with integral action on the force.

    v = -K_df F' - K_pf F - K_if int F dt
    tau_a = H_a J_a^-1 (K_pp^-1 v + J_g H_b*^-1 J_g^T F - J_a' q_a') + J_a^T F + C_a

A constant disturbance on the follower leaves the paper's law a steady force offset
(F = K_pf^-1 K_pp J_a H_a^-1 D_a); the integral removes it. The integral is this law's own
state, started at zero by ``reset`` before every run.

Run it: ``twoarm-mj run examples/integral_force.yaml`` (from the repository's root).
"""

import numpy as np


class IntegralForce:
    def __init__(self, kp=900.0, kd=60.0, ki=2000.0):
        self.kp, self.kd, self.ki = (np.broadcast_to(np.asarray(g, float), 3) for g in (kp, kd, ki))

    def reset(self, run):
        self.integral = np.zeros(3)

    def torque(self, s):
        self.integral += s.F * s.period
        v = -self.kd * s.F_dot - self.kp * s.F - self.ki * self.integral
        a_ff = s.J_g @ s.solve_leader(s.J_g.T @ s.F)  # the grasp point's acceleration due to F
        x_acc = v / s.kpp + a_ff - s.J_a_dot @ s.qd_a
        return s.H_a @ np.linalg.solve(s.J_a, x_acc) + s.J_a.T @ s.F + s.C_a
