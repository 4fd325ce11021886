"""Planar kinematics of the two arms: poses, inverse kinematics and the initial state.

Used only off the hot loop (start/goal IK, initial follower displacement, desired pose of the
whole reference trajectory at once); during a run MuJoCo supplies positions and Jacobians.

Conventions (docs/control-laws.md): a pose is (x, y, phi) in the world's x-y plane.
- Leader (arm b): the object's centre, phi = yaw_b + sum(q_b) (the object continues link 3).
- Grasp point: the object's far end, Le beyond the leader's tip, same phi.
- Follower (arm a): its end point (tip of link 3); its end frame is turned 180 deg from link 3
  so phi_a = yaw_a + sum(q_a) + pi, and phi_a = phi_g when the gripper holds the object
  straight. Angles are never wrapped: the rotational spring sees sum(q_a) - sum(q_b).
- Elbows: inverse kinematics takes the elbow-up branch (elbow at the larger world y), for
  both arms.
"""

from __future__ import annotations

import math

import numpy as np

from twoarm_mj.model.config import BaseConfig, Config
from twoarm_mj.errors import ConfigError

__all__ = ["tip_along", "phi_offset", "leader_object_pose", "grasp_pose", "follower_end_pose", "leader_ik",
           "follower_ik", "initial_state", "check_reachable", "Unreachable"]


class Unreachable(ValueError):
    """A pose no elbow-up solution reaches; ``excess`` is how far out of reach [m]."""

    def __init__(self, message: str, excess: float):
        super().__init__(message)
        self.excess = excess


def _base(b: BaseConfig) -> tuple[np.ndarray, float]:
    return np.array([b.x, b.y]), math.radians(b.yaw_deg)


def _lengths(cfg: Config) -> tuple[float, float, float]:
    return tuple(link.length for link in cfg.scene.links)  # type: ignore[return-value]


def phi_offset(cfg: Config) -> float:
    """phi_a - phi_g - (sum(q_a) - sum(q_b)) [rad], wrapped to (-pi, pi]: the bases' relative heading."""
    d = math.radians(cfg.scene.follower_base.yaw_deg - cfg.scene.leader_base.yaw_deg) + math.pi
    return d - 2 * math.pi * math.ceil((d - math.pi) / (2 * math.pi))


def _tip(q: np.ndarray, lengths, base: BaseConfig) -> tuple[np.ndarray, np.ndarray]:
    """Tip of link 3 (..., 2) [m] and the heading of link 3 (...,) [rad] for joints q (..., 3)."""
    origin, yaw = _base(base)
    return tip_along(q, lengths, origin, yaw)


def tip_along(q: np.ndarray, lengths, origin, yaw) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_tip` with the geometry as arrays that broadcast against q's leading axes.

    Args:
        q: (..., 3) joints [rad].  lengths: three link lengths, each () or (...,) [m].
        origin: (2,) or (..., 2) base position [m].  yaw: () or (...,) base heading [rad].
    """
    origin = np.asarray(origin)
    a1 = yaw + q[..., 0]
    a2 = a1 + q[..., 1]
    a3 = a2 + q[..., 2]
    l1, l2, l3 = lengths
    x = origin[..., 0] + l1 * np.cos(a1) + l2 * np.cos(a2) + l3 * np.cos(a3)
    y = origin[..., 1] + l1 * np.sin(a1) + l2 * np.sin(a2) + l3 * np.sin(a3)
    return np.stack([x, y], axis=-1), a3


def _pose_along(q: np.ndarray, cfg: Config, base: BaseConfig, beyond: float, turn: float) -> np.ndarray:
    tip, a3 = _tip(np.asarray(q, float), _lengths(cfg), base)
    xy = tip + beyond * np.stack([np.cos(a3), np.sin(a3)], axis=-1)
    return np.concatenate([xy, (a3 + turn)[..., None]], axis=-1)


def leader_object_pose(q_b: np.ndarray, cfg: Config) -> np.ndarray:
    """Object-centre pose (..., 3) [m, m, rad] for leader joints q_b (..., 3) [rad]."""
    return _pose_along(q_b, cfg, cfg.scene.leader_base, cfg.scene.object.length / 2, 0.0)


def grasp_pose(q_b: np.ndarray, cfg: Config) -> np.ndarray:
    """Grasp-point pose x_g (..., 3) for leader joints q_b (..., 3)."""
    return _pose_along(q_b, cfg, cfg.scene.leader_base, cfg.scene.object.length, 0.0)


def follower_end_pose(q_a: np.ndarray, cfg: Config) -> np.ndarray:
    """Follower end pose x_a (..., 3), phi_a = yaw_a + sum(q_a) + pi, less whole turns.

    The whole turns are those :func:`phi_offset` wraps away, so that phi_a - phi_g is the
    rotational spring's own angle phi_offset + sum(q_a) - sum(q_b).
    """
    yaw_a, yaw_b = (math.radians(b.yaw_deg) for b in (cfg.scene.follower_base, cfg.scene.leader_base))
    return _pose_along(q_a, cfg, cfg.scene.follower_base, 0.0, phi_offset(cfg) + yaw_b - yaw_a)


def _ik(tip: np.ndarray, heading3: float, lengths, base: BaseConfig, who: str) -> np.ndarray:
    """Elbow-up joints putting link 3's tip at ``tip`` with link-3 heading ``heading3``."""
    origin, yaw = _base(base)
    l1, l2, l3 = lengths
    wrist = np.asarray(tip, float) - l3 * np.array([math.cos(heading3), math.sin(heading3)])
    r = wrist - origin
    dist = float(np.hypot(r[0], r[1]))
    if dist > l1 + l2:
        raise Unreachable(f"{who}: wrist {dist:.4g} m from its base, links 1-2 reach {l1 + l2:.4g} m",
                          dist - (l1 + l2))
    if dist < abs(l1 - l2):
        raise Unreachable(f"{who}: wrist {dist:.4g} m from its base, closer than |l1 - l2| = "
                          f"{abs(l1 - l2):.4g} m", abs(l1 - l2) - dist)
    c2 = np.clip((dist**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    best = None
    for sign in (1.0, -1.0):
        q2 = sign * math.acos(c2)
        q1 = math.atan2(r[1], r[0]) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2)) - yaw
        elbow_y = origin[1] + l1 * math.sin(yaw + q1)
        if best is None or elbow_y > best[0] + 1e-12:
            best = (elbow_y, q1, q2)
    _, q1, q2 = best
    return np.array([q1, q2, heading3 - yaw - q1 - q2])


def leader_ik(object_pose, cfg: Config) -> np.ndarray:
    """Leader joints (3,) [rad] placing the object's centre at ``object_pose`` (x, y, phi)."""
    x, y, phi = object_pose
    tip = np.array([x, y]) - cfg.scene.object.length / 2 * np.array([math.cos(phi), math.sin(phi)])
    return _ik(tip, phi, _lengths(cfg), cfg.scene.leader_base, "leader")


def follower_ik(end_pose, cfg: Config) -> np.ndarray:
    """Follower joints (3,) [rad] placing its end point at ``end_pose`` (x, y, phi_a)."""
    x, y, phi = end_pose
    return _ik(np.array([x, y]), phi - math.pi, _lengths(cfg), cfg.scene.follower_base, "follower")


def initial_state(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (q_b, q_a) at rest with F(0) = F0 (Eq. 13: x_a - x_g = K_pp^-1 F0).

    The follower's third joint is chosen so that the rotational spring's unwrapped angle
    sum(q_a) - sum(q_b) + phi_offset equals F0_phi / k_phi exactly.
    """
    q_b = leader_ik(cfg.task.object_start, cfg)
    k = np.asarray(cfg.scene.gripper_stiffness)
    dx = np.asarray(cfg.task.initial_force) / k
    x_a = grasp_pose(q_b, cfg) + dx
    q_a = follower_ik(x_a, cfg)
    q_a[2] = dx[2] - phi_offset(cfg) + q_b.sum() - q_a[0] - q_a[1]
    return q_b, q_a


def check_reachable(cfg: Config) -> None:
    """Raise ConfigError if a start or goal pose is out of either arm's reach, saying by how much."""
    problems = []
    k = np.asarray(cfg.scene.gripper_stiffness)
    for key in ("object_start", "object_goal"):
        pose = getattr(cfg.task, key)
        try:
            q_b = leader_ik(pose, cfg)
        except Unreachable as exc:
            problems.append(f"task.{key}: got {list(pose)}; out of the {exc} (short by {exc.excess:.4g} m)")
            continue
        x_a = grasp_pose(q_b, cfg)
        if key == "object_start":
            x_a = x_a + np.asarray(cfg.task.initial_force) / k
        try:
            follower_ik(x_a, cfg)
        except Unreachable as exc:
            where = "the displaced grasp point (task.initial_force / K_pp)" if key == "object_start" else "the grasp point"
            problems.append(f"task.{key}: got {list(pose)}; {where} is out of the {exc} "
                            f"(short by {exc.excess:.4g} m)")
    if problems:
        raise ConfigError(problems)
