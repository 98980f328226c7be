"""The building blocks of every option schema: numbers that are never booleans, finite checks, the strict base model.

In the floor (beside errors and io), so that an extension (a law, a plant, a figure) can declare its
scenario options next to its code; the scenario and sweep schemas are built from them.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict as PydanticStrict

__all__ = [
    "Flag",
    "GainValue",
    "Integer",
    "Matrix",
    "Number",
    "PlainName",
    "Real",
    "Strict",
    "Text",
    "Vector",
    "GAIN_LIMIT",
    "LENGTH_LIMIT",
    "RATE_LIMIT",
    "bounded",
    "finite",
    "not_bool",
]


#: Magnitude limits of finite numbers (:func:`bounded`): far beyond any arm, far below overflow.
#: Positions [rad] or [m], offsets, amplitudes, lengths (centres of mass), waypoints, times [s].
LENGTH_LIMIT = 1e4
#: Rates: angular frequencies and velocities [rad/s], Lambda [1/s], inertias [kg m^2], masses [kg].
RATE_LIMIT = 1e6
#: Gains K_D [N m s/rad], K_p [N m/rad or 1/s^2], K_v.
GAIN_LIMIT = 1e9


def not_bool(value: Any) -> Any:
    """Refuse a boolean where a number is expected (YAML true/false)."""
    if isinstance(value, bool):  # YAML true/false: never a number here (pydantic would take it as 1/0)
        raise ValueError(f"must be a number, got a boolean ({str(value).lower()})")
    if isinstance(value, str):  # pydantic would read "0.5" as 0.5: a quoted number is a mistake
        raise ValueError(f"must be a number, got a string ({value!r})")
    return value


def _name_without_path(value: Any) -> Any:
    if isinstance(value, str) and (not value.strip() or any(c in value for c in "/\\\0") or value in (".", "..")):
        raise ValueError(f"must be a plain name (no path separators, not empty, not '.' or '..'), got {value!r}")
    return value


#: A real number as the schema takes it: an int or a float, never a boolean or a string.
Real = Annotated[float, BeforeValidator(not_bool)]
#: A boolean as the schema takes it: YAML true/false only (never 'yes', 1 or "true").
Flag = Annotated[bool, PydanticStrict()]
#: An integer: never a boolean, a float or a string.
Integer = Annotated[int, PydanticStrict()]
#: A non-empty string.
Text = Annotated[str, Field(min_length=1)]
#: A name used in file names (the output folder, a CSV): no path separators, not empty.
PlainName = Annotated[str, BeforeValidator(_name_without_path)]
Number = Real
Vector = list[Real]
Matrix = list[list[Real]]
GainValue = Real | Vector | Matrix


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


def bounded(limit: float):
    """A validator refusing numbers of magnitude above ``limit`` (nested lists and mappings too).

    Finite numbers that large overflow the computation downstream (a square of 1e300 is inf,
    and an eigenvalue solver then fails on the closed loop's Jacobian): they are refused here,
    with their field, and the limit stated.
    """

    def check(value: Any) -> Any:
        if isinstance(value, bool):
            return value  # (booleans are refused by the number types themselves)
        if isinstance(value, (int, float)) and math.isfinite(value) and abs(value) > limit:
            raise ValueError(f"must be at most {limit:g} in magnitude, got {value:g}")
        if isinstance(value, list):
            for item in value:
                check(item)
        elif isinstance(value, dict):
            for item in value.values():
                check(item)
        elif isinstance(value, BaseModel):
            check(value.model_dump())
        return value

    return check
