"""One run on the compiled loop: ``tm_run_steps`` window by window, into the reference's rows."""

from __future__ import annotations

import ctypes

import numpy as np

import twoarm_mj.loop.native.layout as layout
from twoarm_mj.loop.native.build import fill, load, ptr

__all__ = ["NativeLoop", "window_inputs", "apply_inputs"]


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


class NativeLoop:
    """:class:`~twoarm_mj.loop.reference.ReferenceLoop`'s contract, run by loop.c."""

    window = 4000  # steps per C call: a few ms, so that Ctrl-C and progress are seen soon

    def __init__(self, p, d):
        self.lib, self.p, self.d = load(), p, d
        self.r = layout.Run()
        self.cdata = None if p.controller_model is None else p.initial_data(p.controller_model)
        fill(self.r, p, self.cdata)
        self.disturbed = bool(p.cfg.disturbance.leader or p.cfg.disturbance.follower)

    def run_window(self, win, rows: np.ndarray, stop) -> bool:
        keep, pointers = window_inputs(win, self.disturbed)  # noqa: F841 - keep: alive for the C call
        apply_inputs(self.r, pointers)
        self.r.inp.rows = ptr(rows)
        try:
            code = self.lib.tm_run_steps(self.p.model._address, self.d._address, ctypes.byref(self.r),
                                         win.k0 + len(win.times))
        finally:
            stop.done = self.r.res.done  # also when Ctrl-C arrives as the call returns
        if code:
            stop.code, stop.value = code, self.r.res.value
        return bool(code)
