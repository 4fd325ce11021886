"""The paper's test (Eqs. 19-35), made sound, in SI and in the units that favour it most.

Eq. 19 asks for lambda_2 with ||Q(t,X,Y) - Q(t,0,0)|| <= lambda_2 (||X|| + ||Y||) for every
state the argument covers and every t. **The region** is the one the theorem's own argument
keeps the motion in: a sublevel set of its Lyapunov function V (Eq. 21). Where lambda_2 bounds Q
there and the condition holds, V' < 0 outside the ball ||z|| <= r = lambda_3 Q_max /
(sqrt(2) lambda_5) (Eq. 35), so the level set V <= c with c = max(V(z0), alpha_2 r^2) is
invariant; as r depends on lambda_2 over the region, c is found by iteration (at most
MAX_ROUNDS), and a region that does not close is a failed test. Where Q(t, 0, 0) vanishes, c
is V(z0).

**How lambda_2 is estimated.** Never below the linearised ratio as z -> 0, max_t
max(||A_X(t)||, ||A_Y(t)||), A from the disturbed coupling; where that alone fails the test, no
sampling is needed (``lower bound``). Otherwise 100 states per linearisation time, uniform in
the region, and a local random search from the five worst (``sampled``): an estimate from
below of the true sup, at the linearisation times only. Where the region is the origin (no
initial error, no forcing), lambda_2 is the linear ratio (``linear``).

**Units.** Measuring time in units of tau and force in units of phi is a change of
coordinates: z~ = z / d, d = :func:`unit_scale` (tau, phi), so C~ = tau C, G~ = tau^2 G and
Q~ = tau^2 Q / d_F. The test's verdict depends on it. :func:`paper_test` reports SI and the
(tau, phi) that minimise the linear bound's ratio lambda_2 / Lambda_2 over a log grid, and the
spectral-radius bound min_tau tau^2 max_t rho(A_X(t)) / Lambda_2(tau), which no phi can lower
(a similarity); its minimum lies where Lambda_2(tau) changes form, tau = 1/sqrt(lambda_g) or
2/lambda_mc, and is taken there exactly. When it is >= 1, no units certify.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from twoarm_mj.analysis.coupling import Coupling
from twoarm_mj.analysis.linearization import Linearization
from twoarm_mj.analysis.lyapunov import _p_matrix, ball_radius, gain_constants, threshold

__all__ = ["PaperTest", "paper_test", "unit_scale", "MAX_ROUNDS"]

TAUS = np.logspace(-3, 1, 401)  # time units tried [s], 2.3 % apart (and the breakpoints, exactly)
PHIS = np.logspace(-4, 4, 33)  # force units tried [N]
MAX_ROUNDS = 5  # iterations of the region's level


def unit_scale(tau: float, phi: float) -> np.ndarray:
    """d (12,) with z = d z~ for time in units of tau [s] and force in units of phi [N]."""
    f = np.array([1.0] * 3 + [phi] * 3)
    return np.concatenate([f, f / tau])


@dataclass(frozen=True)
class PaperTest:
    """lambda_2 and the test in SI and in the best units found (see the module docstring).

    Attributes:
        threshold: Lambda_2 in SI.  lambda_2: the estimate over the region in SI; kind: how
            (``lower bound``, ``sampled``, ``linear``).  linear_bound: the z -> 0 bound.
            holds: lambda_2 < Lambda_2 and the region closes.
        region: the region.  samples, valid: states sampled, fraction that exist.
        time_unit, force_unit: the best units [s], [N]; best_threshold, best_lambda_2,
            best_kind, best_holds: the test there.  no_units_bound: the spectral-radius bound
            on lambda_2 / Lambda_2 over every choice of units.  q0_max, best_q0_max: max
            ||Q(t, 0, 0)|| over every control step, in SI and in the best units (Theorem 2).
        persists: Q(t, 0, 0) does not vanish at the end of the run (Theorem 2 applies).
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
    persists: bool

    def to_dict(self) -> dict:
        return asdict(self)


def _linear(lin: Linearization, phi: float) -> tuple[float, float]:
    """max_t ||A~_X||, max_t ||A~_Y|| for the force unit phi (time unit 1)."""
    f = unit_scale(1.0, phi)[:6]
    A = lin.A / f[None, :, None] * np.concatenate([f, f])[None, None, :]
    sigma = lambda B: float(np.linalg.norm(B, 2, axis=(-2, -1)).max())  # noqa: E731
    return sigma(A[:, :, :6]), sigma(A[:, :, 6:])


def _sample(coupling: Coupling, lin: Linearization, d: np.ndarray, P: np.ndarray, W: float, *, n: int,
            seed: int) -> tuple[float, int, float]:
    """The sampled sup of the ratio in units d over the region z~^T P z~ <= W; its samples and
    the fraction of them that exist."""
    tau2 = (d[0] / d[6]) ** 2
    rng = np.random.default_rng(seed)
    K = len(lin.times)
    Q0 = {t: q for t, q in zip(lin.times, lin.Q0)}

    def ratio(t: np.ndarray, zt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = zt * d
        Q, valid = coupling(t, z[:, :6], z[:, 6:])
        dQ = (Q - np.array([Q0[x] for x in t])) / d[:6] * tau2
        den = np.linalg.norm(zt[:, :6], axis=1) + np.linalg.norm(zt[:, 6:], axis=1)
        ok = valid & (den > 0)
        return np.where(ok, np.linalg.norm(dQ, axis=1) / np.where(ok, den, 1.0), -np.inf), valid

    def inside(zt: np.ndarray) -> np.ndarray:  # pull a state back into the region
        v = np.einsum("ni,ij,nj->n", zt, P, zt)
        return zt * np.minimum(1.0, np.sqrt(W / np.maximum(v, 1e-300)))[:, None]

    u = rng.standard_normal((K * n, 12))
    u *= (rng.uniform(0, 1, (K * n, 1)) ** (1 / 12)) / np.linalg.norm(u, axis=1, keepdims=True)
    zt = np.linalg.solve(np.linalg.cholesky(P).T, u.T).T * math.sqrt(W)  # uniform in the ellipsoid
    t = np.repeat(lin.times, n)
    r, valid = ratio(t, zt)
    best = float(np.nan_to_num(r, nan=np.inf).max())
    for i in np.argsort(np.nan_to_num(r, nan=np.inf))[-5:]:  # local search with a shrinking step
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


def _test(coupling: Coupling, lin: Linearization, z0: np.ndarray, tau: float, phi: float, linear: float,
          q0: float, *, n: int, seed: int) -> tuple[float, str, bool, float, int, float]:
    """(lambda_2, kind, holds, the region's level of V, samples, valid) in the units (tau, phi)."""
    C, G = tau * lin.C, tau**2 * lin.G
    thr = float(threshold(lin.C, lin.G, tau))
    if linear >= thr:
        return linear, "lower bound", False, math.nan, 0, 1.0
    d = unit_scale(tau, phi)
    P = _p_matrix(C, G)  # 2 V = z~^T P z~
    k = gain_constants(C, G)
    W0 = float((z0 / d) @ P @ (z0 / d))
    W, lam, samples, valid = W0, linear, 0, 1.0
    for _ in range(MAX_ROUNDS):
        if W > 0:
            lam, samples, valid = _sample(coupling, lin, d, P, W, n=n, seed=seed)
            lam = max(lam, linear)
        if not lam < thr:
            return lam, "sampled" if W > 0 else "linear", False, W / 2, samples, valid
        r = ball_radius(k, lam, q0)
        W_next = max(W0, 2 * k.alpha_2 * r**2)  # the level of 2V that holds the ball ||z~|| <= r
        if W_next <= W * (1 + 1e-9):
            return lam, "sampled" if W > 0 else "linear", True, W / 2, samples, valid
        W = W_next
    return lam, "sampled", False, W / 2, samples, valid  # the region did not close


def paper_test(coupling: Coupling, lin: Linearization, z0: np.ndarray, peak: Callable[[np.ndarray], float],
               persists: bool, *, n: int = 100, seed: int = 0) -> PaperTest:
    """The paper's test for a config (see the module docstring); ``lin`` the linearisation of the
    disturbed coupling, ``z0`` the initial error (12,), ``peak(W)`` the largest ||W Q(t, 0, 0)||
    over the run (Q_max), ``persists`` whether Q(t, 0, 0) is still there at its end."""
    C, G = lin.C, lin.G
    linear = max(_linear(lin, 1.0))
    q0 = peak(np.eye(6))
    lam, kind, holds, level, samples, valid = _test(coupling, lin, z0, 1.0, 1.0, linear, q0, n=n, seed=seed)
    # the best units for the linear bound, and the spectral-radius bound no units can beat
    k = gain_constants(C, G)
    taus = np.unique(np.concatenate([TAUS, [1 / math.sqrt(k.lambda_g), 2 / k.lambda_mc]]))
    thr_tau = threshold(C, G, taus)
    best = (np.inf, 1.0, 1.0)
    for phi in PHIS:
        sx, sy = _linear(lin, phi)
        ratio = np.maximum(taus**2 * sx, taus * sy) / thr_tau
        i = int(np.argmin(ratio))
        best = min(best, (float(ratio[i]), float(taus[i]), float(phi)))
    rho = float(np.abs(np.linalg.eigvals(lin.A[:, :, :6])).max())
    no_units = float((taus**2 * rho / thr_tau).min())
    _, tau, phi = best
    sx, sy = _linear(lin, phi)
    to_units = np.diag(tau**2 / unit_scale(tau, phi)[:6])
    bq0 = peak(to_units)
    blam, bkind, bholds, _, _, _ = _test(coupling, lin, z0, tau, phi, max(tau**2 * sx, tau * sy), bq0, n=n,
                                         seed=seed + 1)
    region = "the origin" if not level > 0 else f"V(z) <= {level:.4g} (SI)"
    if q0 > 0 and kind == "sampled":
        region += f", the level that holds V(z0) and Theorem 2's ball for ||Q(t,0,0)|| <= {q0:.4g}"
    return PaperTest(threshold=float(threshold(C, G)), lambda_2=lam, kind=kind, linear_bound=linear, holds=holds,
                     region=region if kind != "lower bound" else "any (the linear bound already fails)",
                     samples=samples, valid=valid, time_unit=tau, force_unit=phi,
                     best_threshold=float(threshold(C, G, tau)), best_lambda_2=blam, best_kind=bkind,
                     best_holds=bholds, no_units_bound=no_units, q0_max=q0, best_q0_max=bq0, persists=persists)
