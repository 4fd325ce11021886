"""A config's stability certificates, computed from the config alone (not from a run).

:func:`certify` linearises the error system along the desired motion (undisturbed, for M(t);
with the disturbances, for Q(t, 0, 0) and the remainder), then gives

- the paper's test made sound (:mod:`~twoarm_mj.analysis.paper_test`), in SI and best units;
- the semidefinite certificate (:mod:`~twoarm_mj.analysis.sdp`): local exponential stability
  with a decay rate, an invariant level set of V = z^T P z, and the ultimate level.

Both are then checked against what a run did (:mod:`~twoarm_mj.analysis.evaluate`). Results are
kept per config in this process, so a sweep point's certificate is computed once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.coupling import Coupling, applies
from twoarm_mj.analysis.error_system import DesiredMotion
from twoarm_mj.analysis.linearization import (Linearization, disturbance_gain, linearize, midpoints, remainder,
                                              time_grid)
from twoarm_mj.analysis.paper_test import PaperTest, paper_test
from twoarm_mj.analysis.sdp import SAFETY, SDPCertificate, balance_and_solve, invariant_levels
from twoarm_mj.model.config import Backend, Config
from twoarm_mj.model.disturbance import disturbance_series
from twoarm_mj.model.scene import SceneIndex

__all__ = ["Certificates", "Forcing", "certify", "initial_error", "GRIDS"]

GRIDS = (0.2, 0.1, 0.05)  # linearisation grids over the move [s], tried in turn
RADII = np.logspace(-3, 1, 13)  # spheres the remainder is sampled on, in units of ||z0|| (balanced)


@dataclass(frozen=True)
class Certificates:
    """The paper's test and the SDP certificate of a config, or why they were not computed."""

    paper: PaperTest | None
    sdp: SDPCertificate | None
    not_applied: str | None = None


def initial_error(cfg: Config) -> np.ndarray:
    """z0 = [E; F; E'; F'] (12,) at the start: no joint error, F = F0, at rest."""
    return np.concatenate([np.zeros(3), cfg.task.initial_force, np.zeros(6)])


class Forcing:
    """The peak over every control step of a run of ``cfg`` of ||W Q(t, 0, 0)||, for any W (6, 6).

    Q(t, 0, 0) at every step, not only at the linearisation times: a disturbance can peak
    between them (a 1 Hz sine sampled every 0.5 s reads zero). It comes from
    :class:`~twoarm_mj.analysis.error_system.DesiredMotion` (the coupling on the desired
    motion, affine in D(t)), CHUNK steps at a time, so a long run costs time, not memory.
    """

    CHUNK = 16_384  # steps at a time: about 6 MB

    def __init__(self, cfg: Config, undisturbed: Coupling):
        model = undisturbed.model
        self.cfg, self.n = cfg, int(round(cfg.sim.duration / cfg.sim.period))
        self.motion = DesiredMotion(cfg, model, SceneIndex.of(model), self.n, 0.005, undisturbed)
        self.dist_peaks = np.zeros(6)  # max_t |D_j(t)| over every step, [D_b; D_a]
        for t in self._times():
            d = np.hstack([disturbance_series(cfg.disturbance, "leader", t),
                           disturbance_series(cfg.disturbance, "follower", t)])
            self.dist_peaks = np.maximum(self.dist_peaks, np.abs(d).max(axis=0, initial=0.0))

    def _times(self):
        for k0 in range(0, self.n, self.CHUNK):
            yield np.round(np.arange(k0, min(self.n, k0 + self.CHUNK)) * self.cfg.sim.period, 12)

    def persists(self) -> bool:
        """Whether Q(t, 0, 0) is still there at the run's last step (a persistent disturbance, or
        a model error the controllers do not see)."""
        t = np.array([np.round((self.n - 1) * self.cfg.sim.period, 12)])
        dist = self.cfg.disturbance
        q = self.motion.q0(t, disturbance_series(dist, "leader", t), disturbance_series(dist, "follower", t))
        return bool(not np.isfinite(q).all() or np.linalg.norm(q) > 1e-9 * max(1.0, self.peak(np.eye(6))))

    def peak(self, W: np.ndarray) -> float:
        best, dist = 0.0, self.cfg.disturbance
        for t in self._times():
            q = self.motion.q0(t, disturbance_series(dist, "leader", t), disturbance_series(dist, "follower", t))
            if not np.isfinite(q).all():
                return np.inf  # a disturbance out of all proportion
            best = max(best, float(np.linalg.norm(q @ W.T, axis=1).max(initial=0.0)))
        return best


def _sdp(undisturbed: Coupling, lin: Linearization, pieces: np.ndarray, z0: np.ndarray,
         forcing: Forcing) -> SDPCertificate:
    keep = np.unique(np.round(lin.M, 12), axis=0, return_index=True)[1]  # the rest repeats one matrix
    K = len(pieces)
    ends = [i for i in range(K) if i in (0, K - 1) or pieces[i] != pieces[i - 1] or pieces[i] != pieces[i + 1]]
    keep = np.union1d(keep, ends)
    mid_times, left = midpoints(lin.times, pieces)
    moving = np.flatnonzero(np.abs(lin.M[left] - lin.M[left + 1]).max(axis=(1, 2)) > 0)  # at rest M is constant
    mids = linearize(undisturbed, mid_times[moving]).M if len(moving) else np.zeros((0, 12, 12))
    chords = (lin.M[left[moving]] + lin.M[left[moving] + 1]) / 2
    bal, status = balance_and_solve(lin.M[keep], mids, chords)
    q_max = forcing.peak(np.eye(6))
    if bal is None:
        return SDPCertificate(False, None, None, 0.0, 0.0, None, None, None, len(lin.times), None, None, q_max,
                              None, None, status)
    S, Si = bal.S, bal.Si
    q_t = forcing.peak(S[:, 6:])  # ||S [0; q]||: the forcing in balanced coordinates
    scale = float(np.linalg.norm(S @ z0)) or float(np.linalg.norm(S, 2))
    ratio, _ = remainder(undisturbed, lin, S, Si, np.array([1e-6 * scale]))
    # what stays linear as z -> 0: the sampled (rounding) part, and the disturbances' state
    # dependence, bounded from their peaks over every step (a bound, not a sample: no SAFETY)
    L1 = SAFETY * float(ratio[0]) + disturbance_gain(undisturbed, lin, forcing.dist_peaks, S, Si)
    beta = bal.margin - 2 * (bal.eps + L1) * bal.lambda_max
    level = ultimate = L = rho = None
    L_so_far = 0.0
    for radius in scale * RADII if beta > 0 else ():  # outwards, until the remainder has no bound
        r, _ = remainder(undisturbed, lin, S, Si, np.array([radius]))
        L_so_far = max(L_so_far, SAFETY * max(float(r[0]) - float(ratio[0]), 0.0) / radius)
        if not np.isfinite(L_so_far):
            break
        if 16 * bal.lambda_max**2 * L_so_far * q_t >= beta**2:
            break  # the forcing outweighs the decay at every level from here on (L only grows)
        roa, ult = invariant_levels(bal.lambda_min, bal.lambda_max, beta, L_so_far, q_t, float(radius))
        if level is not None and (roa is None or roa <= level):
            break  # the level is held by the remainder now, not by the radius: it can only shrink
        if roa is not None:
            level, ultimate, L, rho = float(roa), float(ult), L_so_far, float(radius)
    return SDPCertificate(
        certified=bool(beta > 0), decay_rate=float(beta / (2 * bal.lambda_max)) if beta > 0 else None,
        margin=bal.margin, eps=bal.eps, L1=L1, beta=float(beta), lambda_min=bal.lambda_min,
        lambda_max=bal.lambda_max, samples=len(keep) + len(moving), L=L, rho=rho, q_max=q_t, level=level,
        ultimate_level=ultimate, status=status, P=S @ bal.P @ S)  # V = z~^T P z~ = z^T (S P S) z


@functools.lru_cache(maxsize=64)
def _certify(cfg_json: str) -> Certificates:
    cfg = Config.model_validate_json(cfg_json)
    why = applies(cfg)
    if why is not None:
        return Certificates(None, None, why)
    undisturbed, disturbed, z0 = Coupling(cfg, disturbed=False), Coupling(cfg), initial_error(cfg)
    forcing = Forcing(cfg, undisturbed)
    found = None
    for grid in GRIDS:  # coarse first; finer where the gaps between samples are not covered
        times, pieces = time_grid(cfg, grid=grid)
        try:
            lin = linearize(undisturbed, times)
            lin_d = linearize(disturbed, times) if forcing.dist_peaks.any() else lin
            sdp = _sdp(undisturbed, lin, pieces, z0, forcing)
        except ValueError as exc:
            if found is None:
                return Certificates(None, None, str(exc))
            break  # a finer grid reached a state a coarser one did not: keep the coarser result
        found = (lin_d, sdp)
        if sdp.certified:
            break
    lin_d, sdp = found
    return Certificates(paper_test(disturbed, lin_d, z0, forcing.peak, forcing.persists()), sdp)


def certify(cfg: Config) -> Certificates:
    """The certificates of ``cfg`` (see the module docstring); the loop that runs it
    (``sim.backend``) does not change them, and is left out of the cache's key."""
    return _certify(cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"backend": Backend.AUTO})}).model_dump_json())
