"""One run on the compiled loop: ``tm_run_steps`` window by window, into the reference's trace."""

from __future__ import annotations

import ctypes

import numpy as np

import twoarm_mj.loop.native.layout as layout
from twoarm_mj.loop.native.build import fill, load, ptr

__all__ = ["run_single", "window_inputs", "apply_inputs"]

_WINDOW = 4000  # steps per C call: a few ms, so that Ctrl-C and progress are seen soon


def window_inputs(win, disturbed: bool) -> tuple[list, tuple]:
    """A window's arrays (to be kept alive by the caller) and the pointers ``apply_inputs`` sets."""
    keep = [np.ascontiguousarray(a, dtype=float) for a in (win.times, win.q_des, win.qd_des, win.qdd_des,
                                                           win.dist_b, win.dist_a)]
    noise = None if win.noise is None else np.ascontiguousarray(win.noise)
    dist = (ptr(keep[4]), ptr(keep[5])) if disturbed else (None, None)
    return keep + [noise], (win.k0, *(ptr(a) for a in keep[:4]), *dist, ptr(noise))


def apply_inputs(r: layout.Run, pointers: tuple) -> None:
    """Point ``r``'s inputs at a window (``window_inputs``' pointers)."""
    i = r.inp
    i.k0, i.times, i.q_des, i.qd_des, i.qdd_des, i.dist_b, i.dist_a, i.noise = pointers


def run_single(p, d, rows: np.ndarray, stop, fill_window, progress, every: int) -> None:
    """:func:`~twoarm_mj.loop.reference.run_reference`'s contract, run by loop.c."""
    lib = load()
    r = layout.Run()
    cdata = None if p.controller_model is None else p.initial_data(p.controller_model)
    fill(r, p, cdata)
    disturbed = bool(p.cfg.disturbance.leader or p.cfg.disturbance.follower)
    m_ptr, d_ptr, r_ref = p.model._address, d._address, ctypes.byref(r)
    for win in p.windows(_WINDOW):
        fill_window(win)
        keep, pointers = window_inputs(win, disturbed)  # noqa: F841 - keep: alive for the C call
        apply_inputs(r, pointers)
        r.inp.rows = ptr(rows[win.k0:])
        k1 = win.k0 + len(win.times)
        code = lib.tm_run_steps(m_ptr, d_ptr, r_ref, k1)
        stop.done = r.res.done
        if code:
            stop.code, stop.value = code, r.res.value
            return
        if progress is not None and k1 < p.steps and k1 // every > win.k0 // every:
            progress(stop.done, p.steps)
