"""What the controllers read and what the actuators take: the force sensor and torque limits
(parameters in :class:`~twoarm_mj.loop.params.LoopParams`; ``loop.c`` has the same steps)."""

from __future__ import annotations

import numpy as np

__all__ = ["ForceSensor", "clip"]


class ForceSensor:
    """F + bias + noise and the controllers' F', through the first-order filter if any.

    Args:
        bias: (3,) [N, N, N m].  alpha: filter constant 1 - exp(-T / tau), None without a filter.
    """

    def __init__(self, bias: np.ndarray, alpha: float | None):
        self.bias, self.alpha = bias, alpha
        self._F = self._F_dot = None

    def read(self, F: np.ndarray, F_dot: np.ndarray, noise: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(F, F') as the controllers get them this step (new arrays)."""
        F = F + self.bias
        if noise is not None:
            F = F + noise
        if self.alpha is None:
            return F, F_dot.copy()
        if self._F is None:  # the filter starts at the first reading
            self._F, self._F_dot = F.copy(), F_dot.copy()
        else:
            self._F += self.alpha * (F - self._F)
            self._F_dot += self.alpha * (F_dot - self._F_dot)
        return self._F.copy(), self._F_dot.copy()


def clip(tau: np.ndarray, limit: np.ndarray) -> tuple[np.ndarray, int]:
    """tau within +-limit (inf: none), and how many joints were clipped (NaN counts as clipped)."""
    clipped = np.clip(tau, -limit, limit)
    return clipped, int(np.count_nonzero(clipped != tau))
