"""Many runs on the compiled loop: one ``mjBatch`` of MuJoCo's C API, one loop.c run per point.

The batch (``mjb_makeBatch`` with ``mjb_setModels``: each point on its model, one compiled
model for the points that share a scene, :func:`~twoarm_mj.model.scene.build_model`) runs
loop.c's ``run_chunk`` on every simulation through ``mjb_apply``, on MuJoCo's thread pool: the
state row is loaded into a thread's mjData, the point's control steps run to the end of the
window (or to its divergence) with its aggregates updated in place, and the row is saved. The
windows are each point's :meth:`~twoarm_mj.loop.params.LoopParams.windows`, so a point sees
exactly the inputs of its single run, and its results equal the single run's bit for bit
(MuJoCo's batch is bit-identical to one mjData per simulation). Memory is O(points x window).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Callable, Sequence

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.loop.divergence import BAD_WARNINGS
import twoarm_mj.loop.native.layout as layout
from twoarm_mj.loop.native.build import fill, load, ptr
from twoarm_mj.loop.native.single import apply_inputs, window_inputs
from twoarm_mj.loop.params import LoopParams

__all__ = ["NativeResults", "run_batch"]


@dataclass(frozen=True)
class NativeResults:
    """One point's results: ``res``, its ``tm_results`` as loop.c left them (done, code, value,
    the streamed metrics of :func:`twoarm_mj.analysis.metrics.summarize_streamed`, the
    quadratic forms' maxima),
    MuJoCo's ``warning`` that stopped it (text, or None), and its decimated rows ``kept``
    (rows, 8: step, F, E, tracking error), or None."""

    res: object
    warning: str | None
    kept: np.ndarray | None


class _BatchConfig(ctypes.Structure):
    _fields_ = [("nthread", ctypes.c_int), ("persistent", ctypes.c_ubyte)]


def _make_batch(lib, models: list, nthread: int):
    lib.mjb_makeBatch.restype = ctypes.c_void_p
    lib.mjb_makeBatch.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_BatchConfig), ctypes.c_char_p,
                                  ctypes.c_int]
    lib.mjb_setModels.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
    lib.mjb_deleteBatch.argtypes = [ctypes.c_void_p]
    lib.mjb_status.restype = ctypes.POINTER(ctypes.c_int)
    lib.mjb_status.argtypes = [ctypes.c_void_p]
    lib.mjb_error.restype = ctypes.c_char_p
    lib.mjb_error.argtypes = [ctypes.c_void_p, ctypes.c_int]
    error = ctypes.create_string_buffer(1000)
    b = lib.mjb_makeBatch(models[0]._address, len(models), ctypes.byref(_BatchConfig(nthread, 0)), error,
                          len(error))
    if not b:
        raise RuntimeError(f"mjb_makeBatch failed: {error.value.decode()}")
    addresses = (ctypes.c_void_p * len(models))(*[m._address for m in models])
    lib.mjb_setModels(b, addresses)
    return b, addresses


def _warning_text(r: layout.Run) -> str | None:
    for i, what in enumerate(BAD_WARNINGS.values()):
        if r.res.warned[i]:
            return f"MuJoCo warning: {what} at dof {r.res.warn_info[i]}"
    return None


def run_batch(points: Sequence[LoopParams], *, nthread: int = 0, trace_every: int = 0,
              bands: Sequence[tuple[float, float]], forms: Sequence[tuple | None] | None = None,
              progress: Callable[[int, int], None] | None = None) -> list[NativeResults]:
    """Run every point (built-in laws, one MJCF) to its end or divergence.

    Args:
        nthread: the batch's threads (0: all CPUs).
        trace_every: keep every n-th row of each point (0: none).
        bands: each point's force band [N] and position band [m] (:mod:`twoarm_mj.analysis.metrics`).
        forms: each point's (W_level (12, 12), W_tail (12, 12), tail_start) or None: the largest
            z^T W_level z over the run and z^T W_tail z from row tail_start on are streamed
            (z = [E; F; E'; F'], :mod:`twoarm_mj.analysis.stability`).
        progress: called with (windows done, windows in all).
    """
    lib = load()
    n = len(points)
    runs = (layout.Run * n)()
    kept = []
    cdatas = []
    for i, p in enumerate(points):
        cdata = None if p.controller_model is None else p.initial_data(p.controller_model)
        cdatas.append(cdata)
        r = fill(runs[i], p, cdata)
        r.par.force_band, r.par.position_band = bands[i]
        if forms is not None and forms[i] is not None:
            W_level, W_tail, tail_start = forms[i]
            r.par.level_on, r.par.tail_start = 1, int(tail_start)
            r.par.level_form[:], r.par.tail_form[:] = np.ravel(W_level).tolist(), np.ravel(W_tail).tolist()
        kept.append(np.full((-(-p.steps // trace_every), 8), np.nan) if trace_every else None)
        if trace_every:
            r.par.trace_every, r.inp.kept = trace_every, ptr(kept[i])
    groups: dict[tuple, list[int]] = {}  # points with the same inputs share their windows (a gain sweep: all)
    for i, p in enumerate(points):
        groups.setdefault(p.window_key(), []).append(i)
    streams = {key: points[ids[0]].windows() for key, ids in groups.items()}
    b, models_ref = _make_batch(lib, [p.model for p in points], nthread)
    total = max(p.steps for p in points)
    mujoco.set_mju_user_warning(lambda text: None)  # counted per point instead; named in its reason
    try:
        k1 = 0
        while any(r.st.alive for r in runs):
            keep = []  # the windows' arrays, alive until the C call returns
            for key, ids in groups.items():
                live = [i for i in ids if runs[i].st.alive]
                if not live:
                    continue
                win = next(streams[key])
                arrays, pointers = window_inputs(win, disturbed=bool(key[-1]))
                keep.append(arrays)
                for i in live:
                    apply_inputs(runs[i], pointers)
                k1 = max(k1, win.k0 + len(win.times))
            if lib.tm_batch_steps(b, runs, k1):
                status = lib.mjb_status(b)
                ids = np.array([i for i in range(n) if status[i]])
                raise mjbatch.SimulationError(ids, lib.mjb_error(b, int(ids[0])).decode())
            if progress is not None:
                progress(k1, total)
    finally:
        mujoco.set_mju_user_warning(None)
        lib.mjb_deleteBatch(b)
    del models_ref, cdatas
    return [NativeResults(type(r.res).from_buffer_copy(r.res), _warning_text(r), kept[i]) for i, r in enumerate(runs)]
