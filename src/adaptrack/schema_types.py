"""The schemas' shared types: numbers that are never booleans, finite checks, the strict base model."""

from __future__ import annotations

import math
from typing import Annotated, Any, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict

__all__ = ["GainValue", "Matrix", "Number", "Real", "Strict", "Vector", "finite", "not_bool"]


def not_bool(value: Any) -> Any:
    """Refuse a boolean where a number is expected (YAML true/false)."""
    if isinstance(value, bool):  # YAML true/false: never a number here (pydantic would take it as 1/0)
        raise ValueError(f"must be a number, got a boolean ({str(value).lower()})")
    return value


#: A real number as the schema takes it: an int or a float, never a boolean.
Real = Annotated[float, BeforeValidator(not_bool)]
Number = Real
Vector = list[Real]
Matrix = list[list[Real]]
GainValue = Union[Real, Vector, Matrix]


class Strict(BaseModel):
    """A frozen schema model that rejects unknown keys."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


def finite(value: Any) -> Any:
    """Refuse non-finite floats (and booleans), in nested lists, mappings and models too."""
    if isinstance(value, bool):  # YAML true/false: never a number here (pydantic would take it as 1/0)
        raise ValueError(f"must be a number, got a boolean ({str(value).lower()})")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("must be finite")
    if isinstance(value, list):
        for item in value:
            finite(item)
    elif isinstance(value, dict):
        for item in value.values():
            finite(item)
    elif isinstance(value, BaseModel):
        finite(value.model_dump())
    return value
