"""The coupled error system of Eq. 18, reconstructed from a run (docs/control-laws.md).

    X = [E; F],  Y = X' = [E'; F'],  X'' + C X' + G X = Q(t, X, Y)

- X and Y come straight from the trace.
- X'' is the physics' own: MuJoCo's forward dynamics at each recorded state under the torques
  that were applied there (law + disturbance), run for all rows at once on
  ``mujoco.batch.Batch``. E'' = q_b'' - q_d''; F'' = K_pp (x_a'' - x_g'') from the acceleration
  sensors of :mod:`~twoarm_mj.analysis.plant`. No finite differences: Q is exact at the sample
  instants, free of the zero-order hold's O(dt) smear.
- Q(t, 0, 0) is Q on the desired motion (E = E' = 0, F = F' = 0): the leader on q_d(t) and the
  follower holding the grasp point without force. It is affine in the disturbances D(t):
      Q(t, 0, 0) = Q_u(t) + [H_b*^-1 D_b;  K_pp (J_a H_a^-1 D_a - J_g H_b*^-1 D_b)]
  where Q_u(t) is :class:`~twoarm_mj.analysis.coupling.Coupling` at zero error with no
  disturbance, whatever the law and the controllers' model (for the ``paper`` law, Eq. 17's
  -K_pp (J_g q_d'' + J_g' q_d' - J_a' J_a^-1 J_g q_d'); for ``decoupled`` with an exact model, 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.analysis.coupling import Coupling
from twoarm_mj.analysis.plant import analysis_model, coupling_of, relative_acceleration, sensor_addresses
from twoarm_mj.model.config import Config
from twoarm_mj.model.kinematics import follower_ik, grasp_pose, initial_state, leader_ik, phi_offset
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import CHUNK, Trace
from twoarm_mj.model.scene import SceneIndex
from twoarm_mj.model.trajectory import cubic

__all__ = ["ErrorSystem", "reconstruct", "reconstruct_chunks", "state", "DesiredMotion"]

@dataclass(frozen=True)
class ErrorSystem:
    """Eq. 18 along a run, one row per trace row.

    Attributes:
        time: (N,) [s].  X, Y, Xdd: (N, 6) [E (rad); F (N, N, N m)] and derivatives.
        Q: (N, 6) X'' + C X' + G X.  Q0: (N, 6) Q(t, 0, 0).
        C, G: (6,) diagonals of Eq. 18's gain matrices.
    """

    time: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    Xdd: np.ndarray
    Q: np.ndarray
    Q0: np.ndarray
    C: np.ndarray
    G: np.ndarray


BATCH = 2048  # rows per forward pass: a Batch holds one MjData (~4 KB) per row


def _accelerations(model: mujoco.MjModel, ix: SceneIndex, tr: Trace) -> tuple[np.ndarray, np.ndarray]:
    """(q_b'', x_a'' - x_g'') at every row, from MuJoCo's forward dynamics at the recorded state,
    BATCH rows at a time on one ``mujoco.batch.Batch``."""
    n = len(tr)
    b = mjbatch.Batch(model, nsim=max(1, min(n, BATCH)), nthread=0)
    qpos, qvel, ctrl, qacc, sens = (b.bind(name) for name in ("qpos", "qvel", "ctrl", "qacc", "sensordata"))
    adr = sensor_addresses(model)
    out_qacc, out_rel = np.empty((n, 3)), np.empty((n, 3))
    columns = {name: tr[name] for name in ("leader_q", "follower_q", "leader_qd", "follower_qd", "tau_leader",
                                           "dist_leader", "tau_follower", "dist_follower")}
    mujoco.set_mju_user_warning(lambda text: None)  # a diverged run's last rows may be bad: the run said so
    try:
        for k0 in range(0, n, BATCH):
            rows = slice(k0, min(n, k0 + BATCH))
            m = rows.stop - k0
            qpos[:m, ix.qpos_b], qpos[:m, ix.qpos_a] = columns["leader_q"][rows], columns["follower_q"][rows]
            qvel[:m, ix.dof_b], qvel[:m, ix.dof_a] = columns["leader_qd"][rows], columns["follower_qd"][rows]
            ctrl[:m, ix.ctrl_b] = columns["tau_leader"][rows] + columns["dist_leader"][rows]
            ctrl[:m, ix.ctrl_a] = columns["tau_follower"][rows] + columns["dist_follower"][rows]
            b.forward()
            out_qacc[rows] = qacc[:m, ix.dof_b]
            out_rel[rows] = relative_acceleration(sens[:m], adr)
    finally:
        mujoco.set_mju_user_warning(None)
    return out_qacc, out_rel


class DesiredMotion:
    """Q(t, 0, 0) on the desired motion of a run of ``n`` rows, for any of its rows.

    Q_u(t) and the matrices H_b*^-1, J_g, J_a H_a^-1 (module docstring) are smooth along the
    move: they are evaluated every ``grid_step`` seconds of it, on both sides of its end (where
    q_d'' jumps) and once for the rest, where q_d is constant; interpolated linearly to a row,
    they are applied to the row's exact D(t).
    """

    def __init__(self, cfg: Config, model: mujoco.MjModel, ix: SceneIndex, n: int, grid_step: float,
                 coupling: Coupling | None = None):
        self.cfg, self.kpp = cfg, np.asarray(cfg.scene.gripper_stiffness)
        self.q_b0, self.q_goal = initial_state(cfg)[0], leader_ik(cfg.task.object_goal, cfg)
        period = cfg.sim.period
        stride = max(1, int(round(grid_step / period)))
        held = int(np.ceil(cfg.task.move_time / period)) + 1  # the first row with q_d at rest: times[k] >= T
        while held > 0 and np.round((held - 1) * period, 12) >= cfg.task.move_time:
            held -= 1
        ends = [min(held, n - 1), max(min(held, n) - 1, 0), n - 1]
        grid = np.unique(np.concatenate([np.arange(0, min(held, n), stride), ends]))
        self.grid_times = np.round(grid * period, 12)
        self.rest = int(np.searchsorted(grid, min(held, n - 1)))  # the grid row where q_d comes to rest
        zero = np.zeros((len(grid), 6))
        undisturbed = coupling if coupling is not None else Coupling(cfg, disturbed=False)
        q_u, _ = undisturbed(self.grid_times, zero, zero)
        q_d, qd_d, _ = cubic(self.q_b0, self.q_goal, cfg.task.move_time, self.grid_times)
        mats = np.zeros((len(grid), 3, 3, 3))  # H_b*^-1, J_g, J_a H_a^-1
        data = mujoco.MjData(model)
        M = np.zeros((model.nv, model.nv))
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

        def planar(dofs):
            return np.vstack([jp[:2], jr[2:]])[:, dofs]

        for i in range(len(grid)):
            data.qpos[ix.qpos_b], data.qvel[ix.dof_b] = q_d[i], qd_d[i]
            # the follower holds the grasp point without force, x_a = x_g, moving with it
            q_a = follower_ik(grasp_pose(q_d[i], cfg), cfg)
            q_a[2] = -phi_offset(cfg) + q_d[i].sum() - q_a[0] - q_a[1]
            data.qpos[ix.qpos_a] = q_a
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_jacSite(model, data, jp, jr, ix.site_grasp)
            mats[i, 1] = planar(ix.dof_b)
            mujoco.mj_jacSite(model, data, jp, jr, ix.site_ee_a)
            J_a = planar(ix.dof_a)
            mujoco.mj_fullM(model, data, M)
            mats[i, 0] = np.linalg.inv(M[ix.dof_b, ix.dof_b])
            mats[i, 2] = J_a @ np.linalg.inv(M[ix.dof_a, ix.dof_a])
        self.flat = np.hstack([q_u, mats.reshape(len(grid), -1)])

    def q0(self, times: np.ndarray, dist_b: np.ndarray, dist_a: np.ndarray) -> np.ndarray:
        """Q(t, 0, 0) (N, 6) at rows of the run with these times [s] and disturbances (N, 3) [N m]."""
        n = len(times)
        rows = np.empty((n, self.flat.shape[1]))
        moving = times < self.grid_times[self.rest]  # at rest, all is as on the grid's first row there
        rows[~moving] = self.flat[self.rest]
        if moving.any():
            rows[moving] = np.stack([np.interp(times[moving], self.grid_times, self.flat[:, j])
                                     for j in range(self.flat.shape[1])], axis=1)
        q_u = rows[:, :6]
        Hb_inv, J_g, JaHa_inv = (rows[:, 6:].reshape(n, 3, 3, 3)[:, i] for i in range(3))
        mv = lambda A, x: np.einsum("nij,nj->ni", A, x)  # noqa: E731
        q_e = mv(Hb_inv, dist_b)
        q_f = self.kpp * (mv(JaHa_inv, dist_a) - mv(J_g, q_e))
        return q_u + np.hstack([q_e, q_f])


def state(tr: Trace, cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """X = [E; F], Y = X' (N, 6) of a trace's rows, and Eq. 18's gain diagonals C, G (6,)."""
    X = np.hstack([tr["error"], tr["force"]])
    Y = np.hstack([tr["error_dot"], tr["force_dot"]])
    C = np.concatenate([cfg.leader.kd, cfg.follower.kd])
    G = np.concatenate([cfg.leader.kp, cfg.follower.kp])
    return X, Y, C, G


def reconstruct_chunks(result: RunResult, *, size: int = CHUNK, grid_step: float = 0.005) -> Iterator[ErrorSystem]:
    """Eq. 18 along ``result``'s trace, ``size`` rows at a time (memory O(size), whatever the run)."""
    cfg, tr = result.config, result.trace
    model = analysis_model(cfg)
    ix = SceneIndex.of(model)
    motion = DesiredMotion(cfg, model, ix, len(tr), grid_step)
    kpp = np.asarray(cfg.scene.gripper_stiffness)
    for _, rows in tr.chunks(size):
        part = Trace(rows)
        times = part["time"]
        _, _, qdd_d = cubic(motion.q_b0, motion.q_goal, cfg.task.move_time, times)
        qacc_b, rel_acc = _accelerations(model, ix, part)
        X, Y, C, G = state(part, cfg)
        Xdd, Q = coupling_of(qacc_b, qdd_d, rel_acc, kpp, X, Y, C, G)
        Q0 = motion.q0(times, part["dist_leader"], part["dist_follower"])
        yield ErrorSystem(times, X, Y, Xdd, Q, Q0, C, G)


def reconstruct(result: RunResult, *, grid_step: float = 0.005) -> ErrorSystem:
    """Eq. 18 along all of ``result``'s trace at once (see the module docstring)."""
    parts = list(reconstruct_chunks(result, size=max(1, len(result.trace)), grid_step=grid_step))
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return ErrorSystem(cat("time"), cat("X"), cat("Y"), cat("Xdd"), cat("Q"), cat("Q0"), parts[0].C, parts[0].G)
