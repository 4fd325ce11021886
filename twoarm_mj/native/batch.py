"""Batched runs on the compiled loop: one ``mjBatch`` of MuJoCo's C API, one loop.c run per point.

The batch (``mjb_makeBatch`` with ``mjb_setModels``: each point on its own compiled model) runs
loop.c's ``run_chunk`` on every simulation through ``mjb_apply``, on MuJoCo's thread pool: the
state row is loaded into a thread's mjData, the point's control steps run to the end of the
chunk (or to its divergence) with its aggregates updated in place, and the row is saved. A
chunk is ``NOISE_WINDOW`` steps, the window in which the disturbances and the sensor noise are
drawn in Python, by the Python path's own :meth:`~twoarm_mj.batched.BatchedRun.disturbances`
and :meth:`~twoarm_mj.sensing.BatchSensor.noise_window`.
"""

from __future__ import annotations

import ctypes
import time as _time
from typing import Callable

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj import native
from twoarm_mj.lyapunov import NOISE_FLOOR
from twoarm_mj.runner import BAD_WARNINGS
from twoarm_mj.sensing import NOISE_WINDOW, BatchSensor

__all__ = ["run_native"]


class _Config(ctypes.Structure):
    _fields_ = [("nthread", ctypes.c_int), ("persistent", ctypes.c_ubyte)]


def _make_batch(lib, model: mujoco.MjModel, models: list, nthread: int):
    lib.mjb_makeBatch.restype = ctypes.c_void_p
    lib.mjb_makeBatch.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_Config), ctypes.c_char_p,
                                  ctypes.c_int]
    lib.mjb_setModels.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
    lib.mjb_deleteBatch.argtypes = [ctypes.c_void_p]
    lib.mjb_status.restype = ctypes.POINTER(ctypes.c_int)
    lib.mjb_status.argtypes = [ctypes.c_void_p]
    lib.mjb_error.restype = ctypes.c_char_p
    lib.mjb_error.argtypes = [ctypes.c_void_p, ctypes.c_int]
    error = ctypes.create_string_buffer(1000)
    b = lib.mjb_makeBatch(model._address, len(models), ctypes.byref(_Config(nthread, 0)), error, len(error))
    if not b:
        raise RuntimeError(f"mjb_makeBatch failed: {error.value.decode()}")
    addresses = (ctypes.c_void_p * len(models))(*[m._address for m in models])
    lib.mjb_setModels(b, addresses)
    return b, addresses


def _warning_text(r: native.RunStruct) -> str | None:
    """batched._mujoco_warning for the counters loop.c watched (runner.BAD_WARNINGS order)."""
    for i, what in enumerate(BAD_WARNINGS.values()):
        if r.warned[i]:
            return f"MuJoCo warning: {what} at dof {r.warn_info[i]}"
    return None


def run_native(run, *, nthread: int, progress: Callable[[int, int], None] | None, every: int) -> dict:
    """Run every point of a :class:`~twoarm_mj.batched.BatchedRun` to its end or divergence.

    Returns per-point arrays (done, code, value, warned, max_f, final_f, last_f, last_p,
    max_track, final_track, max_joint, saturated, lambda_2), the decimated rows ``kept`` in
    BatchedRun's format, and the wall time.
    """
    lib = native.load()
    n, steps, ix = len(run.configs), run.steps, run.index
    runs = (native.RunStruct * n)()
    times = np.ascontiguousarray(run.times, dtype=float)
    nkeep = -(-steps // run.trace_every) if run.trace_every else 0
    kept = np.full((n, nkeep, 8), np.nan) if nkeep else None
    cdatas = []
    for i, c in enumerate(run.configs):
        r = native.fill(runs[i], c, run.models[i], ix, run.q_b0[i], run.q_goal[i], run.q_a0[i],
                        run.beliefs[i] if run.beliefs else None)
        r.times, r.band, r.noise_floor = native.ptr(times), float(run.band[i]), NOISE_FLOOR
        if run.q0 is not None and run.exact[i]:
            r.q0 = native.ptr(run.q0[run.q0_group[i]])
        if run.beliefs and c.controller_model is not None:
            cdatas.append(mujoco.MjData(run.cmodels[i]))
            native.controller(r, run.cmodels[i], cdatas[-1])
        if kept is not None:
            r.trace_every, r.kept = run.trace_every, native.ptr(kept[i])
    sensor = BatchSensor(run.configs, steps)
    noisy = sensor.sigma.any(axis=1)
    b, models_ref = _make_batch(lib, run.model, run.models, nthread)
    start = _time.perf_counter()
    try:
        for k0 in range(0, steps, NOISE_WINDOW):
            k1 = min(k0 + NOISE_WINDOW, steps)
            # the windows live until the next chunk, after the C call
            d_b, d_a = run.disturbances(k0) if run.disturbed else (None, None)
            noise = sensor.noise_window() if noisy.any() else None
            for i in range(n):
                r = runs[i]
                r.chunk_k0 = k0
                if d_b is not None:
                    r.dist_b, r.dist_a = native.ptr(d_b[i]), native.ptr(d_a[i])
                r.noise = native.ptr(noise[i]) if noisy[i] else None
            if lib.tm_batch_steps(b, runs, k1):
                status = lib.mjb_status(b)
                ids = np.array([i for i in range(n) if status[i]])
                raise mjbatch.SimulationError(ids, lib.mjb_error(b, int(ids[0])).decode())
            if progress is not None and k1 < steps and k1 // every > k0 // every:
                progress(k1, steps)
            if not any(r.alive for r in runs):
                break
    finally:
        lib.mjb_deleteBatch(b)
    wall = _time.perf_counter() - start
    del models_ref, cdatas
    out = {name: np.array([getattr(r, name) for r in runs]) for name in (
        "done", "code", "value", "max_f", "final_f", "last_f", "last_p", "max_track", "final_track", "max_joint",
        "saturated", "lambda_2")}
    out["warned"] = [_warning_text(r) for r in runs]
    out["kept"] = [] if kept is None else [
        (np.flatnonzero(live), j * run.trace_every, kept[live, j, 1:4], kept[live, j, 4:7], kept[live, j, 7])
        for j in range(nkeep) if (live := ~np.isnan(kept[:, j, 0])).any()]
    out["wall"] = wall
    return out
