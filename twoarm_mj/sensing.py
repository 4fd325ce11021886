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

__all__ = ["ForceSensor", "TorqueLimits", "BatchSensor", "BatchTorqueLimits", "filter_alpha", "NOISE_WINDOW"]

NOISE_WINDOW = 500  # control steps of sensor noise a batch draws at a time


def filter_alpha(cfg: Config) -> float | None:
    """The filter's alpha = 1 - exp(-T/tau) for the control period T, or None without a filter."""
    tau = cfg.sensing.filter_tau
    return 1.0 - math.exp(-cfg.sim.period / tau) if tau > 0 else None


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
        self.alpha = filter_alpha(cfg)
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


class BatchSensor:
    """:class:`ForceSensor` for n points at once, drawing the same noise as each single run.

    The noise is drawn window by window from each point's own generator, which yields the
    same numbers as the single run's draw of all steps at once.
    """

    def __init__(self, configs, steps: int):
        self.bias = np.array([c.sensing.force_bias for c in configs], float)
        self.sigma = np.array([c.sensing.force_noise for c in configs], float)
        self._rngs = [np.random.default_rng(np.random.SeedSequence([c.sensing.seed, 101])) if s.any() else None
                      for c, s in zip(configs, self.sigma)]
        self.alpha = np.array([np.nan if (a := filter_alpha(c)) is None else a for c in configs])
        self.filtered = ~np.isnan(self.alpha)
        self.active = bool(self.bias.any() or self.sigma.any() or self.filtered.any())
        self._noise = np.zeros((len(configs), 0, 3))
        self._k0 = 0
        self._f = self._fd = None

    def noise_window(self) -> np.ndarray:
        """Each point's noise for the next NOISE_WINDOW control steps, (n, NOISE_WINDOW, 3)."""
        return np.stack([np.zeros((NOISE_WINDOW, 3)) if rng is None else rng.standard_normal((NOISE_WINDOW, 3)) * s
                         for rng, s in zip(self._rngs, self.sigma)])

    def _noise_at(self, k: int) -> np.ndarray:
        if k - self._k0 >= self._noise.shape[1]:
            self._k0, self._noise = k, self.noise_window()
        return self._noise[:, k - self._k0]

    def read(self, k: int, F: np.ndarray, Fd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, F') as each point's controllers get them at control step k (k = 0, 1, ... in order)."""
        F = F + self.bias + self._noise_at(k)
        if not self.filtered.any():
            return F, Fd
        if self._f is None:
            self._f, self._fd = F.copy(), Fd.copy()
        else:
            a = np.where(self.filtered, self.alpha, 0.0)[:, None]
            self._f = np.where(self.filtered[:, None], self._f + a * (F - self._f), F)
            self._fd = np.where(self.filtered[:, None], self._fd + a * (Fd - self._fd), Fd)
        return (np.where(self.filtered[:, None], self._f, F), np.where(self.filtered[:, None], self._fd, Fd))


class BatchTorqueLimits:
    """:class:`TorqueLimits` for n points at once (no limit is an infinite one)."""

    def __init__(self, configs):
        def limits(attr):
            return np.array([np.inf * np.ones(3) if getattr(c.actuation, attr) is None
                             else getattr(c.actuation, attr) for c in configs], float)

        self.leader, self.follower = limits("leader_torque_limit"), limits("follower_torque_limit")
        self.active = bool(np.isfinite(self.leader).any() or np.isfinite(self.follower).any())

    def apply(self, tau_b: np.ndarray, tau_a: np.ndarray):
        """Clipped torques and the number of clipped joints of each point, per arm."""
        cb, ca = np.clip(tau_b, -self.leader, self.leader), np.clip(tau_a, -self.follower, self.follower)
        return cb, ca, np.count_nonzero(cb != tau_b, axis=1), np.count_nonzero(ca != tau_a, axis=1)
