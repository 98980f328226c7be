"""The tables of a report page: summary.json entries as HTML tables, with units.

Used by the run report (:mod:`adaptrack.outputs.report`) and the sweep report (:mod:`adaptrack.sweeps.report`).
"""

from __future__ import annotations

import html
import json
import math
from typing import Any

import numpy as np

__all__ = ["UNITS", "column_label", "estimates_table", "format_value", "html_table", "is_number", "metrics_tables",
           "scenario_table"]

# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------


def format_value(value: Any) -> str:
    """One table cell's HTML: numbers to 6 significant digits, matrices folded, missing values as a dash."""
    if value is None:
        return "&ndash;"
    if isinstance(value, bool):
        return "yes" if value else "<b>no</b>"
    if isinstance(value, float):
        return "&ndash;" if not math.isfinite(value) else f"{value:.6g}"
    if isinstance(value, (list, tuple)) and all(isinstance(v, (int, float)) for v in value):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    matrix = _matrix(value)
    if matrix is not None:
        if np.count_nonzero(matrix - np.diag(np.diag(matrix))) == 0:
            return "diag(" + ", ".join(f"{v:.4g}" for v in np.diag(matrix)) + ")"
        rows = "<br>".join(" ".join(f"{v:.4g}" for v in row) for row in matrix)
        return (
            f"<details><summary>{matrix.shape[0]}&times;{matrix.shape[1]} matrix</summary><code>{rows}</code></details>"
        )
    if isinstance(value, dict):
        return "<br>".join(f"{html.escape(str(k))}: {format_value(v)}" for k, v in value.items())
    if isinstance(value, list):
        return html.escape(json.dumps(value))
    return html.escape(str(value))


def _matrix(value: Any) -> np.ndarray | None:
    """A list of equal-length lists of numbers as an array (gains), else ``None``."""
    if not (isinstance(value, list) and value and all(isinstance(r, list) and r for r in value)):
        return None
    if len({len(r) for r in value}) != 1 or not all(is_number(v) for r in value for v in r):
        return None
    return np.array(value, dtype=float)


def _flatten(value: dict, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (lists and matrices are kept as values)."""
    out: dict = {}
    for key, item in value.items():
        name = f"{prefix}{key}"
        if isinstance(item, dict) and item:
            out.update(_flatten(item, f"{name}."))
        else:
            out[name] = item
    return out


def html_table(columns: list[str], rows: list[list[Any]], *, cls: str = "", table_id: str = "",
           raw: bool = False) -> str:
    """An HTML table of ``columns`` and ``rows`` (cells through :func:`format_value` unless ``raw``)."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{v if raw else format_value(v)}</td>" for v in row) + "</tr>" for row in rows)
    ident = f' id="{table_id}"' if table_id else ""
    return (f'<div class="scroll"><table class="{cls}"{ident}><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table></div>")


UNITS = {"rmse": "rad", "rmse_last5": "rad", "max_abs_error": "rad", "wall_time": "s", "t_start": "s", "t_end": "s",
          "rmse_last2": "rad", "torque_rms": "N m", "torque_rms_per_joint": "N m", "recovery_time": "s", "t_event": "s",
          "level_before": "rad", "threshold": "rad", "Lambda": "1/s", "K_D": "N m s/rad", "K_p": "N m/rad",
          "K_v": "N m s/rad", "effort_rms": "N m", "rmse_per_joint": "rad", "rmse_last5_per_joint": "rad"}


def column_label(column: str) -> str:
    """``slotine_li.rmse`` -> ``slotine_li.rmse [rad]``; ``wall_time`` -> ``wall_time [s]``."""
    unit = UNITS.get(column.rsplit(".", 1)[-1])
    return f"{column} [{unit}]" if unit else column


def _label(key: str, table: str = "") -> str:
    """A column name with its unit: ``torque_rms_per_joint.panda_joint1 [N m]``.

    The unit comes from the column's last name part, else an earlier one, else the table's
    name (``rmse_per_joint`` columns are joints, in rad).
    """
    parts = (f"{table}.{key}" if table else key).split(".")
    unit = UNITS.get(parts[-1]) or next((UNITS[p] for p in reversed(parts[:-1]) if p in UNITS), None)
    return f"{key} [{unit}]" if unit else key


def metrics_tables(summary: dict) -> str:
    """HTML tables of a ``summary.json``'s ``controllers`` entry.

    Scalars become one row per controller; flat dictionaries (per joint, effort, recovery...)
    one table each, a row per controller; lists of rows (the payload phases) one table with a
    controller column; a divergence its message. Entries added to summary.json later show up
    without a change here.
    """
    controllers: dict = summary.get("controllers", {})
    if not controllers:
        return "<p>No controller results.</p>"
    skip = {"csv", "file"}  # the trajectory file of each controller: the folder shows it
    scalars: list[str] = []
    flat: dict[str, list[str]] = {}
    lists: list[str] = []
    other: list[str] = []
    for entry in controllers.values():
        for key, value in entry.items():
            if key in skip or key == "diverged":
                continue
            if isinstance(value, dict) and all(not isinstance(v, list) or _matrix(v) is not None
                                               for v in _flatten(value).values()):
                cols = flat.setdefault(key, [])
                cols.extend(c for c in _flatten(value) if c not in cols)
            elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
                if key not in lists:
                    lists.append(key)
            elif isinstance(value, (dict, list)):
                if key not in other:
                    other.append(key)
            elif key not in scalars:
                scalars.append(key)
    parts = ['<h3>Per controller</h3>',
             html_table(["controller", *[_label(k) for k in scalars]],
                    [[name, *[entry.get(k) for k in scalars]] for name, entry in controllers.items()], cls="metrics")]
    for key in lists:
        cols = []
        for entry in controllers.values():
            for row in entry.get(key) or []:
                cols.extend(c for c in row if c not in cols)
        rows = [
            [name, *[row.get(c) for c in cols]] for name, entry in controllers.items() for row in entry.get(key) or []
        ]
        title = "Per payload phase" if key == "phases" else key
        parts += [
            f"<h3>{html.escape(title)}</h3>",
            html_table(["controller", *[_label(c) for c in cols]], rows, cls="metrics"),
        ]
    for key, cols in flat.items():
        rows = [[name, *[_flatten(entry.get(key) or {}).get(c) for c in cols]] for name, entry in controllers.items()]
        # nested entries (torque_rms_per_joint.panda_joint1) are headed by their last part
        prefixes = sorted({c.rsplit(".", 1)[0] for c in cols if "." in c})
        title = key + (f" (then {', '.join(prefixes)})" if prefixes else "")
        heads = [_label(c, key).rsplit(".", 1)[-1] if "." in c else _label(c, key) for c in cols]
        parts += [f"<h3>{html.escape(title)}</h3>", html_table(["controller", *heads], rows, cls="metrics")]
    for key in other:
        rows = [[name, entry.get(key)] for name, entry in controllers.items()]
        parts += [f"<h3>{html.escape(key)}</h3>", html_table(["controller", key], rows, cls="metrics")]
    diverged = [
        [name, entry["diverged"].get("message", "")] for name, entry in controllers.items() if entry.get("diverged")
    ]
    if diverged:
        parts += ['<h3 class="bad">Diverged</h3>', html_table(["controller", "message"], diverged, cls="metrics bad")]
    return "\n".join(parts)


def scenario_table(outcome, summary: dict) -> str:
    """The report's "Scenario" section: robot, controller, law, trajectory, simulation and payloads of the run."""
    prep = outcome.prepared
    sc = prep.file.scenario
    controller = prep.controllers[0]
    param = getattr(controller, "parameterization", None)
    law = getattr(controller, "law", None)
    robot = summary.get("robot", {})
    rows = [
        ["scenario", f"{prep.file.name} ({html.escape(str(prep.file.path))})"],
        ["description", html.escape(sc.description or "")],
        ["robot", f"{html.escape(str(robot.get('name')))}, {robot.get('dof')} DOF, joints "
                  f"{html.escape(', '.join(robot.get('joints', [])))}"
                  + (f"; locked: {html.escape(', '.join(robot['locked_joints']))}"
                     if robot.get("locked_joints") else "")],
        ["controller under test", html.escape(controller.name)
         + (f"; parameterization {html.escape(param.kind)} ({param.size} estimates)" if param is not None else "")
         + (f"; law {html.escape(type(law).__name__)}" if law is not None else "")],
        ["baselines", html.escape(", ".join(c.name for c in prep.controllers[1:]) or "none")],
        ["simulation", f"dt = {sc.simulation.dt:g} s, duration = {sc.simulation.duration:g} s, "
                       f"integrator {html.escape(str(sc.simulation.integrator))}"
                       + (f", sampled at {sc.simulation.control_rate:g} Hz"
                          if sc.simulation.mode == "sampled" else "")],
        ["payloads", "<br>".join(
            f"{html.escape(p['name'])}: {p['mass']:g} kg at {html.escape(p['frame'])}, attached {p['t_on']:g} s"
            + (f", detached {p['t_off']:g} s" if p.get("t_off") is not None else "")
            for p in summary.get("payloads", []))
         or "none"],
        ["seed", str(summary.get("seed"))],
        ["complete", "yes" if summary.get("complete") else '<b class="bad">no (a controller diverged)</b>'],
        ["scenario sha256", f"<code>{html.escape(str(summary.get('scenario_sha256', '')))}</code>"],
        ["versions", html.escape(", ".join(f"{k} {v}" for k, v in summary.get("versions", {}).items()))],
    ]
    return html_table(["", ""], rows, cls="summary", raw=True)


def estimates_table(summary: dict) -> str:
    """The controller under test's estimates (initial, final, true) as an HTML table; empty without estimates."""
    params = summary.get("parameters") or {}
    if not params:
        return ""
    rows = [[name, v.get("initial"), v.get("final"), v.get("true")] for name, v in params.items()]
    return "<h3>Estimates (controller under test)</h3>" + html_table(
        ["parameter", "initial", "final", "true (last phase)"], rows, cls="metrics"
    )


def is_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
