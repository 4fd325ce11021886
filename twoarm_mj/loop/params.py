"""What a loop needs from a config, read once: the one place a config becomes loop parameters.

:class:`LoopParams` compiles the scene, resolves its names, solves the start and goal poses,
and holds the gains, the sensor model, the torque limits and the divergence thresholds. The
inputs that change every step (the desired motion q_d(t), the disturbances D_b(t), D_a(t) and
the sensor noise) are made ``WINDOW`` control steps at a time by :meth:`LoopParams.windows`,
so that their memory does not grow with the run's length; the reference loop, the compiled
single run and the compiled batch all draw the same windows.

The sensor (``sensing``): the controllers get F + bias + noise (white, Gaussian, seeded by
``sensing.seed``), and their own estimate of F', K_pp (J_a qd_a - J_g qd_b), both smoothed
by a first-order filter y += alpha (u - y), alpha = 1 - exp(-T / tau), when
``sensing.filter_tau`` > 0. Torque limits (``actuation``) clip each joint's command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import mujoco
import numpy as np

from twoarm_mj.laws import builtin_laws
from twoarm_mj.model.config import Config
from twoarm_mj.model.disturbance import disturbance_series
from twoarm_mj.model.kinematics import initial_state, leader_ik
from twoarm_mj.model.scene import SceneIndex, build_model
from twoarm_mj.model.trajectory import cubic

__all__ = ["LoopParams", "Window", "WINDOW"]

WINDOW = 500  # control steps of inputs made at a time


@dataclass(frozen=True)
class Window:
    """The inputs of control steps k0 .. k0 + n - 1, each (n, 3) but ``times`` (n,) [s]."""

    k0: int
    times: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    dist_b: np.ndarray  # D_b(t) [N m]
    dist_a: np.ndarray  # D_a(t) [N m]
    noise: np.ndarray | None  # sensor noise [N, N, N m], None without


class LoopParams:
    """One run's parameters (see the module docstring).

    Attributes:
        cfg: the config.  model, index: the compiled plant and its names.
        controller_model: the model the controllers believe in (``controller_model``), or None.
        steps, period, substeps: control steps, control period [s], physics steps per control step.
        q_start, q_goal, q_init_a: (3,) leader start and goal joints, follower start joints [rad].
        kpp, controller_kpp: (3,) plant's and controllers' K_pp; rest_phi, controller_rest_phi:
            rest angle of the rotational gripper spring [rad].
        bias, sigma: (3,) sensor bias and noise std; alpha: filter constant, None without.
        limit_b, limit_a: (3,) torque limits [N m] (inf: none).
        vmax, fmax, det_tol, det_scale: divergence thresholds and 1 / (l1 l2).
    """

    def __init__(self, cfg: Config, *, share_model: bool = False):
        self.cfg = cfg
        # a sweep's compiled batch shares one model among the points of a scene: the compiled loop
        # never writes into it; a single run's model is its own (it is handed out as RunResult.model)
        shared = share_model and builtin_laws(cfg)
        self.model = build_model(cfg, shared=shared)
        self.index = ix = SceneIndex.of(self.model)
        self.period, self.substeps = cfg.sim.period, cfg.sim.substeps
        self.steps = max(1, int(round(cfg.sim.duration / self.period)))
        self.q_start, self.q_init_a, self.q_goal = (q.copy() for q in _poses(cfg))
        self.kpp = np.asarray(cfg.scene.gripper_stiffness, float)
        self.rest_phi = float(self.model.tendon_lengthspring[ix.tendon_phi][0])
        self.yaw_b = math.radians(cfg.scene.leader_base.yaw_deg)
        self.controller_model = None
        self.controller_kpp, self.controller_rest_phi = self.kpp, self.rest_phi
        if cfg.controller_model is not None:
            self.controller_model = build_model(cfg.model_copy(update={"scene": cfg.controller_model}), shared=shared)
            if SceneIndex.of(self.controller_model).key() != ix.key():
                raise ValueError("the controllers' model must have the plant's layout (one MJCF, other values)")
            self.controller_kpp = np.asarray(cfg.controller_model.gripper_stiffness, float)
            self.controller_rest_phi = float(self.controller_model.tendon_lengthspring[ix.tendon_phi][0])
        s, a = cfg.sensing, cfg.actuation
        self.bias, self.sigma = np.asarray(s.force_bias, float), np.asarray(s.force_noise, float)
        self.alpha = 1.0 - math.exp(-self.period / s.filter_tau) if s.filter_tau > 0 else None
        self.limit_b = np.full(3, np.inf) if a.leader_torque_limit is None else np.asarray(a.leader_torque_limit, float)
        self.limit_a = np.full(3, np.inf) if a.follower_torque_limit is None else np.asarray(a.follower_torque_limit,
                                                                                              float)
        self.vmax, self.fmax, self.det_tol = cfg.sim.max_joint_velocity, cfg.sim.max_force, cfg.sim.singular_tolerance
        l1, l2, _ = (link.length for link in cfg.scene.links)
        self.det_scale = 1.0 / (l1 * l2)

    def initial_data(self, model: mujoco.MjModel | None = None) -> mujoco.MjData:
        """A fresh mjData of ``model`` (default: the plant) at the run's initial state, at rest."""
        data = mujoco.MjData(model or self.model)
        data.qpos[self.index.qpos_b], data.qpos[self.index.qpos_a] = self.q_start, self.q_init_a
        return data

    def window_key(self) -> tuple:
        """What :meth:`windows` depends on: runs with equal keys get equal windows. The last
        item is whether the run is disturbed at all."""
        c = self.cfg
        noise = (c.sensing.seed, tuple(self.sigma)) if self.sigma.any() else None
        return (self.steps, self.period, tuple(self.q_start), tuple(self.q_goal), c.task.move_time, noise,
                c.disturbance.model_dump_json(), bool(c.disturbance.leader or c.disturbance.follower))

    def windows(self, size: int = WINDOW) -> Iterator[Window]:
        """The run's inputs, ``size`` steps at a time from step 0 (a fresh, seeded stream per
        call; the values do not depend on ``size``)."""
        cfg = self.cfg
        rng = np.random.default_rng(np.random.SeedSequence([cfg.sensing.seed, 101])) if self.sigma.any() else None
        for k0 in range(0, self.steps, size):
            times = np.round(np.arange(k0, min(k0 + size, self.steps)) * self.period, 12)  # k T, no float fuzz
            q, qd, qdd = cubic(self.q_start, self.q_goal, cfg.task.move_time, times)
            noise = None if rng is None else rng.standard_normal((len(times), 3)) * self.sigma
            yield Window(k0, times, q, qd, qdd, disturbance_series(cfg.disturbance, "leader", times),
                         disturbance_series(cfg.disturbance, "follower", times), noise)


_POSES: dict[str, tuple] = {}


def _poses(cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_start, q_init_a, q_goal): the inverse kinematics of the run's start and goal, once per
    distinct scene and task (a sweep over gains shares them)."""
    key = cfg.scene.model_dump_json() + cfg.task.model_dump_json()
    if key not in _POSES:
        if len(_POSES) > 4096:
            _POSES.clear()
        q_start, q_init_a = initial_state(cfg)
        _POSES[key] = (q_start, q_init_a, leader_ik(cfg.task.object_goal, cfg))
    return _POSES[key]
