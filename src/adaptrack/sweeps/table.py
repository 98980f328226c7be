"""A sweep's results table (``results.csv``, floats written with ``repr``) and its plots."""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from adaptrack.io.atomic import atomic_write_text
from adaptrack.sweeps.schema import METRICS, PlotSpec, Sweep

__all__ = [
    "TableLog",
    "columns_for",
    "finished_rows",
    "plot_table",
    "read_table",
    "row_cells",
    "table_columns",
    "write_rows",
    "write_table",
]


def columns_for(controllers: list[str], varied: list[str]) -> list[str]:
    """The columns of ``results.csv`` for these controllers and varied keys."""
    metric_cols = [f"{c}.{m}" for c in controllers for m in METRICS]
    return ["run", *varied, "status", *metric_cols, "complete", "wall_time", "worker_pid", "message"]


def table_columns(table: list[dict], varied: list[str]) -> list[str]:
    """The results table's columns: run, the varied keys, status, each controller's metrics, the rest."""
    controllers: list[str] = []
    for row in table:
        for key in row:
            name = (
                key.rsplit(".", 1)[0] if key.endswith(tuple(f".{m}" for m in METRICS)) and key not in varied else None
            )
            if name and name not in controllers:
                controllers.append(name)
    return columns_for(controllers, varied)


def row_cells(columns: list[str], row: dict) -> list[str]:
    """The cell texts of one row (floats as ``repr``, so they read back bit for bit)."""
    return [_cell(row.get(c)) for c in columns]


def _line(columns: list[str], row: dict) -> str:
    buffer = io.StringIO(newline="")
    csv.writer(buffer).writerow(row_cells(columns, row))
    return buffer.getvalue()


def write_rows(path: Path, columns: list[str], rows: list[list[str]]) -> None:
    """Write ``results.csv`` atomically from cell texts (kept rows are copied as they were)."""
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    writer.writerow(columns)
    writer.writerows(rows)
    atomic_write_text(path, buffer.getvalue())


class TableLog:
    """``results.csv`` grown one finished run at a time, so an interrupted sweep keeps its rows.

    Opening writes the header (and the rows kept from an earlier, interrupted sweep) to a
    temporary file that replaces ``path`` atomically; :meth:`append` then adds each finished
    run as one ``write`` of one whole line to a file opened with ``O_APPEND``, flushed to disk
    at once. A crash can at worst leave the last line without its newline; :func:`finished_rows`
    drops such a line when the sweep is resumed.

    Args:
        path: The table.
        columns: Its header.
        kept: Raw rows (lists of cell texts) to keep, in order.
    """

    def __init__(self, path: Path, columns: list[str], kept: Sequence[list[str]] = ()):
        self.path = Path(path)
        self.columns = list(columns)
        buffer = io.StringIO(newline="")
        writer = csv.writer(buffer)
        writer.writerow(self.columns)
        for cells in kept:
            writer.writerow(cells)
        atomic_write_text(self.path, buffer.getvalue())
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def append(self, row: dict) -> None:
        """Add one finished run (one ``write`` call, then ``fsync``)."""
        assert self._fd is not None, "append after close"
        data = _line(self.columns, row).encode("utf-8")
        size = os.fstat(self._fd).st_size
        try:
            written = os.write(self._fd, data)
            if written != len(data):  # a short write (disk full): never leave half a line behind
                raise OSError(errno.ENOSPC, f"short write to {self.path} ({written} of {len(data)} bytes)")
            os.fsync(self._fd)
        except OSError:
            os.ftruncate(self._fd, size)  # the table as it was: whole lines only
            raise

    def close(self) -> None:
        """Close the file. Idempotent."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def finished_rows(path: Path, columns: list[str]) -> dict[int, list[str]] | None:
    """Raw rows of an earlier ``results.csv`` by run index, or ``None`` when it has other columns.

    A last line without its newline (a write cut short: :class:`TableLog` writes whole lines)
    is dropped. Anything else that no :class:`TableLog` writes is refused rather than skipped:
    the table could then not be proved to be the sweep's own.

    Raises:
        ValueError: Naming the line: a row of the wrong length, a run index that is not a
            whole number, a run twice. (``UnicodeDecodeError``, a ``ValueError``, when the file
            is not UTF-8 text.)
    """
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows or rows[0] != columns:
        return None
    out = {}
    for line, cells in enumerate(rows[1:], start=2):
        if len(cells) != len(columns):
            raise ValueError(f"line {line} has {len(cells)} cells, the header {len(columns)}")
        if not (cells[0].isascii() and cells[0].isdigit()):
            raise ValueError(f"line {line}: run {cells[0]!r} is not a run index")
        if int(cells[0]) in out:
            raise ValueError(f"line {line}: run {int(cells[0])} is there twice")
        out[int(cells[0])] = cells
    return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def write_table(path: Path, table: list[dict], varied: list[str], *, columns: list[str] | None = None) -> None:
    """Write ``results.csv`` atomically: one row per run, the varied keys first, floats as ``repr``.

    Args:
        path: The table.
        table: One dict per run.
        varied: The varied keys.
        columns: The header (default: from the controllers found in ``table``).
    """
    columns = table_columns(table, varied) if columns is None else columns
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in table:
        writer.writerow([_cell(row.get(c)) for c in columns])
    atomic_write_text(path, buffer.getvalue())


def read_table(path: str | Path) -> list[dict]:
    """Read ``results.csv`` back (numbers as float, exactly as written)."""
    rows = []
    with Path(path).open(newline="") as handle:
        for row in csv.DictReader(handle):
            parsed = {}
            for key, text in row.items():
                if text in ("True", "False"):
                    parsed[key] = text == "True"
                else:
                    try:
                        parsed[key] = float(text) if text != "" else None
                    except ValueError:
                        parsed[key] = text
            rows.append(parsed)
    return rows


def plot_table(out: Path, table: list[dict], sweep: Sweep) -> list[Path]:
    """Plot each ``outputs.plots`` entry (default: rmse_last5 against every numeric key) into ``out``.

    Returns:
        The written PNG paths.
    """
    specs = sweep.outputs.plots
    if specs is None:
        specs = [PlotSpec(x=k) for k in sweep.varied if all(_is_number(r.get(k)) for r in table)]
    if not specs or not table:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = [c[: -len(".rmse")] for c in table_columns(table, sweep.varied) if c.endswith(".rmse")]
    written = []
    for spec in specs:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for controller in controllers:
            points = sorted(
                (float(r[spec.x]), float(r[f"{controller}.{spec.y}"]))
                for r in table
                if _is_number(r.get(spec.x))
                and _is_number(r.get(f"{controller}.{spec.y}"))
                and r.get(f"{controller}.completed")
            )
            if points:
                xs, ys = zip(*points)
                ax.plot(xs, ys, "o-" if sweep.monte_carlo is None else "o", label=controller, ms=4)
        failed = [float(r[spec.x]) for r in table if r["status"] != "ok" and _is_number(r.get(spec.x))]
        for x in failed:
            ax.axvline(x, color="red", alpha=0.3, lw=1)
        ax.set_xlabel(spec.x)
        ax.set_ylabel(f"{spec.y} [rad]")
        ax.set_title(f"{sweep.name or 'sweep'}: {spec.y} against {spec.x}" + (" (red: not ok)" if failed else ""))
        ax.grid(True, alpha=0.4)
        ax.legend()
        fig.tight_layout()
        path = out / f"{spec.y}_vs_{spec.x.replace('.', '_')}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
