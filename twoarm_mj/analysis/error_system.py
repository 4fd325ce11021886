"""The coupled error system of Eq. 18, reconstructed from a run (docs/control-laws.md).

    X = [E; F],  Y = X' = [E'; F'],  X'' + C X' + G X = Q(t, X, Y)

- X and Y come straight from the trace.
- X'' is the physics' own: MuJoCo's forward dynamics at each recorded state under the torques
  that were applied there (law + disturbance), run for all rows at once on
  ``mujoco.batch.Batch``. E'' = q_b'' - q_d''; F'' = K_pp (x_a'' - x_g'') from ``framelinacc``
  / ``frameangacc`` sensors on ``follower_ee`` and ``grasp`` (added to an analysis copy of the
  scene only, so the plant never pays for them). No finite differences: Q is exact at the
  sample instants, free of the zero-order hold's O(dt) smear.
- Q(t, 0, 0) is Q on the desired motion (E = E' = 0, F = F' = 0): the leader on q_d(t) and the
  follower holding the grasp point without force. There
      Q_E = H_b*^-1 D_b
      Q_F = K_pp (a_ff - J_g q_d'' - J_g' q_d') - K_pp J_g H_b*^-1 D_b + K_pp J_a H_a^-1 D_a
  with a_ff = 0 for the ``paper`` law and J_g q_d'' + J_g' q_d' for ``decoupled``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.model.config import Config
from twoarm_mj.model.kinematics import follower_ik, grasp_pose, initial_state, leader_ik, phi_offset
from twoarm_mj.loop.result import RunResult
from twoarm_mj.loop.trace import CHUNK, Trace
from twoarm_mj.model.scene import SceneIndex, build_spec
from twoarm_mj.model.trajectory import cubic

__all__ = ["ErrorSystem", "reconstruct", "reconstruct_chunks", "state", "DesiredMotion", "desired_motion_q"]

_SENSORS = (("acc_a", "framelinacc", "follower_ee"), ("acc_g", "framelinacc", "grasp"),
            ("alpha_a", "frameangacc", "follower_ee"), ("alpha_g", "frameangacc", "grasp"))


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


def _analysis_model(cfg: Config) -> mujoco.MjModel:
    spec = build_spec(cfg)
    for name, kind, site in _SENSORS:
        sensor = spec.add_sensor(name=name, type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"))
        sensor.objtype = mujoco.mjtObj.mjOBJ_SITE
        sensor.objname = site
    return spec.compile()


def _accelerations(model: mujoco.MjModel, ix: SceneIndex, tr: Trace) -> tuple[np.ndarray, np.ndarray]:
    """(q_b'', x_a'' - x_g'') at every row, from MuJoCo's forward dynamics at the recorded state."""
    n = len(tr)
    b = mjbatch.Batch(model, nsim=n, nthread=0)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    qpos[:, ix.qpos_b], qpos[:, ix.qpos_a] = tr["leader_q"], tr["follower_q"]
    qvel[:, ix.dof_b], qvel[:, ix.dof_a] = tr["leader_qd"], tr["follower_qd"]
    ctrl[:, ix.ctrl_b] = tr["tau_leader"] + tr["dist_leader"]
    ctrl[:, ix.ctrl_a] = tr["tau_follower"] + tr["dist_follower"]
    qacc, sens = b.bind("qacc"), b.bind("sensordata")
    mujoco.set_mju_user_warning(lambda text: None)  # a diverged run's last rows may be bad: the run said so
    try:
        b.forward()
    finally:
        mujoco.set_mju_user_warning(None)
    adr = {name: model.sensor(name).adr[0] for name, _, _ in _SENSORS}
    rel = np.empty((n, 3))
    # both linear accelerations carry the same gravity offset, which cancels in the difference
    rel[:, :2] = sens[:, adr["acc_a"]:adr["acc_a"] + 2] - sens[:, adr["acc_g"]:adr["acc_g"] + 2]
    rel[:, 2] = sens[:, adr["alpha_a"] + 2] - sens[:, adr["alpha_g"] + 2]
    return qacc[:, ix.dof_b].copy(), rel


class DesiredMotion:
    """Q(t, 0, 0) on the desired motion of a run of ``n`` rows, for any of its rows.

    Q(t, 0, 0) is affine in the disturbances, with matrices that depend only on the desired
    configuration, which moves smoothly: H_b*^-1, J_g, J_g' and J_a H_a^-1 are evaluated with
    MuJoCo every ``grid_step`` seconds of the move (once for the rest, where q_d is constant) and
    interpolated linearly to a row, then applied to the row's exact q_d'', q_d' and D(t).
    """

    def __init__(self, cfg: Config, model: mujoco.MjModel, ix: SceneIndex, n: int, grid_step: float):
        self.cfg, self.kpp = cfg, np.asarray(cfg.scene.gripper_stiffness)
        self.paper, self.follower = cfg.follower.law == "paper", bool(cfg.disturbance.follower)
        self.active = self.paper or bool(cfg.disturbance.leader) or self.follower
        self.q_b0, self.q_goal = initial_state(cfg)[0], leader_ik(cfg.task.object_goal, cfg)
        if not self.active:
            return
        period = cfg.sim.period
        stride = max(1, int(round(grid_step / period)))
        held = int(np.ceil(cfg.task.move_time / period)) + 1  # the first row with q_d at rest: times[k] >= T
        while held > 0 and np.round((held - 1) * period, 12) >= cfg.task.move_time:
            held -= 1
        grid = np.unique(np.concatenate([np.arange(0, min(held, n), stride), [min(held, n - 1), n - 1]]))
        self.grid_times = np.round(grid * period, 12)
        q_d, qd_d, _ = cubic(self.q_b0, self.q_goal, cfg.task.move_time, self.grid_times)
        mats = np.zeros((len(grid), 4, 3, 3))  # H_b*^-1, J_g, J_g', J_a H_a^-1
        data = mujoco.MjData(model)
        M = np.zeros((model.nv, model.nv))
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

        def planar(dofs):
            return np.vstack([jp[:2], jr[2:]])[:, dofs]

        for i in range(len(grid)):
            data.qpos[ix.qpos_b], data.qvel[ix.dof_b] = q_d[i], qd_d[i]
            if self.follower:  # holding the grasp point without force, x_a = x_g
                q_a = follower_ik(grasp_pose(q_d[i], cfg), cfg)
                q_a[2] = -phi_offset(cfg) + q_d[i].sum() - q_a[0] - q_a[1]
                data.qpos[ix.qpos_a] = q_a
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            mujoco.mj_fullM(model, data, M)
            mats[i, 0] = np.linalg.inv(M[ix.dof_b, ix.dof_b])
            mujoco.mj_jacSite(model, data, jp, jr, ix.site_grasp)
            mats[i, 1] = planar(ix.dof_b)
            mujoco.mj_jacDot(model, data, jp, jr, data.site_xpos[ix.site_grasp], ix.body_grasp)
            mats[i, 2] = planar(ix.dof_b)
            if self.follower:
                mujoco.mj_jacSite(model, data, jp, jr, ix.site_ee_a)
                mats[i, 3] = planar(ix.dof_a) @ np.linalg.inv(M[ix.dof_a, ix.dof_a])
        self.flat = mats.reshape(len(grid), -1)

    def q0(self, times: np.ndarray, dist_b: np.ndarray, dist_a: np.ndarray) -> np.ndarray:
        """Q(t, 0, 0) (N, 6) at rows of the run with these times [s] and disturbances (N, 3) [N m]."""
        n = len(times)
        if not self.active:
            return np.zeros((n, 6))
        _, qd_d, qdd_d = cubic(self.q_b0, self.q_goal, self.cfg.task.move_time, times)
        rows = np.stack([np.interp(times, self.grid_times, self.flat[:, j]) for j in range(self.flat.shape[1])],
                        axis=1)
        Hb_inv, J_g, J_g_dot, JaHa_inv = (rows.reshape(n, 4, 3, 3)[:, i] for i in range(4))
        mv = lambda A, x: np.einsum("nij,nj->ni", A, x)  # noqa: E731
        q_e = mv(Hb_inv, dist_b)
        q_f = self.kpp * (mv(JaHa_inv, dist_a) - mv(J_g, q_e))
        if self.paper:  # the leader's commanded motion drives the force loop (Eq. 17)
            q_f -= self.kpp * (mv(J_g, qdd_d) + mv(J_g_dot, qd_d))
        return np.hstack([q_e, q_f])


def desired_motion_q(cfg: Config, model: mujoco.MjModel, ix: SceneIndex, times: np.ndarray,
                     dist_b: np.ndarray, dist_a: np.ndarray, grid_step: float) -> np.ndarray:
    """Q(t, 0, 0) (N, 6) at every row of a run whose rows have ``times`` (see :class:`DesiredMotion`)."""
    return DesiredMotion(cfg, model, ix, len(times), grid_step).q0(times, dist_b, dist_a)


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
    model = _analysis_model(cfg)
    ix = SceneIndex.of(model)
    motion = DesiredMotion(cfg, model, ix, len(tr), grid_step)
    kpp = np.asarray(cfg.scene.gripper_stiffness)
    for _, rows in tr.chunks(size):
        part = Trace(rows)
        times = part["time"]
        _, _, qdd_d = cubic(motion.q_b0, motion.q_goal, cfg.task.move_time, times)
        qacc_b, rel_acc = _accelerations(model, ix, part)
        X, Y, C, G = state(part, cfg)
        Xdd = np.hstack([qacc_b - qdd_d, kpp * rel_acc])
        Q0 = motion.q0(times, part["dist_leader"], part["dist_follower"])
        yield ErrorSystem(times, X, Y, Xdd, Xdd + C * Y + G * X, Q0, C, G)


def reconstruct(result: RunResult, *, grid_step: float = 0.005) -> ErrorSystem:
    """Eq. 18 along all of ``result``'s trace at once (see the module docstring)."""
    parts = list(reconstruct_chunks(result, size=max(1, len(result.trace)), grid_step=grid_step))
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return ErrorSystem(cat("time"), cat("X"), cat("Y"), cat("Xdd"), cat("Q"), cat("Q0"), parts[0].C, parts[0].G)
