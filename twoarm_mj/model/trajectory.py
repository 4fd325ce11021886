"""The leader's reference: a joint-space cubic (paper Section 4), evaluated for all steps at once."""

from __future__ import annotations

import numpy as np

__all__ = ["cubic"]


def cubic(q0, q1, move_time: float, t):
    """Cubic from q0 to q1 with zero end velocities, held at q1 after ``move_time``.

    Args:
        q0, q1: (3,) start and goal joints [rad], or (N, 3), one pair per row of t.
        move_time: duration of the move [s], > 0; a scalar, or (N,) one per row.
        t: (N,) times [s].

    Returns:
        (q_d, qd_d, qdd_d), each (N, 3): position [rad], velocity [rad/s], acceleration [rad/s^2].
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    t = np.asarray(t, float)[..., None]
    T = np.asarray(move_time, float)[..., None] if np.ndim(move_time) else float(move_time)
    s = np.clip(t / T, 0.0, 1.0)
    moving = t < T
    dq = q1 - q0
    q = q0 + dq * (3 * s**2 - 2 * s**3)
    qd = np.where(moving, dq * (6 * s - 6 * s**2) / T, 0.0)
    qdd = np.where(moving, dq * (6 - 12 * s) / T**2, 0.0)
    return q, qd, qdd
