"""Validated field types shared by the config sections (numbers, vectors, gains)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema

__all__ = ["Num", "Pos", "NonNeg", "NonNegNum", "Gain3", "Vec3", "Torque3", "StrictModel", "exactly_three"]


def _broadcast3(value: Any) -> Any:
    """A scalar gain means the same gain on all three axes."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    return value


def _no_bool(value: Any) -> Any:
    """YAML's ``yes``/``true`` are not numbers here, although pydantic would take them as 1."""
    if isinstance(value, bool):
        raise ValueError("a number is required, not a boolean")
    if isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value):
        raise ValueError("numbers are required, not booleans")
    return value


def exactly_three(value: Any) -> Any:
    """Vectors are (x, y, phi) or per-joint triples: exactly three numbers."""
    value = _no_bool(value)
    if isinstance(value, (list, tuple)) and len(value) != 3:
        raise ValueError(f"expected 3 values, got {len(value)}")
    return value


Num = Annotated[float, BeforeValidator(_no_bool), Field(allow_inf_nan=False)]
Pos = Annotated[float, BeforeValidator(_no_bool), Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
NonNegNum = Annotated[float, BeforeValidator(_no_bool), Field(ge=0, allow_inf_nan=False)]


def _one_or_three(number: dict) -> WithJsonSchema:
    """The JSON Schema of a field that takes one number (the same on all three) or three."""
    return WithJsonSchema({"anyOf": [number, {"type": "array", "items": number, "minItems": 3, "maxItems": 3}]})


Gain3 = Annotated[tuple[NonNeg, NonNeg, NonNeg], BeforeValidator(exactly_three), BeforeValidator(_broadcast3),
                  _one_or_three({"type": "number", "minimum": 0})]
Vec3 = Annotated[tuple[Num, Num, Num], BeforeValidator(exactly_three)]
Torque3 = Annotated[tuple[Num, Num, Num], BeforeValidator(exactly_three), BeforeValidator(_broadcast3),
                    _one_or_three({"type": "number"})]


class StrictModel(BaseModel):
    """Frozen, and unknown keys are errors (never silently swallowed)."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_enum_values=False)


