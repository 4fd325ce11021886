"""A run's stability report: its config's certificates, checked against what the physics did.

- **The paper's test** (:mod:`~twoarm_mj.analysis.paper_test`): where the condition holds, in SI
  or else in the best units, Theorem 1 (finite-energy Q(t,0,0)) predicts X, Y -> 0 and Theorem 2
  (persistent) ultimately ||z~|| <= sqrt(alpha_2 / alpha_1) r, r = lambda_3 Q_max / (sqrt(2)
  lambda_5) (Eq. 35), all in those units. It agrees when the run converged, or stayed within the
  bound over the last TAIL of the run.
- **The SDP certificate** (:mod:`~twoarm_mj.analysis.sdp`): where the initial error lies in its
  invariant level set (V(z0) <= c_roa), V must stay <= c_roa all along the run, and the run
  must not diverge.
- **Along the run** (diagnostics only, built-in laws): the largest ratio ||Q - Q(t,0,0)|| /
  (||X|| + ||Y||) seen along this run, a *lower* bound on the paper's lambda_2, never used to
  certify; and V, ||z|| at its start and end.

The run's part is two quadratic forms of z = [E; F; E'; F'] (:func:`forms`): the SDP's V over
the run, and the paper's scaled ||z~||^2 over its last TAIL; the trace gives them in Python,
a compiled batch streams them in C.
"""

from __future__ import annotations

import math

import numpy as np

from twoarm_mj.analysis.certificates import Certificates, initial_error
from twoarm_mj.analysis.lyapunov import TAIL, ball_radius, gain_constants
from twoarm_mj.analysis.paper_test import unit_scale
from twoarm_mj.loop.trace import col
from twoarm_mj.model.config import Config
from twoarm_mj.model.disturbance import Kind, kind_of

__all__ = ["forms", "report", "quadratic_maxima", "TAIL"]

def _units(cert: Certificates) -> tuple[float, float] | None:
    p = cert.paper
    if p is None:
        return None
    return (1.0, 1.0) if p.holds else (p.time_unit, p.force_unit) if p.best_holds else None


def forms(cert: Certificates, steps: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(W_level, W_tail, tail_start): V of the SDP certificate (zeros without one), the paper
    test's ||z~||^2 in the units where it holds (zeros where it holds in none), and the first row
    of the tail."""
    s = cert.sdp
    W_level = s.P if s is not None and s.P is not None else np.zeros((12, 12))
    units = _units(cert)
    W_tail = np.zeros((12, 12))
    if units is not None:
        W_tail = np.diag(1 / unit_scale(*units) ** 2)  # ||z~||^2, z = d z~
    return W_level, W_tail, int((1 - TAIL) * steps)


def quadratic_maxima(trace, cert: Certificates) -> tuple[float, float]:
    """max z^T W_level z over the run and max z^T W_tail z over its tail, from a trace."""
    W_level, W_tail, start = forms(cert, len(trace))
    best_level = best_tail = -math.inf
    for k0, rows in trace.chunks():
        z = np.hstack([rows[:, col["error"]], rows[:, col["force"]], rows[:, col["error_dot"]], rows[:, col["force_dot"]]])
        best_level = max(best_level, float(np.einsum("ni,ij,nj->n", z, W_level, z).max(initial=-math.inf)))
        tail = z[max(0, start - k0):]
        best_tail = max(best_tail, float(np.einsum("ni,ij,nj->n", tail, W_tail, tail).max(initial=-math.inf)))
    return best_level, best_tail


def _paper(cfg: Config, cert: Certificates, kind: Kind, verdict: str, tail_max: float) -> dict:
    p = cert.paper
    out = p.to_dict()
    units = _units(cert)
    persistent = kind is Kind.PERSISTENT or p.persists  # a model error persists at rest as well
    out.update(theorem=2 if persistent else 1, predicted=None, ultimate_bound=None, agrees=None)
    if units is None:
        out["predicted"] = "none: the condition fails in SI and in the best units (it is sufficient, not necessary)"
        return out
    tau, phi = units
    C, G = np.concatenate([cfg.leader.kd, cfg.follower.kd]), np.concatenate([cfg.leader.kp, cfg.follower.kp])
    k = gain_constants(tau * C, tau**2 * G)
    lam2 = p.lambda_2 if units == (1.0, 1.0) else p.best_lambda_2
    where = "SI" if units == (1.0, 1.0) else f"time in {tau:.3g} s, force in {phi:.3g} N"
    if verdict == "interrupted":
        out["predicted"] = f"Theorem {out['theorem']} ({where}); not checked, the run was cut short"
    elif out["theorem"] == 1:
        out["predicted"], out["agrees"] = f"X, Y -> 0 (Theorem 1, {where})", verdict == "converged"
    else:
        q0 = p.q0_max if units == (1.0, 1.0) else p.best_q0_max
        bound = math.sqrt(k.alpha_2 / k.alpha_1) * ball_radius(k, lam2, q0)
        out["predicted"] = f"ultimately ||z|| <= {bound:.4g} (Theorem 2, {where})"
        out["ultimate_bound"] = bound
        out["agrees"] = bool(verdict != "diverged" and math.sqrt(max(tail_max, 0.0)) <= bound)
    return out


def _sdp(cfg: Config, cert: Certificates, verdict: str, max_level: float) -> dict:
    s = cert.sdp
    out = s.to_dict()
    z0 = initial_error(cfg)
    v0 = float(z0 @ s.P @ z0) if s.P is not None else None
    holds = s.certified and s.level is not None and v0 is not None and v0 <= s.level
    out.update(initial_level=v0, holds_initial=bool(holds), max_level=max_level if s.P is not None else None,
               predicted=None, agrees=None)
    if not s.certified:
        out["predicted"] = f"none: no Lyapunov function certifies the linearisation ({s.status})"
    elif not holds:
        region = f"V(z0) = {v0:.4g} is above the level {s.level:.4g}" if s.level is not None else \
            "no invariant level set"
        out["predicted"] = (f"local exponential stability, decay rate {s.decay_rate:.4g} 1/s; the certified region "
                            f"does not hold the initial error ({region}): no prediction for this run")
    elif verdict == "interrupted":
        out["predicted"] = f"V <= {s.level:.4g} throughout; not checked, the run was cut short"
    else:
        out["predicted"] = f"V <= {s.level:.4g} throughout, ultimately <= {s.ultimate_level:.4g}"
        out["agrees"] = bool(verdict != "diverged" and max_level <= s.level * (1 + 1e-9))
    return out


def report(cfg: Config, cert: Certificates, verdict: str, max_level: float, tail_max: float,
           along: dict | None = None) -> dict:
    """The ``stability`` section of summary.json (and, flattened, of a sweep row)."""
    kind = kind_of(cfg.disturbance)
    out: dict = {"disturbance": kind.value, "observed": verdict}
    if cert.not_applied is not None:
        out.update(applies=False, reason=f"not applied: {cert.not_applied}")
    else:
        out["paper"] = _paper(cfg, cert, kind, verdict, tail_max)
        out["sdp"] = _sdp(cfg, cert, verdict, max_level)
    if along is not None:
        out["along_run"] = along
    return out
