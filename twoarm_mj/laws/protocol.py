"""The protocol every control law implements: the built-in ones and a researcher's own.

A law is an object with one method, ``torque(step)``, returning the arm's joint torques
(3,) [N m], and optionally ``reset(run)``, called once before the first step of every run (a
law that keeps state, such as an integral, starts it there; the stability certificates, whose
state is the error system's alone, are not computed for a law with ``reset``). Each control step the loop calls
the leader's law and then the follower's with the same :class:`Step`; the follower also finds
the leader's torque of this step in ``step.tau_leader``.

Every quantity is the controllers' view: the terms come from the model the controllers believe
in (``controller_model``, or the plant's own), at the measured joint state; ``F`` and
``F_dot`` are the sensor's reading (with ``sensing``'s bias, noise and filter) and the
controllers' estimate of its rate, K_pp (J_a qd_a - J_g qd_b). Arrays are refreshed in place:
copy one to keep it past the call.

``examples/`` holds two complete laws of a researcher's own, with configs that run them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

__all__ = ["Law", "Step", "RunInfo"]


@dataclass(frozen=True)
class RunInfo:
    """What ``reset`` is given: the run's config, its control period [s] and step count."""

    config: Any
    period: float
    steps: int


class Step:
    """What a law is given at each control step (all arrays float64, refreshed in place).

    Attributes:
        k: control step index.  t: time [s].  period: control period T; torques are held for it [s].
        q_b, qd_b, q_a, qd_a: (3,) leader (arm b) and follower (arm a) joints [rad], [rad/s].
        q_des, qd_des, qdd_des: (3,) the leader's desired joint motion q_d(t) and its rates.
        E, E_dot: (3,) the leader's joint error q_b - q_d and its rate.
        H_b, C_b: (3, 3), (3,) leader inertia with the object, H_b*, and bias forces C_b* (Eq. 7).
        J_g, J_g_dot: (3, 3) grasp-point Jacobian w.r.t. q_b (rows x, y, phi) and its rate.
        H_a, C_a: (3, 3), (3,) follower inertia and bias forces (Eq. 1).
        J_a, J_a_dot: (3, 3) follower end-point Jacobian w.r.t. q_a and its rate.
        F, F_dot: (3,) force reading [N, N, N m] (Eq. 13) and its rate [per s].
        kpp: (3,) gripper stiffness diag(K_pp) [N/m, N/m, N m/rad].
        tau_leader: (3,) the leader's torque of this step (for the follower; NaN while the
            leader's law runs) [N m].
    """

    __slots__ = ("k", "t", "period", "q_b", "qd_b", "q_a", "qd_a", "q_des", "qd_des", "qdd_des", "E", "E_dot",
                 "H_b", "C_b", "J_g", "J_g_dot", "H_a", "C_a", "J_a", "J_a_dot", "F", "F_dot", "kpp", "tau_leader",
                 "_solve_leader", "_solve_follower")

    def __init__(self, solve_leader: Callable[[np.ndarray], np.ndarray],
                 solve_follower: Callable[[np.ndarray], np.ndarray]):
        self._solve_leader, self._solve_follower = solve_leader, solve_follower

    def solve_leader(self, y: np.ndarray) -> np.ndarray:
        """H_b*^-1 y (3,), with MuJoCo's factorisation of the mass matrix (``mj_solveM``)."""
        return self._solve_leader(y)

    def solve_follower(self, y: np.ndarray) -> np.ndarray:
        """H_a^-1 y (3,), with MuJoCo's factorisation of the mass matrix."""
        return self._solve_follower(y)


class Law(Protocol):
    """A control law: ``torque(step)`` (3,) [N m]; optionally ``reset(run: RunInfo)``."""

    def torque(self, step: Step) -> np.ndarray: ...
