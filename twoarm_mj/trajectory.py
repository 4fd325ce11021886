"""The leader's reference: a joint-space cubic (paper Section 4), evaluated for all steps at once."""

from __future__ import annotations

import numpy as np

__all__ = ["cubic"]


def cubic(q0, q1, move_time: float, t):
    """Cubic from q0 to q1 with zero end velocities, held at q1 after ``move_time``.

    Args:
        q0, q1: (3,) start and goal joints [rad].
        move_time: duration of the move [s], > 0.
        t: (N,) times [s].

    Returns:
        (q_d, qd_d, qdd_d), each (N, 3): position [rad], velocity [rad/s], acceleration [rad/s^2].
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    s = np.clip(np.asarray(t, float) / move_time, 0.0, 1.0)[:, None]
    moving = (np.asarray(t)[:, None] < move_time)
    dq = q1 - q0
    q = q0 + dq * (3 * s**2 - 2 * s**3)
    qd = np.where(moving, dq * (6 * s - 6 * s**2) / move_time, 0.0)
    qdd = np.where(moving, dq * (6 - 12 * s) / move_time**2, 0.0)
    return q, qd, qdd
