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

import difflib
import math
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from twoarm_mj.errors import ConfigError, short_repr as _short
from twoarm_mj.laws import check_laws
from twoarm_mj.model.config import Config, DisturbanceConfig
from twoarm_mj.model.kinematics import check_reachable
from twoarm_mj.model.yaml_input import (MAX_ALIASES, MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, load_yaml,
                                        read_yaml_file, yaml_reason as _yaml_reason)

__all__ = ["load_config", "apply_overrides", "config_reference", "load_yaml", "read_yaml_file",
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
        data = read_yaml_file(path, "config") or {}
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
    check_reachable(cfg)
    check_laws(cfg)
    return cfg


def _merge(base: Any, over: Any) -> Any:
    """Deep-merge ``over`` onto the defaults; lists and values in ``over`` replace whole."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def _describe(exc: ValidationError) -> list[str]:
    """One line per problem: field, value got, what is allowed (per-item errors merged)."""
    lines: list[str] = []
    for err in exc.errors():
        raw = [str(p) for p in err["loc"]]
        # pydantic puts a union member's tag in the path: disturbance.leader.0.decay.tau
        loc = [p for i, p in enumerate(raw) if not (i and raw[i - 1].isdigit() and p in _TAGS)]
        if err["type"] == "extra_forbidden":
            allowed = _keys_at(raw[:-1])
            hint = _suggest(loc[-1], allowed)
            lines.append(f"{'.'.join(loc)}: unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                         + f"; allowed here: {', '.join(allowed)}")
            continue
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            got = err["input"].get("kind") if isinstance(err["input"], dict) else None
            lines.append(f"{'.'.join(loc)}.kind: " + (f"got {_short(got)}; " if got is not None else "missing; ")
                         + f"must be one of {', '.join(sorted(_TAGS))}")
            continue
        if loc and loc[-1].isdigit() and err["type"] != "model_type":
            loc = loc[:-1]  # an item of a vector: name the vector
        field = ".".join(loc) or "config"
        msg = err["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
        if err["type"] == "missing":
            msg = "missing, and required"
        if err["type"] in ("tuple_type", "list_type"):
            n, scalar = _length_at(loc)
            msg = (f"must be {'a number (the same on all three) or ' if scalar else ''}a list of "
                   f"{_NUMBERS.get(n, n)} numbers") if n else "must be a list"
        if err["type"] in ("float_parsing", "float_type", "int_parsing", "int_type"):
            msg = "must be a number"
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


_NUMBERS = {2: "two", 3: "three", 4: "four"}


def _suggest(word: str, allowed: list[str]) -> list[str]:
    """The allowed key the user probably meant: one the word starts with or that starts with it
    (``simulation`` -> ``sim``), else the closest spelling."""
    lowered = word.lower()
    prefix = [a for a in allowed if min(len(a), len(lowered)) >= 3 and (lowered.startswith(a) or a.startswith(lowered))]
    return prefix[:1] or difflib.get_close_matches(word, allowed, n=1)


def _length_at(loc: list[str]) -> tuple[int | None, bool]:
    """(How many items the fixed-length list field at ``loc`` holds, or None; whether it takes one
    number for all of them)."""
    if not loc:
        return None, False
    models: list[type[BaseModel]] = [Config]
    for part in loc[:-1]:
        if part.isdigit():
            continue
        fields = [m.model_fields[part] for m in models if part in m.model_fields]
        if not fields:
            return None, False
        models = _models_in(fields[0].annotation) or models
    fields = [m.model_fields[loc[-1]] for m in models if loc[-1] in m.model_fields]
    args = typing.get_args(fields[0].annotation) if fields else ()
    scalar = bool(fields) and any(getattr(getattr(v, "func", None), "__name__", "") == "_broadcast3"
                                  for v in fields[0].metadata)
    return (len(args) if args and Ellipsis not in args else None), scalar


def _tag(model: type[BaseModel]) -> str | None:
    field = model.model_fields.get("kind")
    args = typing.get_args(field.annotation) if field is not None else ()
    return args[0] if len(args) == 1 else None


_TAGS = frozenset(t for m in _models_in(DisturbanceConfig.model_fields["leader"].annotation) if (t := _tag(m)))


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
