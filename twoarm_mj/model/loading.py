"""Loading a config: a YAML file plus ``--set key=value`` overrides, validated at the boundary.

Unknown keys, wrong types, wrong shapes and out-of-range values raise :class:`ConfigError` with
one line per problem naming the field, the value and what is allowed; so do unreachable poses
and law references that do not resolve (:func:`twoarm_mj.laws.check_laws`). Files are read
with YAML's safe loader, taught that ``1e8`` is a float (YAML 1.2; PyYAML's YAML 1.1 reads it
as a string); hostile or careless YAML is refused before it is built
(:mod:`twoarm_mj.model.yaml_input`).

Example::

    cfg = load_config("configs/fig3_critical.yaml", ["follower.law=decoupled"])
    cfg.follower.kp        # (900.0, 900.0, 900.0)
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from twoarm_mj.errors import ConfigError, short_repr as _short
from twoarm_mj.laws import builtin_laws, check_laws
from twoarm_mj.model.config import Config
from twoarm_mj.model.kinematics import check_reachable
from twoarm_mj.model.messages import describe as _describe
from twoarm_mj.model.yaml_input import (MAX_ALIASES, MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, load_yaml,
                                        read_yaml_file, yaml_reason as _yaml_reason)

__all__ = ["load_config", "resolve", "validate", "set_key", "apply_overrides", "config_reference", "load_yaml", "read_yaml_file",
           "MAX_FILE_BYTES", "MAX_NODES", "MAX_ALIASES", "MAX_DEPTH"]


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
            value = load_yaml(raw, f"--set {key}") if raw.strip() else None
        except yaml.YAMLError as exc:
            problems.append(f"--set {key}: value {_short(raw)} is not valid YAML ({_yaml_reason(exc)})")
            continue
        problem = set_key(data, key, value)
        if problem is not None:
            problems.append(problem)
    if problems:
        raise ConfigError(problems)
    return data


def set_key(data: dict, key: str, value: Any) -> str | None:
    """Set the dotted ``key`` of a nested dict to ``value``; what is wrong with the key, or None."""
    node, parts = data, key.split(".")
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                return f"--set {key}: '{part}' is not an index of a list of {len(node)}"
            part = int(part)
        if last:
            node[part] = value
            return None
        child = node[part] if isinstance(node, list) else node.get(part)
        if child is None:  # a missing or null section (controller_model: null) starts empty
            child = node[part] = {}
        if not isinstance(child, (dict, list)):
            return f"--set {key}: '{'.'.join(parts[:depth + 1])}' is a value, not a section"
        node = child
    return None


def load_config(path: str | Path | None = None, sets: list[str] = ()) -> Config:
    """Read, override and validate a config; raise :class:`ConfigError` on any bad input.

    Args:
        path: YAML file; ``None`` starts from the defaults (the paper's Fig. 3 scenario).
        sets: ``--set`` strings applied after the file, in order.
    """
    return validate(resolve(path, sets))


def resolve(path: str | Path | None = None, sets: list[str] = ()) -> dict:
    """The defaults, the file and the overrides merged into one plain dict, not yet validated
    (a sweep resolves its base once, then each point is this dict plus its axis values)."""
    data: Any = {}
    if path is not None:
        path = Path(path)
        data = read_yaml_file(path, "config") or {}
        if not isinstance(data, dict):
            raise ConfigError([f"config: '{path}' must hold a mapping of sections, got {type(data).__name__}"])
    merged = _merge(_defaults(), data)
    apply_overrides(merged, list(sets))
    return merged


def validate(merged: dict) -> Config:
    """A resolved dict (see :func:`resolve`) as a checked Config; ConfigError on bad input."""
    model = merged.get("controller_model")
    if isinstance(model, dict) and isinstance(merged.get("scene"), dict):
        # controller_model gives only what the controllers get wrong: the rest is the scene
        merged["controller_model"] = _merge(merged["scene"], model)
    try:
        cfg = Config.model_validate(merged)
    except ValidationError as exc:
        raise ConfigError(_describe(exc)) from None
    _checked(cfg.scene.model_dump_json() + cfg.task.model_dump_json(), check_reachable, cfg)
    if not builtin_laws(cfg):
        check_laws(cfg)  # a law of your own: its module may have been edited since (a notebook)
    else:
        _checked(json.dumps([cfg.leader.law, cfg.leader.params, cfg.follower.law, cfg.follower.params,
                             cfg.sim.backend.value], sort_keys=True, default=str), check_laws, cfg)
    return cfg


@functools.lru_cache(maxsize=1)
def _defaults_json() -> str:
    return Config().model_dump_json()


def _defaults() -> dict:
    return json.loads(_defaults_json())


_CHECKED: dict[tuple, list[str] | None] = {}  # (check, what it reads) -> its problems: a sweep's points share them


def _checked(key: str, check, cfg: Config) -> None:
    """Run a check that reads only the parts of ``cfg`` in ``key``, once per distinct key."""
    k = (check.__name__, key)
    if k not in _CHECKED:
        if len(_CHECKED) > 4096:
            _CHECKED.clear()
        try:
            check(cfg)
            _CHECKED[k] = None
        except ConfigError as exc:
            _CHECKED[k] = exc.problems
    if _CHECKED[k] is not None:
        raise ConfigError(list(_CHECKED[k]))


def _merge(base: Any, over: Any) -> Any:
    """Deep-merge ``over`` onto the defaults; lists and values in ``over`` replace whole."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def yaml_value(value: Any) -> str:
    """``value`` as it is written in a config file: ``null``, ``true``, ``.inf``, ``[900, 900, 900]``."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, float):
        return f"{value:g}" if math.isfinite(value) else {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {yaml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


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
                    per_item = ", ".join(yaml_value(v[sub]) for v in values[name])
                    rows.append((f"{key}.<i>.{sub}", per_item, sub_field.description or ""))
            else:
                rows.append((key, yaml_value(values[name]), field.description or ""))

    walk(Config, "", defaults)
    return rows
