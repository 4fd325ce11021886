"""The paper's test (Eqs. 19-35), made sound, in SI and in the units that favour it most.

Eq. 19 asks for lambda_2 with ||Q(t,X,Y) - Q(t,0,0)|| <= lambda_2 (||X|| + ||Y||) for every
state the argument covers and every t. The region here is the one the theorem's own argument
keeps the motion in: the sublevel set V(z) <= V(z0) of its Lyapunov function (Eq. 21) that holds
the initial error z0. lambda_2 is estimated over it by sampling (states uniform in the
ellipsoid, at every linearisation time) plus a local maximisation from the best samples, and
is never below the sup of the linearised ratio as z -> 0, max_t max(||A_X(t)||, ||A_Y(t)||);
where that linear bound alone already fails the test, no sampling is needed to say so.

**Units.** Measuring time in units of tau and force in units of phi is a change of
coordinates: X~ = D^-1 X, Y~ = tau D^-1 Y, D = diag(1, 1, 1, phi, phi, phi), C~ = tau C,
G~ = tau^2 G, Q~ = tau^2 D^-1 Q. The test's verdict depends on it (lambda_2 scales as tau^2 phi
in F's direction, Lambda_2 as tau^3 for small tau). :func:`paper_test` reports SI and the
(tau, phi) that minimise the linear bound's ratio lambda_2 / Lambda_2 over a log grid, and the
spectral-radius bound min_tau tau^2 max_t rho(A_X(t)) / Lambda_2(tau), which no choice of
phi can lower: when it is >= 1, no units certify.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from twoarm_mj.analysis.coupling import Coupling
from twoarm_mj.analysis.linearization import Linearization
from twoarm_mj.analysis.lyapunov import _p_matrix, threshold

__all__ = ["PaperTest", "paper_test"]

TAUS = np.logspace(-3, 1, 401)  # time units tried [s], 2.3 % apart
PHIS = np.logspace(-4, 4, 33)  # force units tried [N]


@dataclass(frozen=True)
class PaperTest:
    """lambda_2 and the test in SI and in the best units found (see the module docstring).

    Attributes:
        threshold: Lambda_2 in SI.  lambda_2: the estimate over the region in SI, and whether it
            is a sampled sup (``sampled``) or only the linear lower bound (``lower bound``, when
            that already fails the test).  linear_bound: the z -> 0 bound.  holds: lambda_2 < Lambda_2.
        region: the region, V(z) <= V(z0).  samples, valid: states sampled, fraction that exist.
        time_unit, force_unit: the best units [s], [N]; best_threshold, best_lambda_2,
            best_kind, best_holds: the test there.  no_units_bound: the spectral-radius bound
            on lambda_2 / Lambda_2 over every choice of units.  q0_max, best_q0_max: max
            ||Q(t, 0, 0)|| over every control step, in SI and in the best units (Theorem 2).
    """

    threshold: float
    lambda_2: float
    kind: str
    linear_bound: float
    holds: bool
    region: str
    samples: int
    valid: float
    time_unit: float
    force_unit: float
    best_threshold: float
    best_lambda_2: float
    best_kind: str
    best_holds: bool
    no_units_bound: float
    q0_max: float
    best_q0_max: float

    def to_dict(self) -> dict:
        return asdict(self)


def _sigma(A: np.ndarray) -> np.ndarray:
    return np.linalg.norm(A, 2, axis=(-2, -1))


def _scaled(lin: Linearization, phi: float) -> tuple[float, float]:
    """max_t ||D^-1 A_X D||, max_t ||D^-1 A_Y D|| for the force unit phi."""
    d = np.array([1.0] * 3 + [phi] * 3)
    A = lin.A / d[None, :, None]
    return float(_sigma(A[:, :, :6] * d[None, None, :]).max()), float(_sigma(A[:, :, 6:] * d[None, None, :]).max())


def _sample(coupling: Coupling, lin: Linearization, z0: np.ndarray, tau: float, phi: float, *, n: int,
            seed: int) -> tuple[float, int, float]:
    """The sampled sup of the ratio over the region Ṽ <= Ṽ(z0) in units (tau, phi); its samples and valid fraction."""
    C, G = lin.C, lin.G
    d = np.concatenate([np.array([1.0] * 3 + [phi] * 3)] * 2) * np.array([1.0] * 6 + [1 / tau] * 6)
    P = _p_matrix(tau * C, tau**2 * G)  # 2 V = z~^T P z~
    L = np.linalg.cholesky(P)
    z0t = z0 / d
    V0 = float(z0t @ P @ z0t)
    rng = np.random.default_rng(seed)
    K = len(lin.times)
    Q0 = {t: q for t, q in zip(lin.times, lin.Q0)}

    def ratio(t: np.ndarray, zt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = zt * d
        Q, valid = coupling(t, z[:, :6], z[:, 6:])
        dQ = (Q - np.array([Q0[x] for x in t])) / np.array([1.0] * 3 + [phi] * 3) * tau**2
        den = np.linalg.norm(zt[:, :6], axis=1) + np.linalg.norm(zt[:, 6:], axis=1)
        return np.where(valid, np.linalg.norm(dQ, axis=1) / den, -np.inf), valid

    def inside(zt: np.ndarray) -> np.ndarray:  # pull a state back into the region
        v = np.einsum("ni,ij,nj->n", zt, P, zt)
        return zt * np.minimum(1.0, np.sqrt(V0 / np.maximum(v, 1e-300)))[:, None]

    u = rng.standard_normal((K * n, 12))
    u *= (rng.uniform(0, 1, (K * n, 1)) ** (1 / 12)) / np.linalg.norm(u, axis=1, keepdims=True)
    zt = np.linalg.solve(L.T, u.T).T * np.sqrt(V0)  # uniform in the ellipsoid z~^T P z~ <= V0
    t = np.repeat(lin.times, n)
    r, valid = ratio(t, zt)
    best = float(r.max())
    for i in np.argsort(r)[-5:]:  # local maximisation: a random search with a shrinking step
        z, ti, ri, step = zt[i], t[i:i + 1], r[i], 0.3 * np.linalg.norm(zt[i]) + 1e-12
        for _ in range(20):
            cand = inside((z + step * rng.standard_normal(12))[None])
            rc, _ = ratio(ti, cand)
            if rc[0] > ri:
                z, ri = cand[0], rc[0]
            else:
                step *= 0.7
        best = max(best, float(ri))
    return best, len(t) + 100, float(valid.mean())


def paper_test(coupling: Coupling, lin: Linearization, z0: np.ndarray, peak: Callable[[np.ndarray], float], *,
               n: int = 100, seed: int = 0) -> PaperTest:
    """The paper's test for a config (see the module docstring); ``z0`` the initial error (12,);
    ``peak(W)`` the largest ||W Q(t, 0, 0)|| over the run (Theorem 2's Q_max)."""
    C, G = lin.C, lin.G
    sx, sy = _scaled(lin, 1.0)
    linear = max(sx, sy)
    thr = float(threshold(C, G))
    if linear >= thr:
        lam, kind, samples, valid = linear, "lower bound", 0, 1.0
    else:
        lam, samples, valid = _sample(coupling, lin, z0, 1.0, 1.0, n=n, seed=seed)
        lam, kind = max(lam, linear), "sampled"
    # the best units for the linear bound, and the spectral-radius bound no units can beat
    thr_tau = threshold(C, G, TAUS)
    best = (np.inf, 1.0, 1.0)
    for phi in PHIS:
        sxp, syp = _scaled(lin, phi)
        ratio = np.maximum(TAUS**2 * sxp, TAUS * syp) / thr_tau
        i = int(np.argmin(ratio))
        best = min(best, (float(ratio[i]), float(TAUS[i]), float(phi)))
    rho = float(np.abs(np.linalg.eigvals(lin.A[:, :, :6])).max())
    no_units = float((TAUS**2 * rho / thr_tau).min())
    _, tau, phi = best
    bthr = float(threshold(C, G, tau))
    sxp, syp = _scaled(lin, phi)
    blin = max(tau**2 * sxp, tau * syp)
    if blin >= bthr:
        blam, bkind = blin, "lower bound"
    else:
        blam, _, _ = _sample(coupling, lin, z0, tau, phi, n=n, seed=seed + 1)
        blam, bkind = max(blam, blin), "sampled"
    V0 = 0.5 * float(z0 @ _p_matrix(C, G) @ z0)
    return PaperTest(threshold=thr, lambda_2=lam, kind=kind, linear_bound=linear, holds=bool(lam < thr),
                     region=f"V(z) <= V(z0) = {V0:.4g} (SI)", samples=samples, valid=valid, time_unit=tau,
                     force_unit=phi, best_threshold=bthr, best_lambda_2=blam, best_kind=bkind,
                     best_holds=bool(blam < bthr), no_units_bound=no_units,
                     q0_max=peak(np.eye(6)), best_q0_max=peak(np.diag(tau**2 / np.array([1.0] * 3 + [phi] * 3))))
