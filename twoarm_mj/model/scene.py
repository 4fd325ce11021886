"""The scene (paper Eqs. 1-7 and 13): two planar 3-link arms, the object, the gripper spring.

``mjcf/dual_arm.xml`` is the default scene and loads on its own; :func:`build_model` edits it
through ``mujoco.MjSpec`` for a config (masses, lengths, stiffness, gravity, bases, timestep).

Choices the paper leaves open (documented in the MJCF header and the README):

- Placement: arms in the vertical x-y plane, gravity -y, hinges about z. The leader's base is
  at the origin facing +x, the follower's 3.2 m away facing -x. With Table 1's links this puts
  the paper's object path (1.346 -> 1.8 m along x) well inside both workspaces, away from
  the follower's singular (straight-elbow) configurations.
- Gripper / force sensor F = K_pp (x_a - x_g) (Eq. 13): a zero-rest-length spatial tendon of
  stiffness k (k_x = k_y) between ``follower_ee`` and ``grasp``, and a fixed tendon
  sum(q_a) - sum(q_b) of stiffness k_phi for the moment. Both are exact linear springs that
  MuJoCo evaluates inside every integrator stage; their generalised forces are -J_a^T F on
  the follower and +J_g^T F on the leader (tests/test_scene.py checks both to 1e-9).
- The object is a joint-less child of the leader's last link, so the leader block of MuJoCo's
  mass matrix is H_b* and of ``qfrc_bias`` is C_b* (Eq. 7).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from twoarm_mj.model.config import Config, Integrator
from twoarm_mj.errors import ConfigError
from twoarm_mj.model.kinematics import phi_offset

__all__ = ["MJCF_PATH", "build_spec", "build_model", "SceneIndex"]


def _mjcf_path() -> Path:
    package = Path(__file__).resolve().parents[1]  # twoarm_mj/: a wheel carries mjcf/ inside it
    for candidate in (package / "mjcf" / "dual_arm.xml", package.parent / "mjcf" / "dual_arm.xml"):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError("mjcf/dual_arm.xml not found next to the package or in the checkout")


MJCF_PATH = _mjcf_path()

_INTEGRATORS = {
    Integrator.RK4: mujoco.mjtIntegrator.mjINT_RK4,
    Integrator.EULER: mujoco.mjtIntegrator.mjINT_EULER,
    Integrator.IMPLICITFAST: mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
ARMS = ("leader", "follower")


def build_spec(cfg: Config) -> mujoco.MjSpec:
    """The default MJCF edited to the config's scene and simulation options."""
    spec = mujoco.MjSpec.from_file(str(MJCF_PATH))
    sc = cfg.scene
    spec.option.timestep = cfg.sim.timestep
    spec.option.integrator = _INTEGRATORS[cfg.sim.integrator]
    spec.option.gravity = list(sc.gravity)
    for arm, base in zip(ARMS, (sc.leader_base, sc.follower_base)):
        body = spec.body(f"{arm}_base")
        body.pos = [base.x, base.y, 0.0]
        body.alt.euler = [0.0, 0.0, math.radians(base.yaw_deg)]
        for i, link in enumerate(sc.links, start=1):
            body = spec.body(f"{arm}_link{i}")
            body.mass = link.mass
            body.ipos = [link.length / 2, 0.0, 0.0]
            body.inertia = [link.inertia] * 3  # only z acts in the plane; x, y just valid
            spec.geom(f"{arm}_link{i}").fromto = [0, 0, 0, link.length, 0, 0]
            if i < 3:
                spec.body(f"{arm}_link{i + 1}").pos = [link.length, 0.0, 0.0]
        spec.site(f"{arm}_ee").pos = [sc.links[2].length, 0.0, 0.0]
    obj = sc.object
    spec.body("object").pos = [sc.links[2].length, 0.0, 0.0]
    body = spec.body("object")
    body.mass, body.ipos, body.inertia = obj.mass, [obj.length / 2, 0, 0], [obj.inertia] * 3
    geom = spec.geom("object")
    geom.pos = [obj.length / 2, 0, 0]
    geom.size = [obj.length / 2, geom.size[1], geom.size[2]]
    spec.site("object").pos = [obj.length / 2, 0, 0]
    spec.site("grasp").pos = [obj.length, 0, 0]
    kxy, _, kphi = sc.gripper_stiffness
    spec.tendon("gripper_xy").stiffness[0] = kxy
    tendon = spec.tendon("gripper_phi")
    tendon.stiffness[0] = kphi
    # rest angle: phi_a - phi_g = phi_offset + sum(q_a) - sum(q_b) = 0  (kinematics.phi_offset)
    tendon.springlength = [-phi_offset(cfg)] * 2
    return spec


def build_model(cfg: Config, *, shared: bool = False) -> mujoco.MjModel:
    """Compile the config's scene; a scene MuJoCo refuses is bad input (ConfigError).

    With ``shared``, a model compiled before for the same scene, timestep and integrator is
    returned as it is (about 2 ms saved per sweep point that differs only in gains, disturbances
    or sensing): for callers that never write into it, as the compiled loop does not.
    """
    key = cfg.scene.model_dump_json() + f"|{cfg.sim.timestep!r}|{cfg.sim.integrator.value}"
    if shared and key in _MODELS:
        _MODELS.move_to_end(key)
        return _MODELS[key]
    try:
        model = build_spec(cfg).compile()
    except ValueError as exc:  # e.g. "mass and inertia of moving bodies must be larger than mjMINVAL"
        raise ConfigError([f"scene: MuJoCo cannot compile this scene: {str(exc).strip().splitlines()[0]}"]) from None
    if shared:
        _MODELS[key] = model
        while len(_MODELS) > 16:
            _MODELS.popitem(last=False)
    return model


_MODELS: "collections.OrderedDict[str, mujoco.MjModel]" = collections.OrderedDict()  # shared models, LRU


@dataclass(frozen=True)
class SceneIndex:
    """Names resolved once into indices, for use outside and inside the hot loop.

    Attributes:
        qpos_b, qpos_a: qpos addresses of leader / follower joints, as slices of length 3.
        dof_b, dof_a: their dof addresses, as slices.
        ctrl_b, ctrl_a: actuator indices (3,).
        site_ee_a, site_grasp, site_object, site_ee_b: site ids.
        body_ee_a, body_grasp: body ids carrying those sites (for ``mj_jacDot``).
        tendon_xy, tendon_phi: gripper tendon ids.
    """

    qpos_b: slice
    qpos_a: slice
    dof_b: slice
    dof_a: slice
    ctrl_b: np.ndarray
    ctrl_a: np.ndarray
    site_ee_a: int
    site_grasp: int
    site_object: int
    site_ee_b: int
    body_ee_a: int
    body_grasp: int
    tendon_xy: int
    tendon_phi: int

    def key(self) -> tuple:
        """The indices as one tuple of ints: two models with equal keys share a layout."""
        def ints(v):
            return (v.start, v.stop) if isinstance(v, slice) else tuple(np.atleast_1d(v).tolist())

        return tuple(ints(getattr(self, name)) for name in self.__dataclass_fields__)

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "SceneIndex":
        def joints(arm: str, attr: str) -> slice:
            adr = [int(getattr(model.joint(f"{arm}_q{i}"), attr)[0]) for i in (1, 2, 3)]
            if adr != list(range(adr[0], adr[0] + 3)):
                raise ValueError(f"{arm} joints must have consecutive {attr}, got {adr}")
            return slice(adr[0], adr[0] + 3)  # a slice gives views into mjData, no copies

        def actuators(arm: str) -> np.ndarray:
            return np.array([model.actuator(f"{arm}_tau{i}").id for i in (1, 2, 3)])

        site = lambda name: model.site(name).id  # noqa: E731
        return cls(
            qpos_b=joints("leader", "qposadr"), qpos_a=joints("follower", "qposadr"),
            dof_b=joints("leader", "dofadr"), dof_a=joints("follower", "dofadr"),
            ctrl_b=actuators("leader"), ctrl_a=actuators("follower"),
            site_ee_a=site("follower_ee"), site_grasp=site("grasp"), site_object=site("object"),
            site_ee_b=site("leader_ee"),
            body_ee_a=int(model.site_bodyid[site("follower_ee")]),
            body_grasp=int(model.site_bodyid[site("grasp")]),
            tendon_xy=model.tendon("gripper_xy").id, tendon_phi=model.tendon("gripper_phi").id,
        )
