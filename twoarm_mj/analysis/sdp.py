"""A certificate beyond the paper's: a quadratic Lyapunov function found by a semidefinite program.

For the error system linearised along the desired motion (:mod:`~twoarm_mj.analysis.linearization`),
``z' = M(t) z + q(t) + r(t, z)`` with q = Q(t, 0, 0) (disturbances included) and r the rest,
find, in coordinates z~ = S z balanced by the Lyapunov solution of the mean M (Bartels-Stewart,
S its square root; every norm below is taken there),

    P >= 0,   M(t_i)^T P + P M(t_i) <= -I   at every sampled t_i,   minimising lambda_max(P)

with Clarabel (an interior-point solver for conic programs) on P's 78 unknowns, called
directly rather than through cvxpy: the same solver and solution, without cvxpy's second of
import in every worker process. Clarabel may stop at "AlmostSolved" on these nearly
degenerate programs; nothing is taken on its word, since the LMIs are checked at the solution. The LMIs are
then checked again at each sample (their worst margin ``m``, about 1). What is proven, for
V = z^T P z, under the assumptions named:

- **Between samples.** The LMI is affine in M, so it holds on the chord between two samples.
  M(t) is also evaluated at every midpoint: the LMIs' margin ``m`` is the worst over samples
  and midpoints, and assuming M(t) strays from the chord by no more than SAFETY times what it
  does at the midpoint (where a smooth curve strays most), it stays within ``eps`` of it (a
  jump, at the end of the move, is sampled on both sides). The disturbances' effect varies with
  the state by at most ``L1`` ||z|| (:func:`~twoarm_mj.analysis.linearization.disturbance_gain`,
  from their peaks over every control step). With beta = m - 2 (eps + L1) lambda_max(P) > 0 the
  linearisation decays: **local exponential stability**, ||z|| ~ exp(-alpha t),
  alpha = beta / (2 lambda_max) [1/s]. (Continuous time: the zero-order hold of the torques over
  a control period, and the integrator, are not part of the model.)
- **A region.** With ||r(t, z)|| <= L1 ||z|| + L ||z||^2 for ||z|| <= rho (L sampled on spheres
  without the disturbances, times SAFETY: their own state dependence is taken as linear) and
  ||q(t)|| <= q_max (every control step), V' < 0 on every level set V = c with
  lambda_max r1^2 < c < lambda_min r2^2, r1,2 the roots of beta r - 2 lambda_max (L r^2 + q_max).
  So V <= c_roa (the largest such c inside rho) is invariant: a run that starts in it stays in
  it, and ends in V <= c_ult (the smallest), the ultimate bound of the persistent part of q;
  where q vanishes, V -> 0.

The certificate does not depend on the units of time or force: P absorbs any scaling of z.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["SDPCertificate", "Balanced", "lyapunov_sdp", "balance_and_solve", "invariant_levels", "SAFETY"]

SAFETY = 2.0  # the sampled remainder bounds are multiplied by this


@dataclass(frozen=True)
class SDPCertificate:
    """The semidefinite certificate of a config (see the module docstring).

    Attributes:
        certified: local exponential stability is proven (beta > 0).
        decay_rate: alpha [1/s].  margin, eps, L1, beta: as in the module docstring.
        lambda_min, lambda_max: of P.  samples: the linearisation times.
        L, rho: the remainder bound and the radius it holds to.  q_max: max ||Q(t, 0, 0)||.
        level, ultimate_level: c_roa and c_ult (None without an invariant level set).
        status: the solver's word.  P: (12, 12) the Lyapunov matrix, or None.
    """

    certified: bool
    decay_rate: float | None
    margin: float | None
    eps: float
    L1: float
    beta: float | None
    lambda_min: float | None
    lambda_max: float | None
    samples: int
    L: float | None
    rho: float | None
    q_max: float
    level: float | None
    ultimate_level: float | None
    status: str
    P: np.ndarray | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        out.pop("P")
        return out


def _basis(n: int) -> np.ndarray:
    """(n (n+1) / 2, n, n): the symmetric unit matrices, P = sum_k x_k E_k."""
    out = []
    for j in range(n):
        for i in range(j + 1):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            out.append(E)
    return np.array(out)


def _svec(X: np.ndarray) -> np.ndarray:
    """Clarabel's PSD-triangle vector of X (..., n, n): the upper triangle column by column,
    off-diagonals x sqrt(2)."""
    i, j = np.triu_indices(X.shape[-1])
    order = np.lexsort((i, j))  # column-major over the upper triangle
    i, j = i[order], j[order]
    return X[..., i, j] * np.where(i == j, 1.0, math.sqrt(2.0))


def lyapunov_sdp(M: np.ndarray) -> tuple[np.ndarray | None, str]:
    """P >= 0 with M_i^T P + P M_i <= -I for all i (M: (K, n, n)), minimising lambda_max(P);
    (P or None, the solver's status)."""
    import clarabel  # noqa: PLC0415 - only where a certificate is computed
    import scipy.sparse as sp  # noqa: PLC0415 - Clarabel's matrices; 0.1 s of import

    K, n, _ = M.shape
    basis = _basis(n)
    nv, d = len(basis) + 1, n * (n + 1) // 2  # P's entries, then t >= lambda_max(P)
    eye = _svec(np.eye(n))
    svecs = _svec(basis).T
    blocks = [np.column_stack([_svec(Mi.T @ basis + basis @ Mi).T, np.zeros(d)]) for Mi in M]
    blocks += [np.column_stack([-svecs, np.zeros(d)]), np.column_stack([svecs, -eye])]  # P >= 0, t I - P >= 0
    b = np.concatenate([-eye] * K + [np.zeros(d), np.zeros(d)])
    q = np.zeros(nv)
    q[-1] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = 1  # a 79-variable problem: threads cost more than they save (63 vs 84 ms),
    # a sweep's processes already use every core, and the bits cannot depend on the core count
    sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), q, sp.csc_matrix(np.vstack(blocks)), b,
                                 [clarabel.PSDTriangleConeT(n)] * (K + 2), settings).solve()
    status = str(sol.status).split(".")[-1]
    if status not in ("Solved", "AlmostSolved"):
        return None, status
    return np.tensordot(np.asarray(sol.x)[:-1], basis, axes=1), status


def invariant_levels(lmin: float, lmax: float, beta: float, L: float, q_max: float,
                     rho: float) -> tuple[float | None, float | None]:
    """(c_roa, c_ult) of the module docstring, or (None, None) if no level set is invariant."""
    if beta <= 0 or not math.isfinite(q_max):
        return None, None
    disc = beta**2 - 16 * lmax**2 * L * q_max
    if disc <= 0:
        return None, None
    r1 = (beta - math.sqrt(disc)) / (4 * lmax * L) if L > 0 else 2 * lmax * q_max / beta
    r2 = (beta + math.sqrt(disc)) / (4 * lmax * L) if L > 0 else math.inf
    lo, hi = lmax * r1**2, min(lmin * r2**2, lmin * rho**2)
    return (hi, lo) if lo < hi else (None, None)


@dataclass(frozen=True)
class Balanced:
    """The SDP's solution in balanced coordinates z~ = S z (S = P0^1/2, P0 the Lyapunov solution
    of the mean M): V = z~^T P z~; ``margin`` the LMIs' worst margin at the samples, ``eps`` the
    gaps' bound (module docstring); lambda_min, lambda_max of P."""

    S: np.ndarray
    Si: np.ndarray
    P: np.ndarray
    margin: float
    eps: float
    lambda_min: float
    lambda_max: float


def balance_and_solve(M: np.ndarray, mids: np.ndarray, chords: np.ndarray) -> tuple[Balanced | None, str]:
    """Solve the SDP for the closed-loop matrices M (K, 12, 12) at the samples, in balanced
    coordinates, and check it between them.

    Args:
        mids: (J, 12, 12) M at the midpoints between consecutive samples of one smooth piece;
            chords: (J, 12, 12) the mean of the two samples around each. The gap bound eps is
            SAFETY times the largest ||S (M_mid - chord) S^-1||, and the LMIs' margin is the
            worst over samples and midpoints.
    """
    from scipy.linalg import solve_continuous_lyapunov  # noqa: PLC0415 - 0.07 s of import, only here
    # (Bartels-Stewart on the 12 x 12 Schur form: its bits do not depend on BLAS's thread count, as
    # a Kronecker-form solve's do, so a point's certificate is the same on every engine)

    try:
        with warnings.catch_warnings():  # a mean M with eigenvalues summing to 0 is not stable: said below
            warnings.simplefilter("ignore", RuntimeWarning)
            P0 = solve_continuous_lyapunov(M.mean(axis=0).T, -np.eye(M.shape[1]))
        w, V = np.linalg.eigh((P0 + P0.T) / 2)
    except (ValueError, np.linalg.LinAlgError):
        return None, "the mean linearisation is not stable"
    if not np.isfinite(w).all() or w.min() <= 0:
        return None, "the mean linearisation is not stable"
    S, Si = V @ np.diag(np.sqrt(w)) @ V.T, V @ np.diag(1 / np.sqrt(w)) @ V.T
    balance = lambda A: np.einsum("ij,kjl,lm->kim", S, A, Si)  # noqa: E731
    Mt, mid_t, chord_t = balance(M), balance(mids), balance(chords)
    P, status = lyapunov_sdp(Mt)
    if P is None:
        return None, status
    margin = -max(float(np.linalg.eigvalsh(Mi.T @ P + P @ Mi).max()) for Mi in np.concatenate([Mt, mid_t]))
    eps = SAFETY * max((float(np.linalg.norm(a - b, 2)) for a, b in zip(mid_t, chord_t)), default=0.0)
    lam = np.linalg.eigvalsh(P)
    if lam[0] <= 0:
        return None, f"{status}, but P is not positive definite"
    return Balanced(S, Si, P, margin, eps, float(lam[0]), float(lam[-1])), status
