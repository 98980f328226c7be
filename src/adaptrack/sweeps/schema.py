"""The sweep file's schema: strict pydantic models (grid, Monte-Carlo draws, outputs) and a run."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "MAX_SWEEP_RUNS",
    "METRICS",
    "Distribution",
    "Linspace",
    "MonteCarlo",
    "PlotSpec",
    "RunSpec",
    "Sweep",
    "SweepOutputs",
]

METRICS = ("rmse", "rmse_last5", "max_abs_error", "completed")
#: Most runs a sweep may have (grid points times Monte-Carlo draws).
MAX_SWEEP_RUNS = 100_000


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Linspace(_Strict):
    """``{linspace: [start, stop, num]}``: ``num`` evenly spaced values, both ends included."""

    linspace: list[float]

    @model_validator(mode="after")
    def _three(self) -> Linspace:
        if len(self.linspace) != 3 or not all(np.isfinite(self.linspace)):
            raise ValueError(f"expected [start, stop, num] of finite numbers, got {self.linspace}")
        if self.linspace[2] != int(self.linspace[2]) or self.linspace[2] < 1:
            raise ValueError(f"expected [start, stop, num] with an integer num >= 1, got {self.linspace}")
        if self.linspace[2] > MAX_SWEEP_RUNS:
            raise ValueError(f"num = {self.linspace[2]:.0f} values: more runs than the limit of {MAX_SWEEP_RUNS}")
        return self

    @property
    def count(self) -> int:
        """Number of values."""
        return int(self.linspace[2])


class Distribution(_Strict):
    """One of ``uniform: [low, high]``, ``normal: [mean, std]``, ``integers: [low, high]``, ``choice: [...]``.

    ``integers`` includes both ends.
    """

    uniform: tuple[float, float] | None = None
    normal: tuple[float, Annotated[float, Field(ge=0)]] | None = None
    integers: tuple[int, int] | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Distribution:
        given = [k for k in ("uniform", "normal", "integers", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, integers, choice")
        if self.uniform is not None and not self.uniform[0] < self.uniform[1]:
            raise ValueError(f"uniform: low must be < high, got {list(self.uniform)}")
        if self.integers is not None and not self.integers[0] <= self.integers[1]:
            raise ValueError(f"integers: low must be <= high, got {list(self.integers)}")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.normal is not None:
            return float(rng.normal(*self.normal))
        if self.integers is not None:
            return int(rng.integers(self.integers[0], self.integers[1], endpoint=True))
        assert self.choice is not None  # exactly one distribution (validated)
        return self.choice[int(rng.integers(len(self.choice)))]


class MonteCarlo(_Strict):
    """Seeded random variants: ``runs`` draws (per grid point) of every ``vary`` entry."""

    seed: int = 0
    runs: Annotated[int, Field(ge=1, le=100_000)]
    vary: Annotated[dict[str, Distribution], Field(min_length=1)]


class PlotSpec(_Strict):
    """A plot of metric ``y`` (per controller) against the varied value ``x``."""

    x: str
    y: Literal["rmse", "rmse_last5", "max_abs_error"] = "rmse_last5"


class SweepOutputs(_Strict):
    """Where the table and plots go (relative to the sweep file unless absolute)."""

    folder: str | None = Field(None, description="default: out/sweeps/<name> in the cwd")
    plots: list[PlotSpec] | None = Field(None, description="default: rmse_last5 against each numeric grid key")


class Sweep(_Strict):
    """A sweep file."""

    name: str | None = None
    description: str = ""
    base: str = Field(description="the base scenario, relative to the sweep file")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides of every run")
    grid: dict[str, list[Any] | Linspace] = Field(default_factory=dict)
    monte_carlo: MonteCarlo | None = None
    outputs: SweepOutputs = SweepOutputs()

    @model_validator(mode="after")
    def _check(self) -> Sweep:
        if not self.grid and self.monte_carlo is None:
            raise ValueError("give 'grid', 'monte_carlo' or both")
        for key, values in self.grid.items():
            if isinstance(values, list) and not values:
                raise ValueError(f"grid.{key}: needs at least one value")
        keys = [("set", k) for k in self.set] + [("grid", k) for k in self.grid]
        keys += [("monte_carlo.vary", k) for k in (self.monte_carlo.vary if self.monte_carlo else {})]
        seen: dict[str, str] = {}
        for section, key in keys:
            if not key or any(not part for part in key.split(".")):
                raise ValueError(f"{section}: '{key}' is not a dotted path")
            if key in seen:
                raise ValueError(f"'{key}' is given in both {seen[key]} and {section}")
            seen[key] = section
        runs = 1
        for values in self.grid.values():
            runs *= values.count if isinstance(values, Linspace) else len(values)
        runs *= self.monte_carlo.runs if self.monte_carlo else 1
        if runs > MAX_SWEEP_RUNS:
            raise ValueError(f"the sweep has {runs} runs; the limit is {MAX_SWEEP_RUNS} runs")
        if self.name is not None and (
            not self.name.strip() or any(c in self.name for c in "/\\\0") or self.name in (".", "..")
        ):
            raise ValueError(f"name: must be a plain name (no path separators, not empty), got {self.name!r}")
        if self.outputs.plots:
            varied = set(self.grid) | set(self.monte_carlo.vary if self.monte_carlo else ())
            for plot in self.outputs.plots:
                if plot.x not in varied:
                    raise ValueError(f"outputs.plots: x '{plot.x}' is not a varied key ({', '.join(sorted(varied))})")
        return self

    @property
    def varied(self) -> list[str]:
        """The varied keys: grid first, then Monte-Carlo."""
        return list(self.grid) + list(self.monte_carlo.vary if self.monte_carlo else ())


class RunSpec(BaseModel):
    """One run: its index, the varied values and the full list of ``--set`` overrides."""

    index: int
    values: dict[str, Any]
    overrides: list[str]
