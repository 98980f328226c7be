"""The figures a run can draw (``outputs.plots``), one entry per figure.

Each figure's own module declares its entry with :func:`register_figure`: its file stem, its
place in the drawing order, whether it shows the controller under test alone, one line of
description, and ``build(context) -> FigureSpec | str`` (the figure, or the reason it does not
apply to the run, which leaves it absent). :func:`figure_entries` imports every module of
:mod:`adaptrack.outputs.figures` first, so a new figure is one new module there: the scenario
schema's ``outputs.plots`` literal (:mod:`adaptrack.scenario.schema`), ``run --plots``, the
PNG files and the report's charts (:mod:`adaptrack.outputs.plots`) follow. Nothing else names a
figure.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adaptrack.outputs.figure_spec import (
    MAX_POINTS,
    Event,
    FigureSpec,
    TraceSpec,
    controller_colors,
    decimate,
    decimate_columns,
    payload_events,
    signal_rows,
)
from adaptrack.registry import Registry

__all__ = ["FigureContext", "FigureEntry", "figure_entries", "figure_names", "register_figure"]


@dataclass
class FigureContext:
    """What a figure's builder is given: one run's results and what the scenario knows of it.

    Attributes:
        results: Controller name -> :class:`~adaptrack.sim.results.Result`; the first one is the
            controller under test (its estimates and diagnostics are drawn).
        robot: The nominal :class:`~adaptrack.model.robots.Robot` (effort limits, end-effector
            kinematics, units), or ``None``.
        payloads: The plant's payload schedule (labels of the events).
        parameterization: The adapted :class:`~adaptrack.model.parameters.Parameterization` of
            the controller under test, or ``None``.
        name: Scenario name, in the titles.
        max_points: Points per series at most (min/max decimation).
        gamma: Adaptation gain of the controller under test, shape (p, p), or ``None``.
        main: The controller under test's result.
        t_end: Its last time [s].
        events: The payload events drawn on every panel.
        colors: Controller name -> colour.
        model: The robot's Pinocchio model, or ``None``.
        joints: The joint names.
    """

    results: dict
    robot: Any = None
    payloads: Any = ()
    parameterization: Any = None
    name: str = "run"
    max_points: int = MAX_POINTS
    gamma: Any = None
    main: Any = field(init=False)
    t_end: float = field(init=False)
    events: list[Event] = field(init=False)
    colors: dict = field(init=False)
    model: Any = field(init=False)
    joints: Any = field(init=False)
    _decimated: dict = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.results = dict(self.results)
        self.main = next(iter(self.results.values()))
        self.t_end = float(self.main.time[-1]) if self.main.time.size else 0.0
        if self.payloads:
            self.events = payload_events(self.payloads, self.t_end)
        else:
            self.events = [Event(float(t), "payload change") for t in self.main.event_times]
        self.colors = controller_colors(self.results)
        self.model = self.robot.model if self.robot is not None else None
        self.joints = self.main.joint_names

    def joint_unit(self, j: int, derivative: int = 0) -> str:
        """Unit of joint ``j``'s position (derivative 0), velocity (1) or effort (2)."""
        prismatic = False
        if self.model is not None:
            for joint in self.model.joints[1:]:
                if joint.idx_v <= j < joint.idx_v + joint.nv:
                    prismatic = "P" in joint.shortname().replace("Planar", "")
                    break
        if derivative == 2:
            return "N" if prismatic else "N m"
        base = "m" if prismatic else "rad"
        return base if derivative == 0 else f"{base}/s"

    def joint_series(self, result, signal: str, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Column ``j`` of a signal, decimated; every column of it read once for all figures."""
        key = (id(result), signal)
        if key not in self._decimated:
            self._decimated[key] = decimate_columns(result.time, signal_rows(result, signal), self.max_points)
        return self._decimated[key][j]

    def controller_traces(self, signal: str, j: int | None = None, transform=None) -> list[TraceSpec]:
        """One trace per controller of ``signal`` (column ``j``, or ``transform`` of its rows)."""
        traces = []
        for label, result in self.results.items():
            if getattr(result, signal) is None:
                continue
            if j is not None and transform is None:
                x, yd = self.joint_series(result, signal, j)
            else:
                x, yd = decimate(result.time, signal_rows(result, signal, j, transform), self.max_points)
            traces.append(TraceSpec(label, x, yd, self.colors[label], group=label))
        return traces


@dataclass(frozen=True)
class FigureEntry:
    """One figure as a scenario names it.

    Attributes:
        name: The file stem and ``outputs.plots`` name.
        build: ``build(context) -> FigureSpec``, or the one-line reason it does not apply.
        order: Place in the drawing order (PNG files, report charts, summary manifest).
        description: One line for the docs and messages.
        main_only: Drawn from the controller under test alone (so it can be drawn while the
            other controllers still run).
    """

    name: str
    build: Callable[[FigureContext], FigureSpec | str]
    order: int = 100
    description: str = ""
    main_only: bool = False


_FIGURES: Registry[FigureEntry] = Registry("figure", "adaptrack.outputs.figures")


def register_figure(entry: FigureEntry) -> FigureEntry:
    """Add ``entry`` to the registry (called by the figure's module at import); returns it."""
    return _FIGURES.register(entry)


def figure_entries() -> dict[str, FigureEntry]:
    """Every registered figure by stem, in drawing order (``order``, then name)."""
    return _FIGURES.entries()


def figure_names() -> tuple[str, ...]:
    """The figure stems in drawing order (the names ``outputs.plots`` accepts)."""
    return _FIGURES.names()
