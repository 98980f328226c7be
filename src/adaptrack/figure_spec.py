"""Backend-free figure descriptions shared by the PNG renderer and the report page.

A :class:`FigureSpec` holds panels of decimated traces with labels and units, payload events,
limit lines and notes; :mod:`adaptrack.plots` builds them from a run, :mod:`adaptrack.plot_render`
draws them with matplotlib and :mod:`adaptrack.report` with Plotly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MAX_POINTS", "Event", "FigureSpec", "PanelSpec", "TraceSpec", "decimate"]

#: Points per plotted series at most (twice the number of min/max buckets); the CSVs keep all.
MAX_POINTS = 2400


@dataclass(frozen=True)
class Event:
    """A payload event drawn as a labelled vertical line.

    Attributes:
        time: Time of the event [s].
        label: What happened, e.g. ``"box_1kg attached"``.
    """

    time: float
    label: str


@dataclass
class TraceSpec:
    """One plotted series.

    Attributes:
        label: Legend entry.
        x: Abscissa (time [s]), shape (n,).
        y: Ordinate, shape (n,); NaN leaves a gap.
        color: CSS colour.
        dash: Drawn dashed (truths, limits).
        width: Line width [pt].
        group: Controller the trace belongs to (the report's toggles), or ``""``.
        role: ``"controller"``, ``"desired"``, ``"estimate"``, ``"truth"``, ``"limit"`` or
            ``"key"`` (an empty series that only explains a line style in the legend).
        legend: Listed in the legend (a truth is named by hover only; one key explains them).
    """

    label: str
    x: np.ndarray
    y: np.ndarray
    color: str
    dash: bool = False
    width: float = 1.1
    group: str = ""
    role: str = "controller"
    legend: bool = True


@dataclass
class PanelSpec:
    """One axes: a y label with units, traces, optional log scale and a note.

    Attributes:
        ylabel: Quantity and unit, e.g. ``"panda_joint1 [rad]"``.
        traces: Series, drawn in order.
        log: Logarithmic y axis.
        note: Text shown in the panel (what is absent and why, what was marked).
    """

    ylabel: str
    traces: list[TraceSpec] = field(default_factory=list)
    log: bool = False
    note: str = ""


@dataclass
class FigureSpec:
    """One figure: stacked panels sharing the time axis.

    Attributes:
        key: File stem (``tracking`` -> ``tracking.png``).
        title: Figure title.
        panels: Panels, top to bottom.
        events: Payload events, drawn on every panel and labelled on the top one.
        caption: One or two lines under the title (what the dashed lines are, ...).
        xlabel: Label of the shared x axis.
    """

    key: str
    title: str
    panels: list[PanelSpec]
    events: list[Event] = field(default_factory=list)
    caption: str = ""
    xlabel: str = "time [s]"

    @property
    def filename(self) -> str:
        """PNG file name."""
        return f"{self.key}.png"


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------


def decimate(x: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimation: each of ``max_points/2`` buckets keeps its extreme samples.

    Peaks survive (a plain stride would skip them); NaNs are kept as gaps.

    Args:
        x: Abscissa, shape (n,), non-decreasing.
        y: Ordinate, shape (n,).
        max_points: Largest number of points returned.

    Returns:
        ``(x, y)`` with at most ``max_points`` samples, in order.
    """
    n = len(x)
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if n <= max_points:
        return x, y
    buckets = max(1, max_points // 2)
    size = -(-n // buckets)  # ceil: every bucket but the last is full
    finite = np.isfinite(y)
    lo_val = np.where(finite, y, np.inf)
    hi_val = np.where(finite, y, -np.inf)
    pad = buckets * size - n
    lo_val = np.concatenate([lo_val, np.full(pad, np.inf)]).reshape(buckets, size)
    hi_val = np.concatenate([hi_val, np.full(pad, -np.inf)]).reshape(buckets, size)
    offsets = np.arange(buckets) * size
    keep = np.concatenate([[0, n - 1], offsets + np.argmin(lo_val, axis=1), offsets + np.argmax(hi_val, axis=1),
                           np.flatnonzero(~finite)[: max_points // 10]])
    index = np.unique(np.clip(keep, 0, n - 1))
    return x[index], y[index]
