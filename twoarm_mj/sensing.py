"""What the controllers see and what the actuators do: the force sensor and torque limits.

- The sensor reads F = K_pp (x_a - x_g) (Eq. 13) from the plant, plus a constant bias and
  seeded white Gaussian noise (``sensing``). F' is the controller's own estimate,
  K_pp (J_a q_a' - J_g q_b'), from the measured joint velocities and its model.
- An optional first-order filter smooths both: y += alpha (u - y), alpha = 1 - exp(-T/tau) for
  the control period T, started at the first reading.
- Torque limits (``actuation``) clip each commanded joint torque to +-limit; the number of
  joints saturated at each control step is traced (``sat_leader``, ``sat_follower``).

Everything is off by default, and then costs nothing in the loop.
"""

from __future__ import annotations

import math

import numpy as np

from twoarm_mj.config import Config

__all__ = ["ForceSensor", "TorqueLimits"]


class ForceSensor:
    """Bias, noise and filter of the force reading and its rate, for ``steps`` control steps."""

    def __init__(self, cfg: Config, steps: int):
        s = cfg.sensing
        self.bias = np.asarray(s.force_bias, float)
        sigma = np.asarray(s.force_noise, float)
        self.noise = None
        if sigma.any():
            rng = np.random.default_rng(np.random.SeedSequence([s.seed, 101]))
            self.noise = rng.standard_normal((steps, 3)) * sigma
        self.alpha = 1.0 - math.exp(-cfg.sim.period / s.filter_tau) if s.filter_tau > 0 else None
        self.active = bool(self.bias.any()) or self.noise is not None or self.alpha is not None
        self._f = self._fd = None

    def read(self, k: int, F: np.ndarray, Fd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, F') as the controller gets them at control step k."""
        F = F + self.bias
        if self.noise is not None:
            F = F + self.noise[k]
        if self.alpha is None:
            return F, Fd
        if self._f is None:
            self._f, self._fd = F.copy(), Fd.copy()
        else:
            self._f += self.alpha * (F - self._f)
            self._fd += self.alpha * (Fd - self._fd)
        return self._f.copy(), self._fd.copy()


class TorqueLimits:
    """Clips commanded torques; counts saturated joints."""

    def __init__(self, cfg: Config):
        a = cfg.actuation
        self.leader = None if a.leader_torque_limit is None else np.asarray(a.leader_torque_limit, float)
        self.follower = None if a.follower_torque_limit is None else np.asarray(a.follower_torque_limit, float)
        self.active = self.leader is not None or self.follower is not None

    @staticmethod
    def _clip(tau: np.ndarray, limit: np.ndarray | None) -> tuple[np.ndarray, int]:
        if limit is None:
            return tau, 0
        clipped = np.clip(tau, -limit, limit)
        return clipped, int(np.count_nonzero(clipped != tau))

    def apply(self, tau_b: np.ndarray, tau_a: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
        """(tau_b, tau_a) within the limits, and how many joints of each arm were clipped."""
        tau_b, n_b = self._clip(tau_b, self.leader)
        tau_a, n_a = self._clip(tau_a, self.follower)
        return tau_b, tau_a, n_b, n_a
