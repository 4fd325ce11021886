"""An impedance-type follower: its end point held to the grasp point by a spring and a damper.

The gripper's deflection is x_a - x_g = K_pp^-1 F (Eq. 13). Instead of shaping the force's
dynamics (Eq. 16), this law renders a task-space spring K and damper D on that deflection and
compensates the follower's bias forces and the gripper's load:

    tau_a = J_a^T (F - K K_pp^-1 F - D K_pp^-1 F') + C_a

Run it: ``twoarm-mj run examples/impedance_follower.yaml`` (from the repository's root).
"""

import numpy as np


class ImpedanceFollower:
    def __init__(self, stiffness=(1000.0, 1000.0, 100.0), damping=(150.0, 150.0, 15.0)):
        self.K = np.asarray(stiffness, float)  # [N/m, N/m, N m/rad]
        self.D = np.asarray(damping, float)  # [N s/m, N s/m, N m s/rad]

    def torque(self, s):
        deflection, rate = s.F / s.kpp, s.F_dot / s.kpp  # x_a - x_g and its rate
        wrench = s.F - self.K * deflection - self.D * rate
        return s.J_a.T @ wrench + s.C_a
