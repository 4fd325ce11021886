"""The Lyapunov test of Section 5 (Eqs. 19-35, with the signs of docs/control-laws.md).

    V = 1/2 z^T P z,  z = [X; Y],  P = [[C^2 + 2G, C], [C, 2I]]                     (Eq. 21)
    lambda_c = min eig C, lambda_mc = max eig C, lambda_g = min eig G, lambda_3 = max(2, lambda_mc)
    Lambda_2 = 1/2 min(lambda_g, 1) lambda_c / lambda_3
    lambda_2: smallest constant with ||Q - Q(t,0,0)|| <= lambda_2 (||X|| + ||Y||)      (Eq. 19)
    condition: lambda_2 < Lambda_2 (sufficient, not necessary)
    lambda_5 = 1/2 min(lambda_c lambda_g - 2 lambda_2 lambda_3, lambda_c - 2 lambda_2 lambda_3)
    alpha_1 = 1/2 min eig P, alpha_2 = 1/2 max eig P                                  (Eq. 29)
    Theorem 1 (finite-energy Q(t,0,0)): condition => X, Y -> 0.
    Theorem 2 (||Q(t,0,0)|| <= Q_max): condition => ultimately ||z|| <= sqrt(alpha_2/alpha_1) r,
        r = lambda_3 Q_max / (sqrt(2) lambda_5)                                        (Eq. 35)

:func:`gain_constants` needs only the gains; :class:`Along` measures a run against them, for
diagnostics only: the ratio it sees along one run is a lower bound on lambda_2, never a
certificate (:mod:`~twoarm_mj.analysis.paper_test` estimates lambda_2 over a region). X mixes
radians and newtons, as in the paper; :mod:`~twoarm_mj.analysis.paper_test` weighs the units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.error_system import ErrorSystem

__all__ = ["GainConstants", "gain_constants", "threshold", "ball_radius", "lyapunov", "Along", "NOISE_FLOOR", "TAIL"]

NOISE_FLOOR = 1e-6  # rows with ||X|| + ||Y|| below this fraction of its peak: left out of the along-run ratio
TAIL = 0.2  # "ultimately": the last 20 % of the run


@dataclass(frozen=True)
class GainConstants:
    """The constants of the test that depend on the gains alone."""

    lambda_c: float
    lambda_mc: float
    lambda_g: float
    lambda_3: float
    Lambda_2: float
    alpha_1: float
    alpha_2: float


def _p_matrix(C: np.ndarray, G: np.ndarray) -> np.ndarray:
    n = len(C)
    Cm = np.diag(C)
    return np.block([[Cm @ Cm + 2 * np.diag(G), Cm], [Cm, 2 * np.eye(n)]])


def threshold(C, G, tau=1.0):
    """Lambda_2 = 1/2 min(lambda_g, 1) lambda_c / lambda_3 for the gains C, G measured in time
    units of tau [s] (C~ = tau C, G~ = tau^2 G); tau may be an array."""
    C, G, tau = np.asarray(C, float), np.asarray(G, float), np.asarray(tau, float)
    lc, lmc, lg = tau * C.min(), tau * C.max(), tau**2 * G.min()
    return 0.5 * np.minimum(lg, 1.0) * lc / np.maximum(2.0, lmc)


def ball_radius(k: "GainConstants", lambda_2: float, q0_max: float) -> float:
    """Eq. 35: r = lambda_3 Q_max / (sqrt(2) lambda_5), outside which V' < 0 (inf unless
    lambda_5 = 1/2 min(lambda_c lambda_g - 2 lambda_2 lambda_3, lambda_c - 2 lambda_2 lambda_3) > 0)."""
    lam5 = 0.5 * min(k.lambda_c * k.lambda_g - 2 * lambda_2 * k.lambda_3, k.lambda_c - 2 * lambda_2 * k.lambda_3)
    return k.lambda_3 * q0_max / (np.sqrt(2.0) * lam5) if lam5 > 0 else float("inf")


def gain_extremes(C, G) -> tuple[float, float, float, float]:
    """(lambda_c, lambda_mc, lambda_g, lambda_3) of diagonal gains: min and max of C, min of G,
    max(2, lambda_mc) (the part of :func:`gain_constants` a sweep row carries, without P's eigenvalues)."""
    lc, lmc, lg = float(min(C)), float(max(C)), float(min(G))
    return lc, lmc, lg, max(2.0, lmc)


def gain_constants(C, G) -> GainConstants:
    """Constants of Section 5 for diagonal gains.

    Args:
        C: (6,) diag(K_db, K_df) [1/s].  G: (6,) diag(K_pb, K_pf) [1/s^2].
    """
    C, G = np.asarray(C, float), np.asarray(G, float)
    lc, lmc, lg, l3 = gain_extremes(C, G)
    eig = np.linalg.eigvalsh(_p_matrix(C, G))
    return GainConstants(lc, lmc, lg, l3, float(threshold(C, G)), 0.5 * float(eig[0]), 0.5 * float(eig[-1]))


def lyapunov(X: np.ndarray, Y: np.ndarray, C: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """V(t) of Eq. 21 and ||z(t)|| along a run, each (N,), for X, Y (N, 6) and gains C, G (6,)."""
    z = np.hstack([X, Y])
    V = 0.5 * np.einsum("ni,ij,nj->n", z, _p_matrix(C, G), z)
    return V, np.linalg.norm(z, axis=1)


class Along:
    """What the test needs of a run, accumulated chunk by chunk of its error system: the
    along-run lambda_2, the energy and peak of ||Q(t,0,0)||, and V, ||z|| at the start, the end
    and over the last TAIL of the run.

    Args:
        peak: the run's largest ||X|| + ||Y|| (for the noise floor of lambda_2).
    """

    def __init__(self, peak: float):
        self.peak, self.lambda_2 = peak, 0.0
        self.q0_max = self.q0_energy = 0.0
        self.z_initial = self.V_initial = self.z_final = self.V_final = float("nan")
        self.z_tail_max = 0.0

    def add(self, es: ErrorSystem, k0: int, n: int, timestep: float) -> tuple[np.ndarray, np.ndarray]:
        """Take the chunk of rows k0.. of a run of n rows; returns its V and ||z|| (rows,)."""
        scale = np.linalg.norm(es.X, axis=1) + np.linalg.norm(es.Y, axis=1)
        keep = scale > NOISE_FLOOR * self.peak
        if keep.any():
            ratio = np.linalg.norm(es.Q - es.Q0, axis=1)[keep] / scale[keep]
            self.lambda_2 = max(self.lambda_2, float(ratio.max()))
        q0 = np.linalg.norm(es.Q0, axis=1)
        self.q0_max = max(self.q0_max, float(q0.max(initial=0.0)))
        self.q0_energy += float(np.sum(q0**2) * timestep)
        V, z = lyapunov(es.X, es.Y, es.C, es.G)
        if k0 == 0 and len(z):
            self.z_initial, self.V_initial = float(z[0]), float(V[0])
        if len(z):
            self.z_final, self.V_final = float(z[-1]), float(V[-1])
        tail = z[max(0, int((1 - TAIL) * n) - k0 if n > 1 else 0):]
        self.z_tail_max = max(self.z_tail_max, float(tail.max(initial=0.0)))
        return V, z

    def to_dict(self) -> dict:
        """The ``along_run`` section of a stability report (diagnostics: nothing is certified from it)."""
        return {"lambda_2_along_run": self.lambda_2, "q0_energy": self.q0_energy, "q0_max": self.q0_max,
                "z_initial": self.z_initial, "z_final": self.z_final, "z_tail_max": self.z_tail_max,
                "V_initial": self.V_initial, "V_final": self.V_final}
