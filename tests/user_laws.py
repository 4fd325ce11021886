"""Laws of a researcher's own that go wrong in each way the loop must report (tests/test_custom_laws.py)."""

import numpy as np


class NoTorque:
    def step(self, s):
        return np.zeros(3)


class WrongShape:
    def torque(self, s):
        return np.zeros(2)


class NonFiniteAfter:
    def __init__(self, t=0.05):
        self.t = t

    def torque(self, s):
        return s.C_a + (np.nan if s.t >= self.t else 0.0) + s.J_a.T @ s.F


class Raises:
    def torque(self, s):
        if s.k == 10:
            raise ZeroDivisionError("a bug in my law")
        return s.C_a + s.J_a.T @ s.F


class Strict:
    def __init__(self, gain):
        if gain <= 0:
            raise ValueError("gain must be > 0")
        self.gain = gain

    def torque(self, s):
        return s.C_a + s.J_a.T @ s.F - self.gain * s.J_a.T @ s.F_dot / s.kpp


class CountingLeader:
    """The built-in leader's law, counting its resets (state that must start afresh every run)."""

    resets = 0

    def __init__(self):
        self.steps = 0

    def reset(self, run):
        CountingLeader.resets += 1
        self.steps = 0

    def torque(self, s):
        self.steps += 1
        u = s.qdd_des - 60.0 * s.E_dot - 900.0 * s.E
        return s.H_b @ u + s.C_b


class MyDecoupled:
    """The built-in decoupled follower wrapped as a law of one's own (stateless: no reset)."""

    def __init__(self, kp, kd):
        from twoarm_mj.laws.direct_force import DirectForce

        self.law = DirectForce(kp, kd, "decoupled")

    def torque(self, s):
        return self.law.torque(s)
