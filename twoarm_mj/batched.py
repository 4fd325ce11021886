"""Many runs at once on one MuJoCo batch, with the single run's control laws.

All points of a :class:`BatchedRun` share a model layout, timestep, step count, integrator,
follower law and backend; each simulation runs on its own compiled model (``set_models``), so
masses, lengths, stiffness, bases and gravity may differ per point.

With the compiled loop (``sim.backend``, :mod:`twoarm_mj.native.batch`) every point runs the
single run's own C control step on MuJoCo's batch thread pool, and its summary equals the
single run's bit for bit. The rest of this docstring describes the Python reference path,
which :func:`~twoarm_mj.native.batch.run_native` mirrors aggregate for aggregate. Each
control step:

1. the batch's persistent simulations sit at the position and velocity stages of their
   current state (``step(stage=mjSTAGE_VEL)``; the next step continues from them, so these
   stages cost nothing extra);
2. the terms of :mod:`twoarm_mj.dynamics` are read from bound fields along the batch axis
   (:mod:`twoarm_mj.batched_terms`); with a ``controller_model`` the controllers read theirs
   from a second batch of their own models set to the measured state, and the force through
   the batched sensor model of :mod:`twoarm_mj.sensing`;
3. :mod:`twoarm_mj.leader` and :mod:`twoarm_mj.follower` give the torques, unchanged, clipped
   by any torque limits;
4. per-point aggregates (peaks, last time outside each settling band, divergence, and the
   lambda_2 of the stability test) are updated in place: memory is O(points), never
   O(points x steps).

lambda_2 (Eq. 19, :mod:`twoarm_mj.lyapunov`) is streamed: Q comes from the same terms the laws
use, which under an exact model is the physics' own X'' + C X' + G X (the closed loops of
notes/control-laws.md), and Q(t,0,0) from :func:`twoarm_mj.error_system.desired_motion_q`,
computed once per distinct scene, task, law and disturbance (a gain sweep has one). Rows where
||X|| + ||Y|| is below NOISE_FLOOR of its running peak are left out.

On this path a point's summary equals the single run's to about 1e-12, not bit for bit: the
Jacobians come from cdof rather than ``mj_jacSite``, and H_b*^-1 J_g^T F from LAPACK rather
than MuJoCo's factorisation, which rounds differently.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time as _time
from typing import Callable, Sequence

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj import native
from twoarm_mj.config import Config
from twoarm_mj.disturbance import disturbance_series
from twoarm_mj.follower import feedforward, follower_torque
from twoarm_mj.error_system import desired_motion_q
from twoarm_mj.kinematics import initial_state, leader_ik, tip_along
from twoarm_mj.lyapunov import NOISE_FLOOR
from twoarm_mj.leader import leader_acceleration, leader_torque, reaction_acceleration
from twoarm_mj.batched_terms import BatchTerms
from twoarm_mj.native.batch import run_native
from twoarm_mj.metrics import POSITION_BAND, Summary, force_band, make_summary, model_mismatch
from twoarm_mj.runner import (BAD_WARNINGS, BAD_TORQUE, CROSSED, FORCE, MUJOCO_WARNING, NEAR_SINGULAR, NON_FINITE,
                              VELOCITY, Divergence, divergence_reason)
from twoarm_mj.scene import SceneIndex, build_model
from twoarm_mj.sensing import NOISE_WINDOW, BatchSensor, BatchTorqueLimits
from twoarm_mj.trajectory import cubic

__all__ = ["BatchedRun", "layout_key"]

_WINDOW = NOISE_WINDOW  # steps of disturbance signals generated at a time (O(points x window) memory)
_Q0_BUDGET = 256 * 2**20  # bytes of Q(t,0,0) series kept for streaming lambda_2


def layout_key(cfg: Config) -> tuple:
    """Points with equal keys can share one Batch."""
    steps = max(1, int(round(cfg.sim.duration / cfg.sim.period)))
    return (cfg.sim.timestep, cfg.sim.period, steps, cfg.sim.integrator.value, cfg.follower.law.value,
            cfg.sim.backend.value)


def _decimated(kept: list, times: np.ndarray, period: float) -> dict[str, np.ndarray]:
    """Columns of the decimated rows: point (index in the batch), step, time, F, E, tracking error."""
    if not kept:
        return {}
    points = np.concatenate([p for p, *_ in kept])
    steps = np.concatenate([np.full(len(p), k) for p, k, *_ in kept])
    F = np.concatenate([f for _, _, f, _, _ in kept])
    E = np.concatenate([e for _, _, _, e, _ in kept])
    out = {"point": points, "step": steps, "time": times[steps]}
    out.update({f"force_{a}": F[:, i] for i, a in enumerate(("x", "y", "phi"))})
    out.update({f"error_q{i + 1}": E[:, i] for i in range(3)})
    out["tracking_error"] = np.concatenate([t for *_, t in kept])
    return out


def _mujoco_warning(warning: np.ndarray, warn0: np.ndarray) -> str | None:
    """The single run's text for MuJoCo's warning counters (mjNWARNING, [lastinfo, number])."""
    for w, what in BAD_WARNINGS.items():
        if warning[w, 1] > warn0[w]:
            return f"MuJoCo warning: {what} at dof {warning[w, 0]}"
    return None


class BatchedRun:
    """The points of one layout (see :func:`layout_key`) as one batch.

    Args:
        configs: the points' configs, all with the same :func:`layout_key`.
        nthread: the batch's threads (0: all CPUs).
        trace_every: keep every n-th row of each point's force, joint error and tracking error
            in ``self.decimated`` (0: none; memory O(points x steps / n)).
    """

    def __init__(self, configs: Sequence[Config], *, nthread: int = 0, trace_every: int = 0):
        if not configs:
            raise ValueError("a batch needs at least one config")
        keys = {layout_key(c) for c in configs}
        if len(keys) != 1:
            raise ValueError(f"configs of one batch must share timestep, steps, integrator and law, got {keys}")
        self.configs = list(configs)
        cfg0 = self.configs[0]
        self.steps = layout_key(cfg0)[2]
        self.substeps = cfg0.sim.substeps
        self.law = cfg0.follower.law
        self.models = models = [build_model(c) for c in self.configs]
        self.model = models[0]
        self.index = ix = SceneIndex.of(self.model)
        n = len(models)
        self.native = native.use_native(cfg0)
        self.times = np.round(np.arange(self.steps) * cfg0.sim.period, 12)
        stack = lambda f: np.array([f(c) for c in self.configs], dtype=float)  # noqa: E731
        starts = [initial_state(c) for c in self.configs]
        self.q_b0, self.q_a0 = np.array([s[0] for s in starts]), np.array([s[1] for s in starts])
        self.q_goal = np.array([leader_ik(c.task.object_goal, c) for c in self.configs])
        self.nthread = nthread
        if not self.native:  # the compiled loop makes its own batch (twoarm_mj.native.batch)
            self.batch = mjbatch.Batch(self.model, nsim=n, nthread=nthread, persistent=True)
            self.batch.set_models(models)
            qpos, qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
            qpos[:, ix.qpos_b], qpos[:, ix.qpos_a] = self.q_b0, self.q_a0
            qvel[:] = 0.0
        self.move_time = stack(lambda c: c.task.move_time)
        self.kpb, self.kdb = stack(lambda c: c.leader.kp), stack(lambda c: c.leader.kd)
        self.kpf, self.kdf = stack(lambda c: c.follower.kp), stack(lambda c: c.follower.kd)
        self.kpp = stack(lambda c: c.scene.gripper_stiffness)
        self.rest_phi = np.array([m.tendon_lengthspring[ix.tendon_phi][0] for m in models])
        self.yaw_b = stack(lambda c: math.radians(c.scene.leader_base.yaw_deg))
        self.det_scale = stack(lambda c: 1.0 / (c.scene.links[0].length * c.scene.links[1].length))
        self.vmax = stack(lambda c: c.sim.max_joint_velocity)
        self.fmax = stack(lambda c: c.sim.max_force)
        self.det_tol = stack(lambda c: c.sim.singular_tolerance)
        self.band = stack(force_band)
        self.lengths = tuple(stack(lambda c, i=i: c.scene.links[i].length) for i in range(3))
        self.origin_b = stack(lambda c: (c.scene.leader_base.x, c.scene.leader_base.y))
        self.half_object = stack(lambda c: c.scene.object.length / 2)
        self.disturbed = any(c.disturbance.leader or c.disturbance.follower for c in self.configs)
        self.belief = self.belief_batch = self.beliefs = self.cmodels = None
        if any(c.controller_model is not None for c in self.configs):
            self.beliefs = [c if c.controller_model is None else c.model_copy(update={"scene": c.controller_model})
                            for c in self.configs]
            self.cmodels = [build_model(c) for c in self.beliefs]
            if not self.native:
                self.belief_batch = mjbatch.Batch(self.cmodels[0], nsim=n, nthread=nthread, persistent=True)
                self.belief_batch.set_models(self.cmodels)
                self.belief = BatchTerms(self.belief_batch, self.cmodels[0],
                                         np.array([c.scene.gripper_stiffness for c in self.beliefs], float),
                                         np.array([cm.tendon_lengthspring[ix.tendon_phi][0] for cm in self.cmodels]))
        # streamed lambda_2 takes Q from the laws' terms, which is the physics only when the
        # controllers know the plant and read its force as it is
        self.exact = np.array([c.controller_model is None and c.sensing == type(c.sensing)() and
                               c.actuation == type(c.actuation)() for c in self.configs])
        self._desired_motion_terms(models)
        self.lambda_2 = np.full(n, np.nan)
        self.trace_every = int(trace_every)
        self.decimated: dict[str, np.ndarray] | None = None

    def _desired_motion_terms(self, models) -> None:
        """Q(t,0,0) for every row, once per distinct (scene, task, law, disturbance)."""
        keys, self.q0_group, firsts = {}, np.zeros(len(self.configs), np.int64), []
        for i, c in enumerate(self.configs):
            key = json.dumps([c.scene.model_dump(mode="json"), c.task.model_dump(mode="json"),
                              c.disturbance.model_dump(mode="json")], sort_keys=True)
            if key not in keys:
                keys[key] = len(firsts)
                firsts.append(i)
            self.q0_group[i] = keys[key]
        if len(firsts) * self.steps * 6 * 8 > _Q0_BUDGET:
            self.q0 = None  # too many distinct desired motions to keep: lambda_2 is not streamed
            return
        ix = self.index
        self.q0 = np.stack([desired_motion_q(
            self.configs[i], models[i], ix, self.times,
            disturbance_series(self.configs[i].disturbance, "leader", self.times),
            disturbance_series(self.configs[i].disturbance, "follower", self.times), grid_step=0.005)
            for i in firsts])

    def disturbances(self, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """D_b, D_a (n, window, 3) for steps k0 .. k0 + window, from the single run's function."""
        t = self.times[k0:k0 + _WINDOW]
        d_b = np.stack([disturbance_series(c.disturbance, "leader", t) for c in self.configs])
        d_a = np.stack([disturbance_series(c.disturbance, "follower", t) for c in self.configs])
        return d_b, d_a

    def run(self, *, progress: Callable[[int, int], None] | None = None, every: int = 500) -> list[Summary]:
        """Run every point to its end or its divergence; one Summary per point, in order."""
        # MuJoCo's warnings (also those raised on the batch's threads) are counted per point and
        # named in its reason; their text would only interleave with the progress bar
        mujoco.set_mju_user_warning(lambda text: None)
        try:
            if self.native:
                out = run_native(self, nthread=self.nthread, progress=progress, every=every)
            else:
                out = self._run_python(progress, every)
        finally:
            mujoco.set_mju_user_warning(None)
        if progress is not None:
            progress(self.steps, self.steps)
        self.lambda_2 = out["lambda_2"]
        if self.trace_every:
            self.decimated = _decimated(out["kept"], self.times, self.configs[0].sim.period)
        backend = "native" if self.native else "python"
        return [dataclasses.replace(self._summary(i, out), saturated_steps=int(out["saturated"][i]),
                                    model_mismatch=model_mismatch(c), backend=backend)
                for i, c in enumerate(self.configs)]

    def _run_python(self, progress, every: int) -> dict:
        """The Python reference path; the per-point aggregates as :func:`run_native` returns them."""
        b, ix, m = self.batch, self.index, self.model
        n = b.nsim
        ctrl = b.bind("ctrl")
        terms = BatchTerms(b, m, self.kpp, self.rest_phi)
        sensor, limits = BatchSensor(self.configs, self.steps), BatchTorqueLimits(self.configs)
        saturated = np.zeros(n, np.int64)
        if self.belief is not None:
            self.belief_batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        alive = np.ones(n, bool)
        done = np.zeros(n, np.int64)  # rows recorded per point
        code = np.zeros(n, np.int64)
        code_value = np.zeros(n)
        det0 = None
        peak = np.zeros(n)  # running peak of ||X|| + ||Y||
        kept: list = []  # decimated rows, when asked
        max_f, max_track, max_joint = np.full(n, -np.inf), np.full(n, -np.inf), np.full(n, -np.inf)
        last_f = np.full(n, -1)
        last_p = np.full(n, -1)
        final_f, final_track = np.zeros(n), np.zeros(n)
        warn0 = b.warning[:, :, 1].copy()  # [lastinfo, number] per warning
        bad = [int(w) for w in BAD_WARNINGS]
        b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        start = _time.perf_counter()
        for k in range(self.steps):
            if k % _WINDOW == 0:
                d_b_win, d_a_win = self.disturbances(k) if self.disturbed else (None, None)
            t = self.times[k]
            plant = terms.update()
            q_b, qd_b, qd_a = plant.qpos[:, ix.qpos_b], plant.qd_b, plant.qd_a
            p_o = plant.site[:, ix.site_object]
            if self.belief is not None:  # the controllers' models at the measured state
                self.belief_batch.qpos[:], self.belief_batch.qvel[:] = plant.qpos, plant.qvel
                self.belief_batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
                ctl = self.belief.update()
            else:
                ctl = plant
            F, Fd = sensor.read(k, plant.F, ctl.Fd) if sensor.active else (plant.F, ctl.Fd)
            q_d, qd_d, qdd_d = cubic(self.q_b0, self.q_goal, self.move_time, np.full(n, t))
            e, e_dot = q_b - q_d, qd_b - qd_d
            u_b = leader_acceleration(e, e_dot, qdd_d, self.kpb, self.kdb)
            tau_b = leader_torque(ctl.H_b, ctl.C_b, u_b)
            det = np.linalg.det(ctl.J_a) * self.det_scale
            if det0 is None:
                det0 = det.copy()
            react = reaction_acceleration(ctl.H_b, ctl.J_g, F)
            a_ff = feedforward(self.law, react, ctl.J_g, ctl.Jd_g, u_b, qd_b)
            with np.errstate(all="ignore"):
                tau_a = follower_torque(ctl.H_a, ctl.C_a, ctl.J_a, ctl.Jd_a, qd_a, F, Fd, a_ff, ctl.kpp, self.kpf,
                                        self.kdf)
                if limits.active:
                    tau_b, tau_a, n_b, n_a = limits.apply(tau_b, tau_a)
                    saturated += alive & ((n_b > 0) | (n_a > 0))
                if self.q0 is not None:
                    d_b = d_a = None
                    if self.disturbed:
                        d_b, d_a = d_b_win[:, k % _WINDOW], d_a_win[:, k % _WINDOW]
                    ratio, peak = self._lambda_2_row(k, e, e_dot, plant.F, plant.Fd, react, a_ff, u_b, qd_b, plant.J_g,
                                                     plant.Jd_g, plant.J_a, plant.H_b, plant.H_a, d_b, d_a, peak)
            # aggregates of row k for the points still running
            F = plant.F  # the aggregates and checks are on the true force, as in the single run
            f_norm = np.linalg.norm(F, axis=1)
            tip, a3 = tip_along(q_d, self.lengths, self.origin_b, self.yaw_b)  # desired object centre
            x_des = tip + self.half_object[:, None] * np.stack([np.cos(a3), np.sin(a3)], axis=-1)
            track = np.linalg.norm(p_o[:, :2] - x_des, axis=1)
            a = alive
            max_f[a] = np.fmax(max_f[a], f_norm[a])
            max_track[a] = np.fmax(max_track[a], track[a])
            max_joint[a] = np.fmax(max_joint[a], np.abs(e[a]).max(axis=1))
            last_f[a & ~(f_norm <= self.band)] = k
            last_p[a & ~(track <= POSITION_BAND)] = k
            final_f[a], final_track[a] = f_norm[a], track[a]
            if self.trace_every and k % self.trace_every == 0:
                kept.append((np.flatnonzero(a), k, F[a], e[a], track[a]))
            if self.q0 is not None:
                self.lambda_2[a] = np.fmax(self.lambda_2[a], ratio[a])
            done[a] = k + 1
            new = self._check(plant.qpos, plant.qvel, F, tau_b, tau_a, det, det0, code, code_value) & a
            alive = a & ~new
            if not alive.any():
                break
            if self.disturbed:
                w = k % _WINDOW
                tau_b = tau_b + d_b_win[:, w]
                tau_a = tau_a + d_a_win[:, w]
            ctrl[:, ix.ctrl_b] = tau_b
            ctrl[:, ix.ctrl_a] = tau_a
            b.step(ids=None if alive.all() else np.flatnonzero(alive), nstep=self.substeps,
                   stage=mujoco.mjtStage.mjSTAGE_VEL)
            warned = alive & (b.warning[:, bad, 1] > warn0[:, bad]).any(axis=1)  # e.g. a zeroed bad ctrl
            code[warned] = MUJOCO_WARNING
            alive &= ~warned
            if progress is not None and (k + 1) % every == 0:
                progress(k + 1, self.steps)
        wall = _time.perf_counter() - start
        self.lambda_2[~self.exact] = np.nan
        return {"done": done, "code": code, "value": code_value, "max_f": max_f, "final_f": final_f,
                "last_f": last_f, "last_p": last_p, "max_track": max_track, "final_track": final_track,
                "max_joint": max_joint, "saturated": saturated, "lambda_2": self.lambda_2,
                "warned": [_mujoco_warning(b.warning[i], warn0[i]) for i in range(n)], "kept": kept, "wall": wall}

    def _lambda_2_row(self, k, e, e_dot, F, Fd, react, a_ff, u_b, qd_b, J_g, Jd_g, J_a, H_b, H_a, d_b, d_a, peak):
        """||Q - Q(t,0,0)|| / (||X|| + ||Y||) of row k (NaN below the noise floor), new peak."""
        mv = lambda A, x: (A @ x[..., None])[..., 0]  # noqa: E731
        q_e = react.copy()
        q_f = self.kpp * (a_ff - mv(J_g, u_b + react) - mv(Jd_g, qd_b))
        if d_b is not None:  # the disturbances' share (notes/control-laws.md)
            hb = np.linalg.solve(H_b, d_b[..., None])[..., 0]
            q_e += hb
            q_f += self.kpp * (mv(J_a, np.linalg.solve(H_a, d_a[..., None])[..., 0]) - mv(J_g, hb))
        dq = np.hstack([q_e, q_f]) - self.q0[self.q0_group, k]
        scale = np.hypot(np.linalg.norm(e, axis=1), np.linalg.norm(F, axis=1)) + \
            np.hypot(np.linalg.norm(e_dot, axis=1), np.linalg.norm(Fd, axis=1))
        peak = np.fmax(peak, scale)
        ratio = np.where(scale > NOISE_FLOOR * peak, np.linalg.norm(dq, axis=1) / scale, np.nan)
        return ratio, peak

    def _check(self, qpos, qvel, F, tau_b, tau_a, det, det0, code, value) -> np.ndarray:
        """Mark points that diverge at this row (the single run's checks, in its order)."""
        with np.errstate(invalid="ignore"):
            vel = np.abs(qvel).max(axis=1)
            force = np.abs(F).max(axis=1)
            finite_q = np.isfinite(qpos.sum(axis=1))
            bad_vel = ~((vel <= self.vmax) & finite_q)
            nonfinite = bad_vel & ~(np.isfinite(vel) & finite_q)
            bad_force = ~bad_vel & ~(force <= self.fmax)
            near = np.abs(det) < self.det_tol
            bad_det = ~bad_vel & ~bad_force & (near | (det * det0 < 0))
            bad_tau = ~bad_vel & ~bad_force & ~bad_det & ~(np.isfinite(tau_b.sum(axis=1)) &
                                                           np.isfinite(tau_a.sum(axis=1)))
        fresh = code == 0
        for mask, c, v in ((nonfinite, NON_FINITE, 0.0), (bad_vel & ~nonfinite, VELOCITY, vel),
                           (bad_force, FORCE, force), (bad_det & near, NEAR_SINGULAR, det),
                           (bad_det & ~near, CROSSED, det), (bad_tau, BAD_TORQUE, 0.0)):
            sel = mask & fresh
            code[sel] = c
            value[sel] = v[sel] if isinstance(v, np.ndarray) else v
        return (code != 0) & fresh

    def _summary(self, i: int, out: dict) -> Summary:
        """Point i's summary from the aggregates of :meth:`run` (one array per name)."""
        done, code, value, warned = out["done"][i], out["code"][i], out["value"][i], out["warned"][i]
        last_f, last_p, wall = out["last_f"][i], out["last_p"][i], out["wall"] / len(self.configs)
        cfg = self.configs[i]
        times = self.times
        divergence = None
        if code:  # as the single run: MuJoCo's own account first, then the detector's
            reason = warned or divergence_reason(int(code), float(value), cfg.sim.max_joint_velocity,
                                                 cfg.sim.max_force, cfg.sim.singular_tolerance)
            divergence = Divergence(float(times[done - 1]), int(done - 1), reason)

        def settle(last):
            if last < 0:
                return float(times[0])
            return None if last == done - 1 else float(times[last + 1])

        finite = lambda x: float(x) if np.isfinite(x) else float("nan")  # noqa: E731
        return make_summary(cfg, steps=int(done), divergence=divergence, t_force=settle(last_f),
                            t_pos=settle(last_p), max_force=finite(out["max_f"][i]),
                            final_force=float(out["final_f"][i]), max_tracking=finite(out["max_track"][i]),
                            final_tracking=float(out["final_track"][i]), max_joint=finite(out["max_joint"][i]),
                            wall_time=wall)
