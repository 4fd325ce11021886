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

:func:`gain_constants` needs only the gains; :func:`assess` adds what a run did. X mixes
radians and newtons, as in the paper, so the numbers are reported as they are.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from twoarm_mj.model.disturbance import Kind
from twoarm_mj.analysis.error_system import ErrorSystem

__all__ = ["GainConstants", "gain_constants", "lyapunov", "estimate_lambda_2", "Along", "Stability", "assess",
           "conclude", "NOISE_FLOOR", "TAIL"]

NOISE_FLOOR = 1e-6  # rows with ||X|| + ||Y|| below this fraction of its peak are left out of lambda_2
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


def gain_constants(C, G) -> GainConstants:
    """Constants of Section 5 for diagonal gains.

    Args:
        C: (6,) diag(K_db, K_df) [1/s].  G: (6,) diag(K_pb, K_pf) [1/s^2].
    """
    C, G = np.asarray(C, float), np.asarray(G, float)
    lc, lmc, lg = float(C.min()), float(C.max()), float(G.min())
    l3 = max(2.0, lmc)
    eig = np.linalg.eigvalsh(_p_matrix(C, G))
    return GainConstants(lc, lmc, lg, l3, 0.5 * min(lg, 1.0) * lc / l3, 0.5 * float(eig[0]), 0.5 * float(eig[-1]))


def lyapunov(X: np.ndarray, Y: np.ndarray, C: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """V(t) of Eq. 21 and ||z(t)|| along a run, each (N,), for X, Y (N, 6) and gains C, G (6,)."""
    z = np.hstack([X, Y])
    V = 0.5 * np.einsum("ni,ij,nj->n", z, _p_matrix(C, G), z)
    return V, np.linalg.norm(z, axis=1)


def estimate_lambda_2(es: ErrorSystem) -> float:
    """Smallest lambda_2 with ||Q - Q(t,0,0)|| <= lambda_2 (||X|| + ||Y||) on the trace's rows.

    Rows where ||X|| + ||Y|| is below NOISE_FLOOR of its peak are left out: there both sides are
    rounding noise and their ratio says nothing about the coupling.
    """
    acc = Along(peak=float((np.linalg.norm(es.X, axis=1) + np.linalg.norm(es.Y, axis=1)).max(initial=0.0)))
    acc.add(es, 0, len(es.time), es.time[1] - es.time[0] if len(es.time) > 1 else 0.0)
    return acc.lambda_2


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


@dataclass(frozen=True)
class Stability:
    """The ``stability`` section of summary.json: the test, its prediction and what happened."""

    lambda_c: float
    lambda_mc: float
    lambda_g: float
    lambda_3: float
    Lambda_2: float
    lambda_2: float
    condition_holds: bool
    disturbance: str  # none | finite_energy | persistent
    q0_energy: float  # int ||Q(t,0,0)||^2 dt over the run
    q0_max: float  # max ||Q(t,0,0)||
    theorem: int  # 1 (finite energy) or 2 (persistent)
    predicted: str
    ultimate_bound: float | None  # sqrt(alpha_2/alpha_1) r, Theorem 2 with the condition only
    alpha_1: float
    alpha_2: float
    lambda_5: float | None
    observed: str  # the run's verdict: converged | bounded | diverged
    z_initial: float
    z_final: float
    z_tail_max: float  # max ||z|| over the last TAIL of the run
    V_initial: float
    V_final: float
    agrees: bool | None  # the prediction held; None when the condition fails (no prediction)

    def to_dict(self) -> dict:
        return asdict(self)


def assess(es: ErrorSystem, kind: Kind, verdict: str, timestep: float) -> Stability:
    """Apply Theorems 1 and 2 to a whole reconstructed run and compare with what it did."""
    acc = Along(peak=float((np.linalg.norm(es.X, axis=1) + np.linalg.norm(es.Y, axis=1)).max(initial=0.0)))
    acc.add(es, 0, len(es.time), timestep)
    return conclude(gain_constants(es.C, es.G), acc, kind, verdict)


def conclude(k: GainConstants, acc: Along, kind: Kind, verdict: str) -> Stability:
    """The test (lambda_2 against Lambda_2), the theorem's prediction, and whether the run kept it."""
    lam2 = acc.lambda_2
    holds = lam2 < k.Lambda_2
    theorem = 2 if kind is Kind.PERSISTENT else 1
    lam5 = 0.5 * min(k.lambda_c * k.lambda_g - 2 * lam2 * k.lambda_3, k.lambda_c - 2 * lam2 * k.lambda_3)
    bound, agrees = None, None
    if not holds:
        predicted = "none (the condition fails; it is sufficient, not necessary)"
    elif verdict == "interrupted":
        predicted = f"{'X, Y -> 0' if theorem == 1 else 'a bound'} (Theorem {theorem}); not checked, the run was cut short"
    elif theorem == 1:
        predicted = "X, Y -> 0 (Theorem 1)"
        agrees = verdict == "converged"
    else:
        r = k.lambda_3 * acc.q0_max / (math.sqrt(2) * lam5)
        bound = math.sqrt(k.alpha_2 / k.alpha_1) * r
        predicted = f"ultimately ||z|| <= {bound:.4g} (Theorem 2)"
        agrees = verdict != "diverged" and acc.z_tail_max <= bound
    return Stability(
        lambda_c=k.lambda_c, lambda_mc=k.lambda_mc, lambda_g=k.lambda_g, lambda_3=k.lambda_3,
        Lambda_2=k.Lambda_2, lambda_2=lam2, condition_holds=bool(holds), disturbance=kind.value,
        q0_energy=acc.q0_energy, q0_max=acc.q0_max, theorem=theorem, predicted=predicted, ultimate_bound=bound,
        alpha_1=k.alpha_1, alpha_2=k.alpha_2, lambda_5=lam5 if holds else None, observed=verdict,
        z_initial=acc.z_initial, z_final=acc.z_final, z_tail_max=acc.z_tail_max,
        V_initial=acc.V_initial, V_final=acc.V_final, agrees=agrees,
    )
