r"""Logs of a real (or simulated) arm: reading, column mapping, validation and resampling.

A log is a table (CSV or Parquet) with a ``time`` column [s] and, per joint ``<j>`` of the
robot, ``q_<j>`` [rad or m], optionally ``dq_<j>`` [rad/s or m/s] (differentiated from the
filtered ``q`` when absent) and ``tau_<j>`` [N m or N]: the names of adaptrack's own
``trajectory.csv``, so a simulated run is a valid log. Other layouts are mapped with a
:class:`ColumnMap` (``--columns``).

Every defect is a :class:`LogError` (one line naming the file, the column and what is allowed):
a missing column, a column of an unknown joint, a non-numeric cell, NaN / empty cells, time
that does not increase, fewer samples than needed. Non-uniform timestamps are resampled
(linearly) onto a uniform grid at the median step; :attr:`Log.notes` says so.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from adaptrack.errors import AdaptrackError

__all__ = ["ColumnMap", "Log", "LogError", "read_log"]

#: Relative spread of the time steps beyond which a log is resampled onto a uniform grid.
UNIFORM_TOLERANCE = 1e-3
#: Fewest samples a log must have (before filtering).
MIN_SAMPLES = 20


class LogError(AdaptrackError):
    """A log that cannot be identified from: the message names the file, the column and the fix."""


@dataclass(frozen=True)
class ColumnMap:
    """Where the signals are in a log's columns.

    Each pattern names one column per joint; ``{joint}`` is replaced by the joint's name,
    ``{i}`` by its 0-based index and ``{n}`` by its 1-based index.

    Attributes:
        time: Column of the time [s].
        q: Pattern of the joint positions.
        dq: Pattern of the joint velocities (``""``: not logged; differentiated).
        tau: Pattern of the joint torques.
    """

    time: str = "time"
    q: str = "q_{joint}"
    dq: str = "dq_{joint}"
    tau: str = "tau_{joint}"

    @classmethod
    def parse(cls, text: str | None) -> ColumnMap:
        """A map from ``"time=t,q=pos{n},dq=vel{n},tau=effort{n}"`` or a JSON file of those keys.

        Raises:
            LogError: An unknown key, a malformed entry, or a pattern without a joint placeholder.
        """
        if not text:
            return cls()
        path = Path(text)
        if text.endswith(".json") or path.is_file():
            try:
                entries = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                raise LogError(f"--columns {text}: not a readable JSON object ({exc})") from None
            if not isinstance(entries, dict):
                raise LogError(f"--columns {text}: expected a JSON object with keys time, q, dq, tau")
        else:
            entries = {}
            for item in text.split(","):
                key, sep, value = item.partition("=")
                if not sep:
                    raise LogError(f"--columns: '{item}' is not KEY=PATTERN (keys: time, q, dq, tau)")
                entries[key.strip()] = value.strip()
        unknown = sorted(set(entries) - {"time", "q", "dq", "tau"})
        if unknown:
            raise LogError(f"--columns: unknown key '{unknown[0]}'; allowed keys: time, q, dq, tau")
        out = cls(**{k: str(v) for k, v in entries.items()})
        for key in ("q", "dq", "tau"):
            pattern = getattr(out, key)
            if pattern and not re.search(r"\{(joint|i|n)\}", pattern):
                raise LogError(f"--columns: {key}={pattern} needs a placeholder {{joint}}, {{i}} or {{n}}")
        return out

    def column(self, key: str, joint: str, index: int) -> str:
        """The column of signal ``key`` (``q``, ``dq``, ``tau``) for one joint."""
        return getattr(self, key).replace("{joint}", joint).replace("{i}", str(index)).replace("{n}", str(index + 1))

    def as_dict(self) -> dict:
        """The map as recorded in identification.json."""
        return {"time": self.time, "q": self.q, "dq": self.dq, "tau": self.tau}


@dataclass
class Log:
    """One log, validated and on a uniform time grid.

    Attributes:
        path: The file.
        time: Times [s], shape (N,), uniform.
        q: Joint positions, shape (N, nv).
        dq: Joint velocities, shape (N, nv), or ``None`` (not logged).
        tau: Joint torques, shape (N, nv).
        joint_names: The robot's joints, in the columns' order.
        rate: Sampling rate [Hz].
        rows: Rows read from the file.
        resampled: Whether the timestamps were non-uniform and the log was resampled.
        notes: What was done to it, for identification.json.
    """

    path: Path
    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None
    tau: np.ndarray
    joint_names: tuple[str, ...]
    rate: float
    rows: int
    resampled: bool = False
    notes: list[str] = field(default_factory=list)

    def describe(self) -> dict:
        """JSON-ready description (file, rows, rate, duration, resampling)."""
        return {
            "file": str(self.path),
            "rows": self.rows,
            "rate_hz": self.rate,
            "duration_s": float(self.time[-1] - self.time[0]),
            "velocities": "logged" if self.dq is not None else "differentiated from q",
            "resampled": self.resampled,
            "notes": list(self.notes),
        }


def _read_table(path: Path) -> tuple[list[str], _Columns]:
    """Column names and the columns of a CSV or Parquet file (empty cells as NaN)."""
    if not path.is_file():
        raise LogError(f"{path}: log file not found")
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            table = pq.read_table(path)
        elif suffix in (".csv", ".txt", ""):
            import pyarrow.csv as pa_csv

            table = pa_csv.read_csv(path)
        else:
            raise LogError(f"{path}: unknown log format '{suffix}'; allowed: .csv, .parquet")
    except LogError:
        raise
    except Exception as exc:  # pyarrow's errors: ArrowInvalid and friends
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LogError(f"{path}: not a readable {suffix.lstrip('.') or 'csv'} table ({first})") from None
    return [str(n) for n in table.column_names], _Columns(table)


class _Columns:
    """A table's columns as float arrays, converted on first use (a log may hold many unused ones)."""

    def __init__(self, table):
        self.table = table
        self.names = set(table.column_names)
        self.cache: dict[str, np.ndarray | None] = {}

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def __getitem__(self, name: str) -> np.ndarray | None:
        """The column as float64, or ``None`` when it is not numeric."""
        if name not in self.cache:
            import pyarrow as pa

            column = self.table.column(name)
            numeric = (
                pa.types.is_floating(column.type) or pa.types.is_integer(column.type) or pa.types.is_null(column.type)
            )
            self.cache[name] = column.to_numpy(zero_copy_only=False).astype(float) if numeric else None
        return self.cache[name]


def read_log(
    path: str | Path,
    joint_names: Sequence[str],
    columns: ColumnMap | None = None,
    *,
    robot_name: str = "the robot",
) -> Log:
    """Read, validate and (if needed) resample one log.

    Args:
        path: CSV or Parquet file.
        joint_names: The robot's joints, in velocity order.
        columns: Where the signals are (default: adaptrack's ``trajectory.csv`` names).
        robot_name: For messages.

    Returns:
        The :class:`Log`.

    Raises:
        LogError: A missing or non-numeric column, a column of a joint the robot does not have,
            NaN or empty cells, time that does not increase, fewer than :data:`MIN_SAMPLES` rows.
    """
    path = Path(path)
    columns = columns or ColumnMap()
    names, table = _read_table(path)
    joints = tuple(joint_names)
    _check_joint_columns(path, names, joints, columns, robot_name)
    wanted = {"time": [columns.time]}
    for key in ("q", "dq", "tau"):
        if key == "dq" and not columns.dq:
            continue
        wanted[key] = [columns.column(key, j, i) for i, j in enumerate(joints)]
    has_dq = "dq" in wanted and all(c in table for c in wanted["dq"])
    if "dq" in wanted and not has_dq and any(c in table for c in wanted["dq"]):
        missing = next(c for c in wanted["dq"] if c not in table)
        raise LogError(
            f"{path}: column '{missing}' missing (the velocities are logged for some joints only; "
            f"log every joint's or none)"
        )
    if not has_dq:
        wanted.pop("dq", None)
    for cols in wanted.values():
        for c in cols:
            if c not in table:
                found = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
                raise LogError(
                    f"{path}: column '{c}' missing (needed: {columns.time}, {columns.q}, {columns.tau} per joint of "
                    f"{robot_name}: {', '.join(joints)}; found: {found}); map other names with --columns"
                )
            if table[c] is None:
                raise LogError(f"{path}: column '{c}' is not numeric")
    data = {
        key: np.column_stack([cast(np.ndarray, table[c]) for c in cols])  # each checked not None above
        for key, cols in wanted.items()
    }
    time = data["time"][:, 0]
    rows = time.size
    used = np.column_stack([data[k] for k in data])
    bad = ~np.all(np.isfinite(used), axis=1)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        flat = [c for key in data for c in wanted[key]]
        column = flat[int(np.flatnonzero(~np.isfinite(used[k]))[0])]
        raise LogError(
            f"{path}: {int(bad.sum())} row(s) hold NaN, inf or empty cells (first: data row {k + 1}, column "
            f"'{column}'); remove or fill them"
        )
    if rows < MIN_SAMPLES:
        raise LogError(f"{path}: {rows} samples; at least {MIN_SAMPLES} are needed")
    steps = np.diff(time)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise LogError(
            f"{path}: column '{columns.time}' does not increase at data row {k + 2} "
            f"(t = {time[k + 1]:.9g} s after {time[k]:.9g} s); sort the log or drop repeated rows"
        )
    dt = float(np.median(steps))
    log = Log(path, time, data["q"], data.get("dq"), data["tau"], joints, 1.0 / dt, rows)
    if float(np.max(np.abs(steps - dt))) > UNIFORM_TOLERANCE * dt:
        _resample(log, dt)
    return log


def _check_joint_columns(
    path: Path, names: Sequence[str], joints: tuple[str, ...], columns: ColumnMap, robot_name: str
) -> None:
    """Refuse a log whose per-joint columns name joints the robot does not have."""
    pattern = columns.q
    if "{joint}" not in pattern:
        return
    head, _, tail = pattern.partition("{joint}")
    regex = re.compile("^" + re.escape(head) + r"(.+)" + re.escape(tail) + "$")
    dq_head = columns.dq.partition("{joint}")[0] if columns.dq else None
    logged = []
    for name in names:
        if dq_head and name.startswith(dq_head) and dq_head != head:
            continue
        if name.startswith(f"{head}d_") and head == "q_":  # trajectory.csv's desired motion q_d_<j>
            continue
        match = regex.match(name)
        if match:
            logged.append(match.group(1))
    foreign = [j for j in logged if j not in joints]
    if foreign:
        raise LogError(
            f"{path}: the log's joints ({', '.join(logged)}) do not match {robot_name}'s "
            f"({', '.join(joints)}): '{pattern.replace('{joint}', foreign[0])}' names an unknown joint; "
            f"use the matching --robot or map the columns with --columns"
        )


def _resample(log: Log, dt: float) -> None:
    """Linear interpolation of every signal onto ``t0 + k dt`` (in place)."""
    t0, t1 = float(log.time[0]), float(log.time[-1])
    count = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
    grid = t0 + dt * np.arange(count)
    steps = np.diff(log.time)

    def interp(values: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(grid, log.time, values[:, j]) for j in range(values.shape[1])])

    log.q = interp(log.q)
    log.tau = interp(log.tau)
    if log.dq is not None:
        log.dq = interp(log.dq)
    log.notes.append(
        f"timestamps not uniform (steps {steps.min():.6g} .. {steps.max():.6g} s): resampled linearly onto "
        f"{count} samples at the median step {dt:.6g} s"
    )
    log.time = grid
    log.resampled = True


def joint_maps(mapping: Mapping[str, str]) -> ColumnMap:
    """A :class:`ColumnMap` from a plain mapping (Python API)."""
    return ColumnMap(**dict(mapping))
