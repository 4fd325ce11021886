"""Sweep files: a base config, axes over any config keys, and the points they make.

A sweep file::

    base: ../configs/fig3_critical.yaml    # relative to the sweep file
    set: ["sim.duration=2.0"]              # overrides of the base, as --set
    grid:                                  # every combination, first axis slowest
      follower.kp: {linspace: [100, 2500, 32]}
      follower.kd: [10, 20, 40, 60]
    # or, instead of grid, seeded random samples:
    # random: {samples: 500, seed: 1, axes: {follower.kp: {uniform: [100, 2500]},
    #                                        scene.object.mass: {loguniform: [0.1, 5]}}}
    chunk: 256                              # points per chunk
    trace_every: 0                          # n > 0 keeps every n-th step in traces/
    certificates: true                      # each point's stability certificates (0.3-2 s each)
    integrator: Euler                       # exploration preset: sim.integrator of every point
    refine: {start: 8}                      # two-axis grid: simulate only near the verdicts' boundary

Axis values are YAML values applied like ``--set`` (so ``leader.kp: [400, 900]`` sweeps the
scalar gain, and a value may itself be a list). The file is read like a config file (same size,
alias and duplicate-key checks), and a sweep may have at most ``MAX_POINTS`` points.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from twoarm_mj.errors import ConfigError, short_repr
from twoarm_mj.model.config import Integrator
from twoarm_mj.model.loading import config_reference, read_yaml_file
from twoarm_mj.model.messages import unknown_key

__all__ = ["axis_column", "axis_unit", "check_columns", "SweepSpec", "RandomSpec", "RefineSpec", "load_sweep", "MAX_POINTS"]

MAX_POINTS = 1_000_000  # points are made lazily (sweep/points.py): checking a million takes about 90 s


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RandomSpec(_Strict):
    samples: int = Field(gt=0, description="number of random points")
    seed: int = Field(0, ge=0, description="seed of the samples")
    axes: dict[str, dict[str, list[float]]] = Field(description="key: {uniform|loguniform|choice: [...]}")

    @field_validator("axes")
    @classmethod
    def _dists(cls, axes):
        for key, dist in axes.items():
            if len(dist) != 1 or next(iter(dist)) not in ("uniform", "loguniform", "choice"):
                raise ValueError(f"{key}: give one of uniform: [lo, hi], loguniform: [lo, hi], choice: [...]")
            kind, args = next(iter(dist.items()))
            if kind == "choice" and not args:
                raise ValueError(f"{key}: choice needs at least one value")
            if kind != "choice" and (len(args) != 2 or not args[0] < args[1]):
                raise ValueError(f"{key}: {kind} needs [lo, hi] with lo < hi, got {short_repr(args)}")
            if kind == "loguniform" and args[0] <= 0:
                raise ValueError(f"{key}: loguniform needs lo > 0, got {args[0]}")
        return axes


class RefineSpec(_Strict):
    """``refine:`` of a sweep file: map the boundary between verdicts over a two-axis grid,
    simulating only where neighbouring points disagree (twoarm_mj/sweep/refine.py)."""

    start: int = Field(8, ge=2, le=1024, description="the coarse grid's step, in points of the grid's axes")


class SweepSpec(_Strict):
    base: str = Field(description="base config, relative to the sweep file")
    set: tuple[str, ...] = Field((), description="overrides of the base")
    grid: dict[str, Any] | None = Field(None, description="key: list of values, or {linspace|logspace: [a, b, n]}")
    random: RandomSpec | None = None
    chunk: int = Field(256, gt=0, description="points per batch")
    trace_every: int = Field(0, ge=0, description="keep every n-th step of each point's force and errors (0: none)")
    certificates: bool = Field(True, description="compute each point's stability certificates (0.3-2 s a point)")
    integrator: Integrator | None = Field(None, description=(
        "sim.integrator of every point (after set, before the axes): Euler or implicitfast to explore about "
        "4x faster than RK4, with the same verdict at 1023 of the 1024 points of sweeps/gains.yaml"))

    refine: RefineSpec | None = Field(None, description=(
        "map the verdicts' boundary over the grid's two axes, simulating only where neighbours disagree"))

    @field_validator("grid")
    @classmethod
    def _grid(cls, grid):
        if grid is not None and not grid:
            raise ValueError("grid needs at least one axis")
        return grid

    @model_validator(mode="after")
    def _refined(self):
        if self.refine is not None and (self.grid is None or len(self.grid) != 2):
            raise ValueError("refine needs a grid of exactly two axes")
        return self


def axis_column(key: str) -> str:
    """The results.parquet column of an axis: its key with ``_`` for ``.`` (``follower.kp`` ->
    ``follower_kp``), a name SQL takes unquoted; the key itself is the field's ``key`` metadata."""
    return key.replace(".", "_")


def axis_unit(key: str) -> str | None:
    """The unit of an axis ``key`` as the config reference gives it (``follower.kp`` -> ``1/s^2``,
    ``task.object_goal.1`` -> ``m``, one component of a vector), or None where none is known."""
    parts = key.split(".")
    if parts[0] == "controller_model":  # the controllers' scene: the keys of scene
        parts[0] = "scene"
    index = int(parts.pop()) if parts[-1].isdigit() else None
    parts = ["<i>" if p.isdigit() else p for p in parts]  # an item of a list (scene.links.1.mass)
    unit = _units().get(".".join(parts))
    if unit is None:
        return None
    units = [u.strip() for u in unit.split(",")]
    if index is not None and len(units) > 1:
        return units[index] if index < len(units) else unit
    return units[0] if len(set(units)) == 1 else unit


@functools.lru_cache(maxsize=1)
def _units() -> dict[str, str]:
    """{config key: its unit, the last [...] of its description in the config reference}."""
    out = {}
    for key, _, description in config_reference():
        unit = re.findall(r"\[([^\[\]]+)\]", description)
        if unit:
            out[key] = unit[-1]
    return out


def check_columns(keys: list[str]) -> None:
    columns = [axis_column(k) for k in keys]
    clash = sorted({c for c in columns if columns.count(c) > 1})
    if clash:
        raise ConfigError([f"sweep: axes {[k for k in keys if axis_column(k) in clash]} make the same results "
                           f"column {clash[0]!r}"])


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; raise :class:`ConfigError` on any bad input."""
    path = Path(path)
    data = read_yaml_file(path, "sweep")
    if not isinstance(data, dict):
        raise ConfigError([f"sweep: '{path}' must hold a mapping"])
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_describe_sweep(exc)) from None


_MODELS = {"random": RandomSpec, "refine": RefineSpec}  # the sweep file's nested sections


def _describe_sweep(exc: ValidationError) -> list[str]:
    """One line per problem, as the config's (model/messages.py): key, value got, what is allowed."""
    lines = []
    for err in exc.errors():
        loc = [str(p) for p in err["loc"]]
        field = ".".join(["sweep", *loc])
        msg = err["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
        if err["type"] == "extra_forbidden":
            lines.append(unknown_key(field, list((_MODELS.get(loc[0]) if len(loc) > 1 else SweepSpec).model_fields)))
            continue
        if err["type"] == "missing":
            msg = "missing, and required"
        if err["type"] in ("tuple_type", "list_type"):
            msg = "must be a list"
        if err["type"] in ("model_type", "model_attributes_type", "dict_type") and loc and loc[-1] in _MODELS:
            msg = f"must be a mapping with keys {', '.join(_MODELS[loc[-1]].model_fields)}"
        value = err.get("input")
        got = "" if isinstance(value, dict) or err["type"] == "missing" else f"got {short_repr(value)}; "
        lines.append(f"{field}: {got}{msg}")
    return lines
