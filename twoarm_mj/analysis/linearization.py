"""The error system linearised along the desired motion, and the sizes the certificates need.

    z = [X; Y],  z' = M(t) z + Q(t, 0, 0) + r(t, z),
    M(t) = [[0, I], [-G + A_X(t), -C + A_Y(t)]],  A(t) = [A_X, A_Y] = dQ/dz at z = 0

A(t) is taken by central finite differences of :class:`~twoarm_mj.analysis.coupling.Coupling`
(so it works for any law) at the times of :func:`time_grid`: every ``grid`` seconds of the
move, and every ``rest_grid`` seconds after it, both ends included. :func:`remainder` samples
the remainder r = Q - Q(t,0,0) - A z (the nonlinear part and the disturbances' own state
dependence) on spheres around the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.coupling import Coupling

__all__ = ["Linearization", "time_grid", "linearize", "remainder", "disturbance_gain", "midpoints", "STEP"]

STEP = np.array([1e-6] * 3 + [1e-5] * 3 + [1e-5] * 3 + [1e-4] * 3)  # [rad, N, rad/s, N/s]: E, F, E', F'


REST_SAMPLES = 20  # at most this many samples of the rest, where q_d is constant


def time_grid(cfg, *, grid: float = 0.1, rest_grid: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] to linearise at, and the smooth piece of M(t) each lies on: the move every
    ``grid`` s, up to its end's left limit (q_d'' jumps there), then the rest every ``rest_grid``
    s, or REST_SAMPLES times evenly where that is fewer (M is constant there; the disturbances
    are not, and :class:`~twoarm_mj.analysis.certificates.Forcing` takes their peak at every step)."""
    T, end = cfg.task.move_time, cfg.sim.duration
    rest_grid = max(rest_grid, (end - T) / REST_SAMPLES)
    if end <= T:
        move = np.linspace(0.0, end, max(2, int(np.ceil(end / grid)) + 1))
        if end == T:
            move[-1] = np.nextafter(T, 0.0)  # at T itself q_d is already at rest
        return move, np.zeros(len(move), int)
    move = np.linspace(0.0, T, max(2, int(np.ceil(T / grid)) + 1))
    move[-1] = np.nextafter(T, 0.0)  # the left limit at the end of the move
    rest = np.linspace(T, end, max(2, int(np.ceil((end - T) / rest_grid)) + 1))
    return np.concatenate([move, rest]), np.concatenate([np.zeros(len(move), int), np.ones(len(rest), int)])


@dataclass(frozen=True)
class Linearization:
    """A(t) (K, 6, 12) and Q(t, 0, 0) (K, 6) at ``times`` (K,); M(t) (K, 12, 12) the closed loop."""

    times: np.ndarray
    A: np.ndarray
    Q0: np.ndarray
    M: np.ndarray
    C: np.ndarray
    G: np.ndarray


def linearize(coupling: Coupling, times: np.ndarray, dist: np.ndarray | None = None) -> Linearization:
    """A(t) by central differences of Q at z = 0 (steps :data:`STEP`), under the coupling's own
    disturbance or the constant ``dist`` (6,); ValueError if the desired motion itself, or a
    state next to it, is not a state the arms can be in, or Q is not finite there."""
    K = len(times)
    z = np.zeros((K, 25, 12))
    for j in range(12):
        z[:, 1 + 2 * j, j], z[:, 2 + 2 * j, j] = STEP[j], -STEP[j]
    t = np.repeat(times, 25)
    flat = z.reshape(-1, 12)
    Q, valid = coupling(t, flat[:, :6], flat[:, 6:], dist)
    if not valid.all():
        raise ValueError(f"the desired motion leaves the arms' reach near t = {t[~valid][0]:.3g} s")
    if not np.isfinite(Q).all():
        bad = t[~np.isfinite(Q).all(axis=1)][0]
        raise ValueError(f"the coupling is not finite next to the desired motion near t = {bad:.3g} s "
                         "(a law's torque blows up there, or the scene's dynamics are degenerate)")
    Q = Q.reshape(K, 25, 6)
    A = np.stack([(Q[:, 1 + 2 * j] - Q[:, 2 + 2 * j]) / (2 * STEP[j]) for j in range(12)], axis=-1)
    C, G = coupling.C, coupling.G
    M = np.zeros((K, 12, 12))
    M[:, :6, 6:] = np.eye(6)
    M[:, 6:, :6] = -np.diag(G) + A[:, :, :6]
    M[:, 6:, 6:] = -np.diag(C) + A[:, :, 6:]
    return Linearization(times, A, Q[:, 0], M, C, G)


def remainder(coupling: Coupling, lin: Linearization, S: np.ndarray, Si: np.ndarray, radii: np.ndarray, *,
              directions: int = 48, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """max ||r~|| / ||z~|| over states on spheres ||z~|| = radius in balanced coordinates
    z~ = S z (``directions`` random directions at every linearisation time), one per radius,
    where r~ = S [0; Q - Q(t,0,0) - A z]; and the fraction of those states that exist (a state
    the follower cannot reach is outside the state space)."""
    rng = np.random.default_rng(seed)
    K = len(lin.times)
    ratio, seen = np.zeros(len(radii)), np.zeros(len(radii))
    t = np.repeat(lin.times, directions)
    for i, rho in enumerate(radii):
        u = rng.standard_normal((K * directions, 12))
        z = (rho * u / np.linalg.norm(u, axis=-1, keepdims=True)) @ Si.T
        Q, valid = coupling(t, z[:, :6], z[:, 6:])
        Q0 = np.repeat(lin.Q0, directions, axis=0)
        finite = np.isfinite(Q).all(axis=1) & np.isfinite(Q0).all(axis=1)  # inf: a torque out of all proportion
        Q, Q0 = np.where(finite[:, None], Q, 0.0), np.where(finite[:, None], Q0, 0.0)
        r = Q - np.einsum("kij,kj->ki", np.repeat(lin.A, directions, axis=0), z) - Q0
        r_t = np.concatenate([np.zeros_like(r), r], axis=1) @ S.T
        norms = np.where(finite, np.linalg.norm(r_t, axis=1), np.inf)[valid]
        ratio[i] = float(norms.max()) / rho if norms.size else np.inf
        seen[i] = float(valid.mean())
    return ratio, seen


def disturbance_gain(undisturbed: Coupling, lin: Linearization, peaks: np.ndarray, S: np.ndarray,
                     Si: np.ndarray) -> float:
    """A bound on how much the disturbances' effect varies with the state, as z -> 0, in balanced
    coordinates: Q = Q_u + B(q) D, and d(B D)/dz = sum_j D_j dB_j/dz, so its norm is at most
    sum_j max_t |D_j(t)| max_i ||S [0; dB_j/dz(t_i)] S^-1||, with dB_j/dz from the linearisation
    under a unit disturbance j and ``peaks`` (6,) = max_t |D_j(t)| over every control step."""
    total = 0.0
    for j in np.flatnonzero(peaks):
        unit = np.zeros(6)
        unit[j] = 1.0
        dA = linearize(undisturbed, lin.times, unit).A - lin.A
        blk = np.zeros((len(lin.times), 12, 12))
        blk[:, 6:] = dA
        total += float(peaks[j]) * max(float(np.linalg.norm(S @ b @ Si, 2)) for b in blk)
    return total


def midpoints(times: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The midpoints between consecutive samples on the same smooth piece, and the index of each
    one's left sample."""
    left = np.flatnonzero(pieces[1:] == pieces[:-1])
    return (times[left] + times[left + 1]) / 2, left
