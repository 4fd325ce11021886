"""A run's evaluation: the summary metrics, and the stability report of Section 5 and beyond.

:func:`evaluate` is what every run folder's ``summary.json`` holds, computed chunk by chunk of
the trace so that its memory does not grow with the run: the summary
(:mod:`~twoarm_mj.analysis.metrics`) and the stability report
(:mod:`~twoarm_mj.analysis.stability`: the config's certificates, checked against the run). The
V(t), ||z(t)|| and V_P(t) series go into the recording, every row of a run of up to
MAX_SAMPLES rows and evenly decimated beyond (:func:`sample_rows`). Everything holds for any
law, but the along-run diagnostics, whose Q(t, 0, 0) comes from the built-in laws' closed loops
(Eqs. 10, 17).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from twoarm_mj.analysis.certificates import Certificates, certify
from twoarm_mj.analysis.error_system import reconstruct_chunks, state
from twoarm_mj.analysis.lyapunov import Along, lyapunov
from twoarm_mj.analysis.metrics import Summary, summarize
from twoarm_mj.analysis.stability import quadratic_maxima, report
from twoarm_mj.laws import builtin_laws
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import Trace

__all__ = ["Evaluation", "evaluate", "sample_rows", "MAX_SAMPLES", "NOT_ASKED"]

NOT_ASKED = "not computed (asked for without them)"  # a run's stability reason: not applied: NOT_ASKED

MAX_SAMPLES = 100_000  # rows of a series the recording keeps; longer runs are decimated evenly


def sample_rows(n: int) -> np.ndarray:
    """The rows a series of a run of ``n`` rows is recorded at: all up to MAX_SAMPLES, else
    every ceil(n / MAX_SAMPLES)-th and the last."""
    stride = max(1, -(-n // MAX_SAMPLES))
    rows = np.arange(0, n, stride)
    return rows if n == 0 or rows[-1] == n - 1 else np.append(rows, n - 1)


@dataclass(frozen=True)
class Evaluation:
    """summary (with its ``stability`` section), that section (``stability``), and at the trace
    rows ``rows`` (see :func:`sample_rows`): the paper's V(t) (Eq. 21), ||z(t)||, and the SDP
    certificate's V_P(t) = z^T P z (None without one)."""

    summary: Summary
    stability: dict
    V: np.ndarray
    z_norm: np.ndarray
    V_sdp: np.ndarray | None
    rows: np.ndarray


def evaluate(result: RunResult, *, certificates: bool = True) -> Evaluation:
    """Summary metrics; the config's certificates checked against the run (unless
    ``certificates`` is False); the diagnostics."""
    summary = summarize(result)
    cfg, tr = result.config, result.trace
    n, keep = len(tr), sample_rows(len(tr))
    if not certificates:
        cert = Certificates(None, None, NOT_ASKED)
    elif result.interrupted:  # nothing to check them against: save what ran without the wait
        cert = Certificates(None, None, "not computed: the run was interrupted")
    else:
        cert = certify(cfg)
    P = cert.sdp.P if cert.sdp is not None else None
    kept = {"V": [], "z": [], "V_sdp": []}

    def sample(k0: int, X: np.ndarray, Y: np.ndarray, V: np.ndarray, z: np.ndarray) -> None:
        local = keep[(keep >= k0) & (keep < k0 + len(z))] - k0
        kept["V"].append(V[local])
        kept["z"].append(z[local])
        if P is not None:
            zz = np.hstack([X[local], Y[local]])
            kept["V_sdp"].append(np.einsum("ni,ij,nj->n", zz, P, zz))

    along = None
    if not builtin_laws(cfg):  # Q(t,0,0) of the along-run diagnostics needs a built-in law's closed loop
        for k0, rows in tr.chunks():
            X, Y, C, G = state(Trace(rows), cfg)
            sample(k0, X, Y, *lyapunov(X, Y, C, G))
    else:
        peak = 0.0  # the largest ||X|| + ||Y||, for the diagnostic's noise floor: a cheap first pass
        for _, rows in tr.chunks():
            X, Y, _, _ = state(Trace(rows), cfg)
            peak = max(peak, float((np.linalg.norm(X, axis=1) + np.linalg.norm(Y, axis=1)).max(initial=0.0)))
        acc, k0 = Along(peak), 0
        for es in reconstruct_chunks(result):
            sample(k0, es.X, es.Y, *acc.add(es, k0, n, cfg.sim.period))
            k0 += len(es.time)
        along = acc.to_dict()
    max_level, tail_max = quadratic_maxima(tr, cert)
    stability = report(cfg, cert, summary.verdict, max_level, tail_max, along)
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
    return Evaluation(dataclasses.replace(summary, stability=stability), stability, cat(kept["V"]), cat(kept["z"]),
                      cat(kept["V_sdp"]) if P is not None else None, keep)
