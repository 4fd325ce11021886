"""The run configuration's schema: every key, its unit and its default, declared once.

The README's key table is generated from these declarations (``twoarm-mj keys``); loading a
file with ``--set`` overrides and reporting bad input is :mod:`twoarm_mj.model.loading`.
Every model is frozen and refuses unknown keys.
"""

from __future__ import annotations

import enum
from typing import Annotated, Any

import yaml
from pydantic import BeforeValidator, Field, ValidationInfo, field_validator

from twoarm_mj.model.disturbance import DisturbanceConfig
from twoarm_mj.model.fields import Gain3, NonNegNum, Num, Pos, StrictModel, Vec3, exactly_three

__all__ = [
    "Config", "SimConfig", "LeaderConfig", "FollowerConfig", "TaskConfig", "SceneConfig", "ObjectConfig",
    "LinkConfig", "BaseConfig", "SensingConfig", "ActuationConfig", "Integrator", "Backend", "LAW_REFERENCE",
]

MAX_STEPS = 2**31 - 1  # physics steps of a run: loop.c counts them in an int
LAW_REFERENCE = r"^[A-Za-z_][A-Za-z0-9_]*$|^[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*$"
"""A built-in law's name, or ``package.module:Name`` (:mod:`twoarm_mj.laws`)."""


class Integrator(str, enum.Enum):
    RK4 = "RK4"
    EULER = "Euler"
    IMPLICITFAST = "implicitfast"


class Backend(str, enum.Enum):
    """Which loop runs a config (:mod:`twoarm_mj.loop`): the compiled one, the Python reference, or
    the compiled one wherever it can (built-in laws and a C compiler)."""

    AUTO = "auto"
    NATIVE = "native"
    PYTHON = "python"


class SimConfig(StrictModel):
    timestep: Pos = Field(0.0005, description="physics step; the controllers run every step [s]")
    duration: Pos = Field(3.0, description="simulated time [s]")
    integrator: Integrator = Field(Integrator.RK4, description="MuJoCo integrator: RK4, Euler or implicitfast")
    max_joint_velocity: Pos = Field(1.0e3, description="divergence: any joint speed above this [rad/s]")
    max_force: Pos = Field(1.0e4, description="divergence: any force component above this in magnitude [N or N m]")
    singular_tolerance: Pos = Field(
        1.0e-3, description="divergence: follower abs(det J_a) / (l1 l2) below this, or its sign flipped [-]")

    control_period: Pos | None = Field(
        None, description="controller period, a whole number of timesteps; torques held in between [s] (default: timestep)")
    backend: Backend = Field(Backend.AUTO, description=(
        "control loop: native (compiled C, built-in laws), python (the reference), or auto (native where it can)"))

    @field_validator("duration")
    @classmethod
    def _at_least_one_step(cls, duration: float, info: ValidationInfo) -> float:
        timestep = info.data.get("timestep")
        if timestep is not None and timestep > duration:
            raise ValueError(f"shorter than one step (sim.timestep = {timestep:g} s)")
        if timestep is not None and duration / timestep > MAX_STEPS:
            raise ValueError(f"{duration / timestep:.3g} steps of sim.timestep = {timestep:g} s; at most {MAX_STEPS} "
                             "(a run's steps are counted in 32 bits)")
        return duration

    @field_validator("control_period")
    @classmethod
    def _whole_steps(cls, period: float | None, info: ValidationInfo) -> float | None:
        timestep = info.data.get("timestep")
        if period is None or timestep is None:
            return period
        ratio = period / timestep
        if ratio < 1 - 1e-9:
            raise ValueError(f"below sim.timestep = {timestep:g} s: the controller cannot run faster than the physics")
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"not a whole number of timesteps ({ratio:.4g} x sim.timestep = {timestep:g} s)")
        duration = info.data.get("duration")
        if duration is not None and period > duration:
            raise ValueError(f"longer than sim.duration = {duration:g} s")
        if duration is not None and duration / timestep > MAX_STEPS:
            raise ValueError(f"sim.duration = {duration:g} s is {duration / timestep:.3g} physics steps; at most "
                             f"{MAX_STEPS}")
        return period

    @property
    def period(self) -> float:
        """Time between two control steps, i.e. between two trace rows [s]."""
        return self.control_period if self.control_period is not None else self.timestep

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.period / self.timestep))


class LeaderConfig(StrictModel):
    law: str = Field("computed_torque", pattern=LAW_REFERENCE, description=(
        "position law: computed_torque (Eqs. 8-10), or package.module:Name of your own"))
    kp: Gain3 = Field((900.0,) * 3, description="K_pb, leader position gain, Eq. 8 [1/s^2]")
    kd: Gain3 = Field((60.0,) * 3, description="K_db, leader velocity gain, Eq. 8 [1/s]")
    params: dict[str, Any] = Field({}, description="keyword arguments of a law of your own")


class FollowerConfig(StrictModel):
    law: str = Field("paper", pattern=LAW_REFERENCE, description=(
        "force law: paper (Eq. 16), decoupled (full feed-forward), or package.module:Name of your own"))
    kp: Gain3 = Field((900.0,) * 3, description="K_pf, force gain, Eq. 16 [1/s^2]")
    kd: Gain3 = Field((60.0,) * 3, description="K_df, force-rate gain, Eq. 16 [1/s]")
    params: dict[str, Any] = Field({}, description="keyword arguments of a law of your own")


class TaskConfig(StrictModel):
    object_start: Vec3 = Field((1.346, 0.0, 0.0), description="object centre start pose (x, y, phi) [m, m, rad]")
    object_goal: Vec3 = Field((1.8, 0.0, 0.0), description="object centre goal pose (x, y, phi) [m, m, rad]")
    move_time: Pos = Field(1.0, description="duration of the leader's joint-space cubic [s]")
    initial_force: Vec3 = Field((20.0, 25.0, 0.0), description="F0, initial sensor reading (Fx, Fy, Fphi) [N, N, N m]")


class LinkConfig(StrictModel):
    length: Pos = Field(description="link length [m]")
    mass: Pos = Field(description="point mass at the link's middle [kg]")
    inertia: Pos = Field(description="inertia about the link centre, z axis [kg m^2]")


class ObjectConfig(StrictModel):
    length: Pos = Field(0.135, description="object length Le; its centre is Le/2 beyond the leader's tip [m]")
    mass: Pos = Field(0.5, description="object mass [kg]")
    inertia: Pos = Field(0.04, description="object inertia about its centre, z axis [kg m^2]")


class BaseConfig(StrictModel):
    x: Num = Field(description="base position x [m]")
    y: Num = Field(description="base position y [m]")
    yaw_deg: Num = Field(description="base heading about z [deg]")


_TABLE1 = (LinkConfig(length=1.0, mass=2.0, inertia=0.2), LinkConfig(length=1.0, mass=2.0, inertia=0.2),
           LinkConfig(length=0.5, mass=1.0, inertia=0.1))


class SceneConfig(StrictModel):
    links: Annotated[tuple[LinkConfig, LinkConfig, LinkConfig], BeforeValidator(exactly_three)] = Field(
        _TABLE1, description="the three links of each arm, Table 1 (both arms alike)")
    object: ObjectConfig = Field(ObjectConfig(), description="the carried object, Table 1 row Le")
    gripper_stiffness: Vec3 = Field(
        (100.0, 100.0, 100.0), description="K_pp = diag(k_x, k_y, k_phi), k_x = k_y [N/m, N/m, N m/rad]")
    gravity: Vec3 = Field((0.0, -9.81, 0.0), description="gravity; the arms move in the x-y plane [m/s^2]")
    leader_base: BaseConfig = Field(BaseConfig(x=0.0, y=0.0, yaw_deg=0.0), description="leader (arm b) base")
    follower_base: BaseConfig = Field(BaseConfig(x=3.2, y=0.0, yaw_deg=180.0), description="follower (arm a) base")

    @field_validator("gripper_stiffness")
    @classmethod
    def _stiffness(cls, k: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(k) <= 0:
            raise ValueError("all three must be > 0")
        if k[0] != k[1]:
            raise ValueError("k_x must equal k_y (the translational spring is an isotropic zero-length tendon)")
        return k


class SensingConfig(StrictModel):
    seed: int = Field(0, ge=0, description="seed of the sensor noise")
    force_noise: Vec3 = Field((0.0, 0.0, 0.0), description="std of white noise on F, per axis [N, N, N m]")
    force_bias: Vec3 = Field((0.0, 0.0, 0.0), description="constant bias on F, per axis [N, N, N m]")
    filter_tau: NonNegNum = Field(0.0, description="first-order filter on F and F', time constant; 0 = off [s]")

    @field_validator("force_noise")
    @classmethod
    def _std(cls, v):
        if min(v) < 0:
            raise ValueError("standard deviations must be >= 0")
        return v


class ActuationConfig(StrictModel):
    leader_torque_limit: Gain3 | None = Field(None, description="limit on abs(tau_b) per joint; null = none [N m]")
    follower_torque_limit: Gain3 | None = Field(None, description="limit on abs(tau_a) per joint; null = none [N m]")


class Config(StrictModel):
    sim: SimConfig = SimConfig()
    leader: LeaderConfig = LeaderConfig()
    follower: FollowerConfig = FollowerConfig()
    task: TaskConfig = TaskConfig()
    scene: SceneConfig = SceneConfig()
    disturbance: DisturbanceConfig = DisturbanceConfig()
    sensing: SensingConfig = SensingConfig()
    actuation: ActuationConfig = ActuationConfig()
    controller_model: SceneConfig | None = Field(
        None, description="the scene the controllers believe in (keys of scene, partial); null = exact knowledge")

    def to_yaml(self) -> str:
        """The fully resolved config, loadable again by :func:`load_config`."""
        return yaml.dump(self.model_dump(mode="json"), Dumper=_FlowListDumper, sort_keys=False)


class _FlowListDumper(yaml.SafeDumper):
    """Writes lists of numbers on one line: ``kp: [900.0, 900.0, 900.0]``."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(isinstance(v, (int, float, str)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)
