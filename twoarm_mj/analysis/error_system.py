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

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from twoarm_mj.model.config import Config
from twoarm_mj.model.kinematics import follower_ik, grasp_pose, initial_state, leader_ik, phi_offset
from twoarm_mj.loop.result import RunResult
from twoarm_mj.model.scene import SceneIndex, build_spec
from twoarm_mj.model.trajectory import cubic

__all__ = ["ErrorSystem", "reconstruct", "state", "desired_motion_q"]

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


def _accelerations(model: mujoco.MjModel, ix: SceneIndex, result: RunResult) -> tuple[np.ndarray, np.ndarray]:
    """(q_b'', x_a'' - x_g'') at every row, from MuJoCo's forward dynamics at the recorded state."""
    tr = result.trace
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


def desired_motion_q(cfg: Config, model: mujoco.MjModel, ix: SceneIndex, times: np.ndarray,
                      dist_b: np.ndarray, dist_a: np.ndarray, grid_step: float) -> np.ndarray:
    """Q(t, 0, 0) (N, 6) on the desired motion.

    Q(t, 0, 0) is affine in the disturbances, with matrices that depend only on the desired
    configuration, which moves smoothly: H_b*^-1, J_g, J_g' and J_a H_a^-1 are evaluated with
    MuJoCo every ``grid_step`` seconds of the move (once for the rest, where q_d is constant),
    interpolated linearly to every row, and applied to the exact q_d'', q_d' and D(t) of each
    row.
    """
    n = len(times)
    paper = cfg.follower.law == "paper"
    if not (paper or dist_b.any() or dist_a.any()):
        return np.zeros((n, 6))
    q_b0, _ = initial_state(cfg)
    q_d, qd_d, qdd_d = cubic(q_b0, leader_ik(cfg.task.object_goal, cfg), cfg.task.move_time, times)
    stride = max(1, int(round(grid_step / cfg.sim.period)))
    held = int(np.searchsorted(times, cfg.task.move_time))  # from here on q_d is constant
    grid = np.unique(np.concatenate([np.arange(0, min(held, n), stride), [min(held, n - 1), n - 1]]))
    follower = bool(dist_a.any())
    mats = np.zeros((len(grid), 4, 3, 3))  # H_b*^-1, J_g, J_g', J_a H_a^-1
    data = mujoco.MjData(model)
    M = np.zeros((model.nv, model.nv))
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def planar(dofs):
        return np.vstack([jp[:2], jr[2:]])[:, dofs]

    for i, k in enumerate(grid):
        data.qpos[ix.qpos_b], data.qvel[ix.dof_b] = q_d[k], qd_d[k]
        if follower:  # holding the grasp point without force, x_a = x_g
            q_a = follower_ik(grasp_pose(q_d[k], cfg), cfg)
            q_a[2] = -phi_offset(cfg) + q_d[k].sum() - q_a[0] - q_a[1]
            data.qpos[ix.qpos_a] = q_a
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        mujoco.mj_fullM(model, data, M)
        mats[i, 0] = np.linalg.inv(M[ix.dof_b, ix.dof_b])
        mujoco.mj_jacSite(model, data, jp, jr, ix.site_grasp)
        mats[i, 1] = planar(ix.dof_b)
        mujoco.mj_jacDot(model, data, jp, jr, data.site_xpos[ix.site_grasp], ix.body_grasp)
        mats[i, 2] = planar(ix.dof_b)
        if follower:
            mujoco.mj_jacSite(model, data, jp, jr, ix.site_ee_a)
            mats[i, 3] = planar(ix.dof_a) @ np.linalg.inv(M[ix.dof_a, ix.dof_a])
    flat = mats.reshape(len(grid), -1)
    rows = np.stack([np.interp(times, times[grid], flat[:, j]) for j in range(flat.shape[1])], axis=1)
    Hb_inv, J_g, J_g_dot, JaHa_inv = (rows.reshape(n, 4, 3, 3)[:, i] for i in range(4))
    kpp = np.asarray(cfg.scene.gripper_stiffness)
    mv = lambda A, x: np.einsum("nij,nj->ni", A, x)  # noqa: E731
    q_e = mv(Hb_inv, dist_b)
    q_f = kpp * (mv(JaHa_inv, dist_a) - mv(J_g, q_e))
    if paper:  # the leader's commanded motion drives the force loop (Eq. 17)
        q_f -= kpp * (mv(J_g, qdd_d) + mv(J_g_dot, qd_d))
    return np.hstack([q_e, q_f])


def state(result: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """X = [E; F], Y = X' (N, 6) from the trace, and Eq. 18's gain diagonals C, G (6,)."""
    cfg, tr = result.config, result.trace
    X = np.hstack([tr["error"], tr["force"]])
    Y = np.hstack([tr["error_dot"], tr["force_dot"]])
    C = np.concatenate([cfg.leader.kd, cfg.follower.kd])
    G = np.concatenate([cfg.leader.kp, cfg.follower.kp])
    return X, Y, C, G


def reconstruct(result: RunResult, *, grid_step: float = 0.005) -> ErrorSystem:
    """Eq. 18 along ``result``'s trace (see the module docstring).

    Args:
        grid_step: spacing of the desired-motion matrices behind Q(t, 0, 0) [s].
    """
    cfg, tr = result.config, result.trace
    model = _analysis_model(cfg)
    ix = SceneIndex.of(model)
    times = tr["time"]
    q_b0, _ = initial_state(cfg)
    _, _, qdd_d = cubic(q_b0, leader_ik(cfg.task.object_goal, cfg), cfg.task.move_time, times)
    qacc_b, rel_acc = _accelerations(model, ix, result)
    kpp = np.asarray(cfg.scene.gripper_stiffness)
    X, Y, C, G = state(result)
    Xdd = np.hstack([qacc_b - qdd_d, kpp * rel_acc])
    Q0 = desired_motion_q(cfg, model, ix, times, tr["dist_leader"], tr["dist_follower"], grid_step)
    return ErrorSystem(times, X, Y, Xdd, Xdd + C * Y + G * X, Q0, C, G)

