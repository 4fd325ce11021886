"""The 3-D part of a recording: the arms, the object, the grasp point, the gripper spring and
the interaction force, moving with the simulation.

Geoms are grouped by shape (``scene/links``, ``scene/object``, ``scene/bases``), their sizes and
colours logged once and their world poses sent per sample. Poses come from MuJoCo itself,
``mj_kinematics`` replayed on the trace's joint positions after the run, so the hot loop pays
nothing for the 3-D view. The scene is sampled at ``SCENE_RATE`` (100 Hz, every 10 ms of
simulated time, plus the last row); the scalar series keep every step.

The arrow ``/scene/force`` is the force the gripper applies to the object, +F (Eq. 13 and
docs/control-laws.md), drawn at the grasp point at ``ARROW_SCALE`` metres per newton.
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from twoarm_mj.loop.result import RunResult
from twoarm_mj.model.scene import SceneIndex, build_model

__all__ = ["SCENE_RATE", "ARROW_SCALE", "scene_rows", "log_scene"]

SCENE_RATE = 100.0  # [Hz]
MAX_SCENE_SAMPLES = 10_000  # 100 s at SCENE_RATE
ARROW_SCALE = 0.01  # [m/N]


def scene_rows(steps: int, timestep: float) -> np.ndarray:
    """Row indices sampled for the 3-D scene: every 1/SCENE_RATE seconds (or, in a run longer
    than MAX_SCENE_SAMPLES of those, MAX_SCENE_SAMPLES evenly), and the last row."""
    every = max(1, int(round(1.0 / (SCENE_RATE * timestep))), -(-steps // MAX_SCENE_SAMPLES))
    rows = np.arange(0, steps, every)
    return rows if rows[-1] == steps - 1 else np.append(rows, steps - 1)


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def _rgba(rgba: np.ndarray) -> list[int]:
    return [int(round(255 * c)) for c in rgba]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions, broadcasting over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def log_scene(rec: rr.RecordingStream, result: RunResult, indexes_for) -> None:
    """Log the 3-D scene of ``result``; ``indexes_for(rows)`` gives the time columns of rows.

    Geoms are grouped by shape into three entities (``scene/links`` capsules, ``scene/object``
    box, ``scene/bases`` cylinders) with world-frame instance poses per sample: a handful of
    columnar sends instead of one per body.
    """
    cfg, tr = result.config, result.trace
    model = result.model if result.model is not None else build_model(cfg)
    ix = SceneIndex.of(model)
    rows = scene_rows(len(tr), cfg.sim.period)
    n = len(rows)
    caps, boxes, cyls = (np.flatnonzero(model.geom_type == t) for t in
                         (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER))
    # replay MuJoCo's kinematics on the recorded joints (a plain loop: a few hundred samples
    # cost less than setting up a Batch for them)
    data = mujoco.MjData(model)
    geom_xpos, geom_xmat = np.empty((n, model.ngeom, 3)), np.empty((n, model.ngeom, 9))
    body_quat, sites = np.empty((n, model.nbody, 4)), np.empty((n, model.nsite, 3))
    q_b, q_a = tr["leader_q"], tr["follower_q"]
    for i, r in enumerate(rows):
        data.qpos[ix.qpos_b], data.qpos[ix.qpos_a] = q_b[r], q_a[r]
        mujoco.mj_kinematics(model, data)
        geom_xpos[i], geom_xmat[i], body_quat[i], sites[i] = data.geom_xpos, data.geom_xmat, data.xquat, data.site_xpos
    geom_axis = geom_xmat.reshape(n, -1, 3, 3)[:, :, :, 2]
    grasp, tip = sites[:, ix.site_grasp], sites[:, ix.site_ee_a]
    geom_quat = _xyzw(_quat_mul(body_quat[:, model.geom_bodyid], model.geom_quat))  # (n, ngeom, 4)
    colours = [_rgba(c) for c in model.geom_rgba]
    index = indexes_for(rows)
    rec.log("scene", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    rec.log("scene/bases", rr.Cylinders3D(
        lengths=2 * model.geom_size[cyls, 1], radii=model.geom_size[cyls, 0], centers=geom_xpos[0, cyls],
        quaternions=geom_quat[0, cyls], colors=[colours[g] for g in cyls]), static=True)
    half = model.geom_size[caps, 1]
    rec.log("scene/links", rr.Capsules3D.from_fields(
        lengths=2 * half, radii=model.geom_size[caps, 0], colors=[colours[g] for g in caps]), static=True)
    start = geom_xpos[:, caps] - geom_axis[:, caps] * half[None, :, None]  # rerun's capsule starts at its origin
    rec.send_columns("scene/links", indexes=index, columns=rr.Capsules3D.columns(
        translations=start.reshape(-1, 3), quaternions=geom_quat[:, caps].reshape(-1, 4)).partition([len(caps)] * n))
    rec.log("scene/object", rr.Boxes3D.from_fields(
        half_sizes=model.geom_size[boxes], colors=[colours[g] for g in boxes], fill_mode="solid"), static=True)
    rec.send_columns("scene/object", indexes=index, columns=rr.Boxes3D.columns(
        centers=geom_xpos[:, boxes].reshape(-1, 3), quaternions=geom_quat[:, boxes].reshape(-1, 4)
    ).partition([len(boxes)] * n))
    force = np.zeros((n, 3))
    force[:, :2] = tr["force"][rows, :2] * ARROW_SCALE
    rec.log("scene/force", rr.Arrows3D.from_fields(colors=[[230, 60, 40]], radii=[0.012]), static=True)
    rec.send_columns("scene/force", indexes=index, columns=rr.Arrows3D.columns(vectors=force, origins=grasp))
    rec.log("scene/grasp", rr.Points3D.from_fields(colors=[[30, 200, 80]], radii=[0.025]), static=True)
    rec.send_columns("scene/grasp", indexes=index, columns=rr.Points3D.columns(positions=grasp))
    rec.log("scene/spring", rr.LineStrips3D.from_fields(colors=[[40, 180, 80]], radii=[0.006]), static=True)
    rec.send_columns("scene/spring", indexes=index,
                     columns=rr.LineStrips3D.columns(strips=np.stack([tip, grasp], axis=1)).partition([1] * n))
    desired = np.zeros((n, 3))
    desired[:, :2] = tr["leader_pose_des"][rows, :2]
    rec.log("scene/desired_path", rr.LineStrips3D([desired], colors=[[120, 120, 120]], radii=[0.004]),
            static=True)
