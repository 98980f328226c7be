"""Backend-free figure descriptions shared by the PNG renderer and the report page.

A :class:`FigureSpec` holds panels of decimated traces with labels and units, payload events,
limit lines and notes; :mod:`adaptrack.outputs.plots` builds them from a run, :mod:`adaptrack.outputs.render`
draws them with matplotlib and :mod:`adaptrack.outputs.report` with Plotly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "DECIMATION_CHUNK",
    "MAX_POINTS",
    "Event",
    "FigureSpec",
    "PanelSpec",
    "TraceSpec",
    "controller_colors",
    "decimate",
    "decimate_columns",
    "payload_events",
    "positive",
    "signal_rows",
]

#: Points per plotted series at most (twice the number of min/max buckets); the CSVs keep all.
MAX_POINTS = 2400
#: Rows of a series read at a time by :func:`decimate` (so a derived series never exists at full length).
DECIMATION_CHUNK = 65_536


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
        y_range: ``(low, high)`` of a linear y axis, in the data's unit, or ``None`` (the
            renderer's own, from every trace): set where a trace that is not data (a limit
            line) must not decide the scale.
    """

    ylabel: str
    traces: list[TraceSpec] = field(default_factory=list)
    log: bool = False
    note: str = ""
    y_range: tuple[float, float] | None = None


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

    def decimated(self, max_points: int) -> FigureSpec:
        """The same figure with every trace min/max-decimated to ``max_points`` points at most.

        The report's charts are the PNG figures' series decimated further (a few thousand
        points each, so this costs microseconds): the figures are computed once per run.
        """

        def thinner(tr: TraceSpec) -> TraceSpec:
            if tr.x.size <= max_points:
                return tr
            x, y = decimate(tr.x, tr.y, max_points)
            return replace(tr, x=x, y=y)

        panels = [replace(panel, traces=[thinner(tr) for tr in panel.traces]) for panel in self.panels]
        return replace(self, panels=panels)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------


def positive(y: np.ndarray) -> np.ndarray:
    """For a log axis: non-positive values become gaps (NaN)."""
    y = np.asarray(y, float)
    return np.where(y > 0, y, np.nan)


def decimate(
    x: np.ndarray, y, max_points: int = MAX_POINTS, *, chunk: int = DECIMATION_CHUNK
) -> tuple[np.ndarray, np.ndarray]:
    """Min/max decimation: each of ``max_points/2`` buckets keeps its extreme samples.

    Peaks survive (a plain stride would skip them); NaNs are kept as gaps (the first
    ``max_points/10`` of them). The series is read chunk by chunk (whole buckets at a time), so a
    derived series (a norm, a difference of logged signals) never exists at full length: pass
    ``y`` as a function of a row range.

    Args:
        x: Abscissa, shape (n,), non-decreasing.
        y: Ordinate, shape (n,), or a function ``y(start, stop)`` returning rows
            ``start:stop`` of it, shape (stop - start,).
        max_points: Largest number of points returned (its half is the number of buckets).
        chunk: Rows read at a time, at least (rounded up to whole buckets).

    Returns:
        ``(x, y)`` with at most ``max_points`` samples (more only by the kept NaNs), in order;
        every one is a sample of the series.
    """
    rows = y if callable(y) else (lambda a, b, _y=np.asarray(y, float): _y[a:b])  # noqa: B008
    return decimate_columns(x, lambda a, b: np.asarray(rows(a, b), float)[:, None], max_points, chunk=chunk)[0]


def decimate_columns(
    x: np.ndarray, rows, max_points: int = MAX_POINTS, *, chunk: int = DECIMATION_CHUNK
) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`decimate` of every column of a table read once, chunk by chunk.

    Args:
        x: Abscissa, shape (n,), non-decreasing.
        rows: ``rows(start, stop)`` returning rows ``start:stop`` of the table, shape
            (stop - start, m).
        max_points: As for :func:`decimate`.
        chunk: As for :func:`decimate`.

    Returns:
        One ``(x, y)`` per column, each what :func:`decimate` gives for that column alone.
    """
    x = np.asarray(x, float)
    n = len(x)
    if n <= max_points:
        whole = np.asarray(rows(0, n), float).reshape(n, -1)
        return [(x, whole[:, j]) for j in range(whole.shape[1])]
    buckets = max(1, max_points // 2)
    size = -(-n // buckets)  # ceil: every bucket but the last is full
    step = size * max(1, -(-chunk // size))
    kept_index: list[list[np.ndarray]] = []
    kept_value: list[list[np.ndarray]] = []
    gaps_left: np.ndarray | None = None
    for start in range(0, n, step):
        stop = min(n, start + step)
        values = np.asarray(rows(start, stop), float).reshape(stop - start, -1)
        width = values.shape[1]
        if gaps_left is None:
            gaps_left = np.full(width, max_points // 10)
            kept_index, kept_value = [[] for _ in range(width)], [[] for _ in range(width)]
        finite = np.isfinite(values)
        count = -(-(stop - start) // size)
        pad = np.zeros((count * size - (stop - start), width))
        lo = np.concatenate([np.where(finite, values, np.inf), pad + np.inf]).reshape(count, size, width)
        hi = np.concatenate([np.where(finite, values, -np.inf), pad - np.inf]).reshape(count, size, width)
        offsets = (np.arange(count) * size)[:, None]
        lows, highs = offsets + np.argmin(lo, axis=1), offsets + np.argmax(hi, axis=1)
        for j in range(width):
            local = [lows[:, j], highs[:, j]]
            if gaps_left[j] > 0:
                gaps = np.flatnonzero(~finite[:, j])[: gaps_left[j]]
                gaps_left[j] -= gaps.size
                local.append(gaps)
            if start == 0:
                local.append(np.zeros(1, int))
            if stop == n:
                local.append(np.full(1, stop - start - 1))
            local_index = np.unique(np.clip(np.concatenate(local), 0, stop - start - 1))
            kept_index[j].append(start + local_index)
            kept_value[j].append(values[local_index, j])
    out = []
    for index, value in zip(kept_index, kept_value):
        out.append((x[np.concatenate(index)], np.concatenate(value)))
    return out


def signal_rows(result, signal: str, column: int | None = None, transform=None):
    """Rows ``start:stop`` of a logged signal as a function, for :func:`~adaptrack.outputs.figure_spec.decimate`.

    The one place where the figures read a :class:`~adaptrack.sim.results.Result`'s series: a
    derived series (``transform``, e.g. a norm per row) is computed one chunk at a time, never
    at full length.

    Args:
        result: The run's :class:`~adaptrack.sim.results.Result`.
        signal: Attribute name (``"q"``, ``"e"``, ``"s"``, ``"tau"``, ``"V"``, ...).
        column: Column to take (a joint), or ``None`` for the whole row.
        transform: Function of the block of rows (after ``column``), or ``None``.

    Returns:
        ``rows(start, stop) -> ndarray``, or ``None`` when the result does not carry the signal.
    """
    values = getattr(result, signal)
    if values is None:
        return None

    def rows(start: int, stop: int) -> np.ndarray:
        block = values[start:stop]
        if column is not None:
            block = block[:, column]
        return transform(block) if transform is not None else block

    return rows


_CONTROLLER_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def controller_colors(names) -> dict[str, str]:
    """A fixed colour per controller, in order."""
    return {n: _CONTROLLER_COLORS[i % len(_CONTROLLER_COLORS)] for i, n in enumerate(names)}


def payload_events(payloads, t_end: float) -> list[Event]:
    """Labelled events of a payload schedule; simultaneous events share one line.

    Args:
        payloads: :class:`~adaptrack.sim.simulation.ScheduledPayload` items.
        t_end: Duration of the run [s]; later events are left out.
    """
    at: dict[float, list[str]] = {}
    for item in payloads:
        name = item.payload.name
        if item.t_on <= t_end + 1e-12:
            at.setdefault(round(float(item.t_on), 9), []).append(f"{name} attached")
        if math.isfinite(item.t_off) and item.t_off <= t_end + 1e-12:
            at.setdefault(round(float(item.t_off), 9), []).append(f"{name} detached")
    order = {"detached": 0, "attached": 1}
    return [
        Event(t, ", ".join(sorted(labels, key=lambda s: order[s.rsplit(" ", 1)[1]])))
        for t, labels in sorted(at.items())
    ]
