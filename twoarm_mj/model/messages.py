"""Validation errors in the testbed's words: one line per problem, naming the key, the value
got and what is allowed ("must be a list of three numbers", "unknown key (did you mean 'sim'?)"),
from pydantic's errors and the config schema."""

from __future__ import annotations

import difflib
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

from twoarm_mj.errors import short_repr as _short
from twoarm_mj.model.config import Config, DisturbanceConfig

__all__ = ["describe", "unknown_key"]


def describe(exc: ValidationError) -> list[str]:
    """One line per problem: field, value got, what is allowed (per-item errors merged)."""
    lines: list[str] = []
    for err in exc.errors():
        raw = [str(p) for p in err["loc"]]
        # pydantic puts a union member's tag in the path: disturbance.leader.0.decay.tau
        loc = [p for i, p in enumerate(raw) if not (i and raw[i - 1].isdigit() and p in _TAGS)]
        if err["type"] == "extra_forbidden":
            lines.append(unknown_key(".".join(loc), _keys_at(raw[:-1])))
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


def unknown_key(field: str, allowed: list[str]) -> str:
    """The line for a key that is not allowed at ``field`` (its last part), with a suggestion."""
    hint = _suggest(field.rsplit(".", 1)[-1], allowed)
    return (f"{field}: unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else "")
            + f"; allowed here: {', '.join(allowed)}")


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
