"""Run configuration: a YAML file plus ``--set key=value`` overrides, validated at the boundary.

Every key, its unit and its default are declared once here (``Field(description=...)``); the
README's key table is generated from these declarations (``config_reference``). Unknown keys,
wrong types, wrong shapes and out-of-range values raise :class:`ConfigError` with one line per
problem naming the field, the value and what is allowed. Files are read with ``yaml.safe_load``'s
loader, taught that ``1e8`` is a float (YAML 1.2; PyYAML's YAML 1.1 reads it as a string).

Example::

    cfg = load_config("configs/fig3_critical.yaml", ["follower.law=decoupled"])
    cfg.follower.kp        # (900.0, 900.0, 900.0)
"""

from __future__ import annotations

import difflib
import enum
import math
import re
import typing
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, BeforeValidator, Field, ValidationError, ValidationInfo, field_validator

from twoarm_mj.disturbance import DisturbanceConfig
from twoarm_mj.errors import ConfigError
from twoarm_mj.fields import Gain3, NonNegNum, Num, Pos, StrictModel, Vec3, exactly_three

__all__ = [
    "Config", "SimConfig", "LeaderConfig", "FollowerConfig", "TaskConfig", "SceneConfig",
    "LinkConfig", "BaseConfig", "Law", "Integrator", "Backend", "load_config", "apply_overrides",
    "config_reference", "load_yaml",
]


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml where PyYAML has it
    """yaml.SafeLoader that also reads exponents without a sign or a dot (1e8, 2.5e3) as floats."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def load_yaml(text: str) -> Any:
    """YAML text to Python, with the loader of config files and --set values."""
    return yaml.load(text, Loader=_Loader)


class Law(str, enum.Enum):
    """Follower force law (notes/control-laws.md): the published one or full feed-forward."""

    PAPER = "paper"
    DECOUPLED = "decoupled"


class Integrator(str, enum.Enum):
    RK4 = "RK4"
    EULER = "Euler"
    IMPLICITFAST = "implicitfast"


class Backend(str, enum.Enum):
    """Which loop runs a config (twoarm_mj.native): the compiled one, the Python one, or either."""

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
        "control loop: native (compiled C), python, or auto (native where a C compiler is found)"))

    @field_validator("duration")
    @classmethod
    def _at_least_one_step(cls, duration: float, info: ValidationInfo) -> float:
        timestep = info.data.get("timestep")
        if timestep is not None and timestep > duration:
            raise ValueError(f"shorter than one step (sim.timestep = {timestep:g} s)")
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
    kp: Gain3 = Field((900.0,) * 3, description="K_pb, leader position gain, Eq. 8 [1/s^2]")
    kd: Gain3 = Field((60.0,) * 3, description="K_db, leader velocity gain, Eq. 8 [1/s]")


class FollowerConfig(StrictModel):
    law: Law = Field(Law.PAPER, description="force law: paper (Eq. 16) or decoupled (full feed-forward)")
    kp: Gain3 = Field((900.0,) * 3, description="K_pf, force gain, Eq. 16 [1/s^2]")
    kd: Gain3 = Field((60.0,) * 3, description="K_df, force-rate gain, Eq. 16 [1/s]")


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


# --------------------------------------------------------------------------------------------
# Loading and overrides


def apply_overrides(data: dict, sets: list[str]) -> dict:
    """Apply ``--set`` strings (``a.b.c=YAML``) to a nested dict, in order.

    List items are addressed by index (``scene.links.1.mass=3``). Unknown keys are left for
    validation to report, with a suggestion.
    """
    problems = []
    for item in sets:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            problems.append(f"--set {item!r}: expected KEY=VALUE, e.g. follower.law=decoupled")
            continue
        try:
            value = load_yaml(raw) if raw.strip() else None
        except yaml.YAMLError as exc:
            problems.append(f"--set {key}: value {raw!r} is not valid YAML ({_yaml_reason(exc)})")
            continue
        node, parts = data, key.split(".")
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    problems.append(f"--set {key}: '{part}' is not an index of a list of {len(node)}")
                    break
                part = int(part)
            if last:
                node[part] = value
                break
            child = node[part] if isinstance(node, list) else node.get(part)
            if child is None:  # a missing or null section (controller_model: null) starts empty
                child = node[part] = {}
            if not isinstance(child, (dict, list)):
                problems.append(f"--set {key}: '{'.'.join(parts[:depth + 1])}' is a value, not a section")
                break
            node = child
    if problems:
        raise ConfigError(problems)
    return data


def load_config(path: str | Path | None = None, sets: list[str] = ()) -> Config:
    """Read, override and validate a config; raise :class:`ConfigError` on any bad input.

    Args:
        path: YAML file; ``None`` starts from the defaults (the paper's Fig. 3 scenario).
        sets: ``--set`` strings applied after the file, in order.
    """
    data: Any = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError([f"config: file '{path}' does not exist"])
        try:
            data = load_yaml(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError([f"config: '{path}' is not valid YAML ({_yaml_reason(exc)})"]) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError([f"config: cannot read '{path}' ({exc})"]) from None
        if not isinstance(data, dict):
            raise ConfigError([f"config: '{path}' must hold a mapping of sections, got {type(data).__name__}"])
    base = Config().model_dump(mode="json")
    merged = _merge(base, data)
    apply_overrides(merged, list(sets))
    model = merged.get("controller_model")
    if isinstance(model, dict) and isinstance(merged.get("scene"), dict):
        # controller_model gives only what the controllers get wrong: the rest is the scene
        merged["controller_model"] = _merge(merged["scene"], model)
    try:
        cfg = Config.model_validate(merged)
    except ValidationError as exc:
        raise ConfigError(_describe(exc)) from None
    from twoarm_mj.kinematics import check_reachable  # kinematics needs a valid config first

    check_reachable(cfg)
    return cfg


def _merge(base: Any, over: Any) -> Any:
    """Deep-merge ``over`` onto the defaults; lists and values in ``over`` replace whole."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def _yaml_reason(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{what} at line {mark.line + 1}, column {mark.column + 1}" if mark else what


def _describe(exc: ValidationError) -> list[str]:
    """One line per problem: field, value got, what is allowed (per-item errors merged)."""
    lines: list[str] = []
    for err in exc.errors():
        raw = [str(p) for p in err["loc"]]
        # pydantic puts a union member's tag in the path: disturbance.leader.0.decay.tau
        loc = [p for i, p in enumerate(raw) if not (i and raw[i - 1].isdigit() and p in _TAGS)]
        if err["type"] == "extra_forbidden":
            allowed = _keys_at(raw[:-1])
            hint = difflib.get_close_matches(loc[-1], allowed, n=1)
            lines.append(f"{'.'.join(loc)}: unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                         + f"; allowed here: {', '.join(allowed)}")
            continue
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            got = err["input"].get("kind") if isinstance(err["input"], dict) else None
            lines.append(f"{'.'.join(loc)}.kind: " + (f"got {got!r}; " if got is not None else "missing; ")
                         + f"must be one of {', '.join(sorted(_TAGS))}")
            continue
        if loc and loc[-1].isdigit() and err["type"] != "model_type":
            loc = loc[:-1]  # an item of a vector: name the vector
        field = ".".join(loc) or "config"
        msg = err["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
        if err["type"] == "missing":
            msg = "missing, and required"
        if err["type"] in ("model_type", "dict_type"):
            keys = _keys_at([p for p in loc if not p.isdigit()])
            msg = f"must be a mapping with keys {', '.join(keys)}" if keys else msg
        value = err.get("input")
        got = "" if isinstance(value, dict) else f"got {_short(value)}; "
        line = f"{field}: {got}{msg}"
        if line not in lines:
            lines.append(line)
    return lines


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The config models an annotation can hold: unwraps Annotated, tuples and unions."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _keys_at(loc: list[str]) -> list[str]:
    """The keys allowed at a location; a union member is picked by its ``kind`` tag in loc."""
    models: list[type[BaseModel]] = [Config]
    for part in loc:
        tagged = [m for m in models if _tag(m) == part]
        if part.isdigit() or tagged:
            models = tagged or models
            continue
        fields = [m.model_fields[part] for m in models if part in m.model_fields]
        if not fields:
            return []
        models = _models_in(fields[0].annotation)
    return list(models[0].model_fields) if len(models) == 1 else []


def _tag(model: type[BaseModel]) -> str | None:
    field = model.model_fields.get("kind")
    args = typing.get_args(field.annotation) if field is not None else ()
    return args[0] if len(args) == 1 else None


_TAGS = frozenset(t for m in _models_in(DisturbanceConfig.model_fields["leader"].annotation) if (t := _tag(m)))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def config_reference() -> list[tuple[str, str, str]]:
    """(dotted key, default, description) for every leaf key, in declaration order."""
    rows: list[tuple[str, str, str]] = []
    defaults = Config().model_dump(mode="json")

    def walk(model: type[BaseModel], prefix: str, values: Any) -> None:
        for name, field in model.model_fields.items():
            ann, key = field.annotation, f"{prefix}{name}"
            items = getattr(ann, "__args__", None) or ()
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                walk(ann, key + ".", values[name])
            elif items and all(isinstance(a, type) and issubclass(a, BaseModel) for a in items):
                rows.append((key, f"{len(items)} items", field.description or ""))
                for sub, sub_field in items[0].model_fields.items():
                    per_item = ", ".join(f"{v[sub]:g}" for v in values[name])
                    rows.append((f"{key}.<i>.{sub}", per_item, sub_field.description or ""))
            else:
                value = values[name]
                if isinstance(value, float) and math.isfinite(value):
                    value = f"{value:g}"
                rows.append((key, str(value), field.description or ""))

    walk(Config, "", defaults)
    return rows
