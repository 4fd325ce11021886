"""One run on the compiled loop: ``tm_run_steps`` window by window, into the reference's trace."""

from __future__ import annotations

import ctypes

import numpy as np

from twoarm_mj.loop.native import layout
from twoarm_mj.loop.native.build import fill, load, ptr

__all__ = ["run_single", "set_window"]


def set_window(r: layout.Run, win, disturbed: bool) -> list[np.ndarray]:
    """Point ``r``'s inputs at a window's arrays; returns them, to be kept alive by the caller."""
    keep = [np.ascontiguousarray(a, dtype=float) for a in (win.times, win.q_des, win.qd_des, win.qdd_des,
                                                           win.dist_b, win.dist_a)]
    noise = None if win.noise is None else np.ascontiguousarray(win.noise)
    r.inp.k0 = win.k0
    r.inp.times, r.inp.q_des, r.inp.qd_des, r.inp.qdd_des = (ptr(a) for a in keep[:4])
    r.inp.dist_b, r.inp.dist_a = (ptr(keep[4]), ptr(keep[5])) if disturbed else (None, None)
    r.inp.noise = ptr(noise)
    return keep + [noise]


def run_single(p, d, rows: np.ndarray, stop, fill_window, progress, every: int) -> None:
    """:func:`~twoarm_mj.loop.reference.run_reference`'s contract, run by loop.c."""
    lib = load()
    r = layout.Run()
    cdata = None if p.controller_model is None else p.initial_data(p.controller_model)
    fill(r, p, cdata)
    disturbed = bool(p.cfg.disturbance.leader or p.cfg.disturbance.follower)
    m_ptr, d_ptr, r_ref = p.model._address, d._address, ctypes.byref(r)
    for win in p.windows():
        fill_window(win)
        keep = set_window(r, win, disturbed)  # noqa: F841 - alive for the C call
        r.inp.rows = ptr(rows[win.k0:])
        k1 = win.k0 + len(win.times)
        code = lib.tm_run_steps(m_ptr, d_ptr, r_ref, k1)
        stop.done = r.res.done
        if code:
            stop.code, stop.value = code, r.res.value
            return
        if progress is not None and k1 < p.steps and k1 // every > win.k0 // every:
            progress(stop.done, p.steps)
