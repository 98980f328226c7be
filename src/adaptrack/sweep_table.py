"""A sweep's results table (``results.csv``, floats written with ``repr``) and its plots."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from .results import atomic_write_text
from .sweep_schema import METRICS, PlotSpec, Sweep

__all__ = ["plot_table", "read_table", "table_columns", "write_table"]


def table_columns(table: list[dict], varied: list[str]) -> list[str]:
    """The results table's columns: run, the varied keys, status, each controller's metrics, the rest."""
    controllers: list[str] = []
    for row in table:
        for key in row:
            name = key.rsplit(".", 1)[0] if key.endswith(tuple(f".{m}" for m in METRICS)) and key not in varied else None
            if name and name not in controllers:
                controllers.append(name)
    metric_cols = [f"{c}.{m}" for c in controllers for m in METRICS]
    return ["run", *varied, "status", *metric_cols, "complete", "wall_time", "worker_pid", "message"]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def write_table(path: Path, table: list[dict], varied: list[str]) -> None:
    """Write ``results.csv`` atomically: one row per run, the varied keys first, floats as ``repr``."""
    columns = table_columns(table, varied)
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
                if _is_number(r.get(spec.x)) and _is_number(r.get(f"{controller}.{spec.y}"))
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
