"""The tables of a report page: summary.json entries as HTML tables, with units.

Used by the run report (:mod:`adaptrack.outputs.report`) and the sweep report (:mod:`adaptrack.sweeps.report`).
"""

from __future__ import annotations

import html
import json
import math
import re
from typing import Any

import numpy as np

__all__ = [
    "UNITS",
    "column_label",
    "controller_status",
    "detail_sections",
    "estimates_table",
    "format_value",
    "estimate_notes",
    "headline_table",
    "html_table",
    "is_number",
    "metrics_tables",
    "scenario_table",
]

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


def _flatten(value: Any, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (lists and matrices are kept as values).

    Takes every shape a summary field has: a value that is not a mapping (``model: nominal``
    beside another controller's ``model: {scaled: 0.5}``) is one entry named by ``prefix``
    (``""`` at the top).
    """
    if not isinstance(value, dict):
        return {prefix[:-1] if prefix.endswith(".") else prefix: value}
    out: dict = {}
    for key, item in value.items():
        name = f"{prefix}{key}"
        if isinstance(item, dict) and item:
            out.update(_flatten(item, f"{name}."))
        else:
            out[name] = item
    return out


def _is_scalar(value: Any) -> bool:
    """A value one table cell shows as it is (not a mapping, not a list)."""
    return not isinstance(value, (dict, list, tuple))


def _is_flat(value: dict) -> bool:
    """A mapping whose flattened leaves are scalars, number lists or matrices (one row of a table)."""
    return all(
        _is_scalar(v) or _matrix(v) is not None or (isinstance(v, list) and all(is_number(x) for x in v))
        for v in _flatten(value).values()
    )


def _columns(value: Any) -> dict:
    """One controller's cells of a flat table: a mapping flattened, a scalar under the key's own column ``""``."""
    if value is None:
        return {}
    return _flatten(value) if isinstance(value, dict) else {"": value}


def html_table(
    columns: list[str], rows: list[list[Any]], *, cls: str = "", table_id: str = "", raw: bool = False
) -> str:
    """An HTML table of ``columns`` and ``rows`` (cells through :func:`format_value` unless ``raw``)."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{v if raw else format_value(v)}</td>" for v in row) + "</tr>" for row in rows)
    ident = f' id="{table_id}"' if table_id else ""
    return (
        f'<div class="scroll"><table class="{cls}"{ident}><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table></div>"
    )


UNITS = {
    "rmse": "rad",
    "rmse_last5": "rad",
    "max_abs_error": "rad",
    "wall_time": "s",
    "t_start": "s",
    "t_end": "s",
    "rmse_last2": "rad",
    "torque_rms": "N m",
    "torque_rms_per_joint": "N m",
    "recovery_time": "s",
    "t_event": "s",
    "level_before": "rad",
    "threshold": "rad",
    "Lambda": "1/s",
    "K_D": "N m s/rad",
    "K_p": "N m/rad",
    "K_v": "N m s/rad",
    "effort_rms": "N m",
    "rmse_per_joint": "rad",
    "rmse_last5_per_joint": "rad",
}


def column_label(column: str) -> str:
    """``slotine_li.rmse`` -> ``slotine_li.rmse [rad]``; ``wall_time`` -> ``wall_time [s]``."""
    unit = UNITS.get(column.rsplit(".", 1)[-1])
    return f"{column} [{unit}]" if unit else column


def _unit(part: str) -> str | None:
    """The unit of one name part (``rmse_last1_5_per_joint`` and the like are errors in rad)."""
    return UNITS.get(part) or ("rad" if re.fullmatch(r"rmse_last\d+(_\d+)?(_per_joint)?", part) else None)


def _label(key: str, table: str = "") -> str:
    """A column name with its unit: ``torque_rms_per_joint.panda_joint1 [N m]``.

    The unit comes from the column's last name part, else an earlier one, else the table's
    name (``rmse_per_joint`` columns are joints, in rad).
    """
    # rmse_last1.5 (a short run's final window) holds a dot of its own: one name part, not two
    parts = re.sub(r"(rmse_last\d+)\.(\d+)", r"\1_\2", f"{table}.{key}" if table else key).split(".")
    unit = _unit(parts[-1]) or next((_unit(p) for p in reversed(parts[:-1]) if _unit(p)), None)
    return f"{key} [{unit}]" if unit else key


#: Headline metrics: summary key, column label, unit.
_HEADLINE = (("rmse", "RMSE", "rad"), ("max_abs_error", "max |e|", "rad"))


def _last_window_key(entry: dict) -> str | None:
    """The key of the "last N s" RMSE (``rmse_last5``, ``rmse_last2.5``), if the entry has one."""
    return next((k for k in entry if k.startswith("rmse_last") and not k.endswith("_per_joint")), None)


def controller_status(entry: dict) -> tuple[str, bool]:
    """What a reader should know first about a controller's numbers, and whether it is bad.

    summary.json's own ``status`` when it has one; else the divergence (its message), a run
    that did not complete, or the integration-accuracy warning; else ``"ok"``.
    """
    status = entry.get("status")
    if isinstance(status, str) and status:
        return status, status != "ok"
    if isinstance(status, dict) and status.get("text"):
        return str(status["text"]), status.get("ok") is not True
    diverged = entry.get("diverged")
    if diverged:
        return "diverged: " + str(diverged.get("message", "") if isinstance(diverged, dict) else diverged), True
    if entry.get("completed") is False:
        return "incomplete", True
    warning = (entry.get("integration") or {}).get("warning") if isinstance(entry.get("integration"), dict) else None
    if warning:
        return f"inaccurate: {warning}", True
    return "ok", False


def headline_table(summary: dict) -> str:
    """The per-controller table a reader reads first: RMSE, last-N-s RMSE, max |e|, torque RMS, status.

    A diverged controller's errors are not numbers to compare (they are those of the finite
    samples before it diverged): its cells are blank and its status says why.
    """
    controllers: dict = summary.get("controllers", {})
    if not controllers:
        return "<p>No controller results.</p>"
    last = next((k for e in controllers.values() for k in [_last_window_key(e)] if k), None)
    window = last[len("rmse_last") :] if last else ""
    columns = (
        ["controller", "RMSE [rad]"]
        + ([f"RMSE, last {window} s [rad]"] if last else [])
        + ["max |e| [rad]", "torque RMS [N m]", "status"]
    )
    rows = []
    for name, entry in controllers.items():
        text, bad = controller_status(entry)
        diverged = bool(entry.get("diverged"))
        effort = entry.get("effort")
        torque = effort.get("torque_rms") if isinstance(effort, dict) else entry.get("torque_rms")
        cells = [entry.get("rmse")] + ([entry.get(last)] if last else []) + [entry.get("max_abs_error"), torque]
        cells = ["&ndash;" if diverged else format_value(v) for v in cells]
        status = f'<span class="bad">{html.escape(text)}</span>' if bad else html.escape(text)
        rows.append([html.escape(name), *cells, status])
    return html_table(columns, rows, cls="metrics headline", table_id="headline", raw=True)


def _joint_table(controllers: dict, key: str, unit: str | None) -> str:
    """A flat mapping per controller (per joint) as a table: a row per controller, a column per name."""
    cols: list[str] = []
    for entry in controllers.values():
        value = entry.get(key)
        if isinstance(value, dict):
            cols.extend(c for c in _flatten(value) if c not in cols)
    rows = [[name, *[_flatten(entry.get(key) or {}).get(c) for c in cols]] for name, entry in controllers.items()]
    heads = [c + (f" [{unit}]" if unit else "") for c in cols]
    return html_table(["controller", *heads], rows, cls="metrics")


_INTEGRATION = {  # key -> (label, unit)
    "dt": ("dt", "s"),
    "reference_dt": ("compared with dt", "s"),
    "compared_over": ("compared over", "s"),
    "window": ("window", "s"),
    "q_error": ("q error", "rad"),
    "dq_error": ("dq error", "rad/s"),
    "q_error_max": ("max q error", "rad"),
    "dq_error_max": ("max dq error", "rad/s"),
    "tracking_error": ("tracking error it is compared with", "rad"),
    "velocity_error": ("velocity error it is compared with", "rad/s"),
    "q_ratio": ("q error / tracking error", ""),
    "dq_ratio": ("dq error / velocity error", ""),
    "warning": ("warning", ""),
}


def _interval(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(is_number(v) for v in value):
        return f"{value[0]:g} &ndash; {value[1]:g}"
    return format_value(value)


def _integration_table(controllers: dict) -> str:
    """The integration-accuracy estimates as a table: one row per controller, labelled with units."""
    entries = {name: e.get("integration") for name, e in controllers.items() if isinstance(e.get("integration"), dict)}
    keys: list[str] = []
    for value in entries.values():
        keys.extend(k for k in value if k not in keys and k != "method")
    methods = {str(v.get("method")) for v in entries.values() if v.get("method")}
    heads = []
    for k in keys:
        label, unit = _INTEGRATION.get(k, (k, UNITS.get(k, "")))
        heads.append(f"{label} [{unit}]" if unit else label)
    rows = [
        [
            html.escape(name),
            *[
                _interval(value.get(k))
                if k not in ("warning",)
                else (html.escape(str(value.get(k))) if value.get(k) else "none")
                for k in keys
            ],
        ]
        for name, value in entries.items()
    ]
    note = (
        '<p class="note">How: ' + html.escape("; ".join(sorted(methods))) + ". The errors are the integration"
        " error of the simulated state, to be small beside the tracking error it is compared with.</p>"
        if methods
        else ""
    )
    return note + html_table(["controller", *heads], rows, cls="metrics", raw=True)


def _rows_table(controllers: dict, key: str) -> str:
    cols: list[str] = []
    for entry in controllers.values():
        for row in entry.get(key) or []:
            if isinstance(row, dict):
                cols.extend(c for c in row if c not in cols)
    rows = [
        [name, *[row.get(c) for c in cols]]
        for name, entry in controllers.items()
        for row in entry.get(key) or []
        if isinstance(row, dict)
    ]
    return html_table(["controller", *[_label(c) for c in cols]], rows, cls="metrics")


#: Titles of summary.json's per-controller entries in the report's details.
_TITLES = {
    "phases": "Per payload phase",
    "rmse_per_joint": "RMSE per joint",
    "rmse_last5_per_joint": "RMSE over the last 5 s, per joint",
    "rmse_last_per_joint": "RMSE over the last window, per joint",
    "recovery": "Recovery after payload events",
    "gains": "Gains",
    "lyapunov": "Lyapunov function V",
    "integration": "Integration accuracy",
    "model": "Model of each controller",
}


def detail_sections(summary: dict) -> tuple[list[tuple[str, str]], list[str]]:
    """Every per-controller entry of a ``summary.json`` as titled tables, for the report's details.

    Known entries get their own table (per phase, per joint with the unit in the header, effort,
    integration accuracy, gains, V); any other entry, nested or not, a generic one (entries
    added to summary.json later show up without a change here); an entry with nothing to show
    (no payload event: no recovery) is left out with the reason.

    Returns:
        ``(sections, omitted)``: ``(title, html)`` pairs and one sentence per entry left out.
    """
    controllers: dict = summary.get("controllers", {})
    if not controllers:
        return [], []
    skip = {"csv", "file", "diverged", "status"}  # file names: the folder shows them; status: the headline
    keys: list[str] = []
    for entry in controllers.values():
        keys.extend(k for k in entry if k not in keys and k not in skip)
    scalars = [k for k in keys if all(not isinstance(e.get(k), (dict, list)) for e in controllers.values())]
    sections: list[tuple[str, str]] = []
    omitted: list[str] = []
    if scalars:
        sections.append(
            (
                "Per controller",
                html_table(
                    ["controller", *[_label(k) for k in scalars]],
                    [[name, *[entry.get(k) for k in scalars]] for name, entry in controllers.items()],
                    cls="metrics",
                ),
            )
        )
    for key in keys:
        if key in scalars:
            continue
        values = [e.get(key) for e in controllers.values()]
        title = _TITLES.get(key, key.replace("_", " "))
        if all(v in (None, [], {}) for v in values):
            omitted.append(
                f"{title}: "
                + (
                    "no payload event after the start, so nothing to recover from"
                    if key == "recovery"
                    else "empty for every controller"
                )
            )
            continue
        if key == "effort":
            total = html_table(
                ["controller", "torque RMS, all joints [N m]"],
                [[n, (e.get(key) or {}).get("torque_rms")] for n, e in controllers.items()],
                cls="metrics",
            )
            per_joint = {
                n: {"per_joint": (e.get(key) or {}).get("torque_rms_per_joint") or {}} for n, e in controllers.items()
            }
            sections.append(("Torque RMS", total + _joint_table(per_joint, "per_joint", "N m")))
        elif key == "integration":
            sections.append((title, _integration_table(controllers)))
        elif key == "lyapunov":
            rows = [
                [n, "yes" if (e.get(key) or {}).get("computed") else "no", (e.get(key) or {}).get("reason") or ""]
                for n, e in controllers.items()
            ]
            sections.append((title, html_table(["controller", "V computed", "why not"], rows, cls="metrics")))
        elif all(isinstance(v, list) and all(isinstance(r, dict) for r in v) for v in values if v is not None):
            sections.append((title, _rows_table(controllers, key)))
        elif all(isinstance(v, dict) or v is None for v in values):
            unit = UNITS.get(key.replace("_per_joint", "")) if key.endswith("_per_joint") else None
            if unit is not None:
                sections.append((title + f" [{unit}]", _joint_table(controllers, key, None)))
            else:
                cols: list[str] = []
                for v in values:
                    cols.extend(c for c in _flatten(v or {}) if c not in cols)
                rows = [
                    [name, *[_flatten(entry.get(key) or {}).get(c) for c in cols]]
                    for name, entry in controllers.items()
                ]
                sections.append(
                    (title, html_table(["controller", *[_label(c, key) for c in cols]], rows, cls="metrics"))
                )
        else:  # mixed shapes (a name for one controller, a mapping for another): one cell each
            rows = [[name, entry.get(key)] for name, entry in controllers.items()]
            sections.append((title, html_table(["controller", key], rows, cls="metrics")))
    return sections, omitted


def metrics_tables(summary: dict) -> str:
    """HTML of :func:`detail_sections` (headed tables, then what was left out and why)."""
    controllers: dict = summary.get("controllers", {})
    if not controllers:
        return "<p>No controller results.</p>"
    sections, omitted = detail_sections(summary)
    parts = [f"<h3>{html.escape(title)}</h3>{table}" for title, table in sections]
    if omitted:
        parts.append('<p class="note">Not shown: ' + "; ".join(html.escape(o) for o in omitted) + ".</p>")
    diverged = [
        [name, entry["diverged"].get("message", "")]
        for name, entry in controllers.items()
        if isinstance(entry.get("diverged"), dict)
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
        [
            "robot",
            f"{html.escape(str(robot.get('name')))}, {robot.get('dof')} DOF, joints "
            f"{html.escape(', '.join(robot.get('joints', [])))}"
            + (f"; locked: {html.escape(', '.join(robot['locked_joints']))}" if robot.get("locked_joints") else ""),
        ],
        [
            "controller under test",
            html.escape(controller.name)
            + (f"; parameterization {html.escape(param.kind)} ({param.size} estimates)" if param is not None else "")
            + (f"; law {html.escape(type(law).__name__)}" if law is not None else ""),
        ],
        ["baselines", html.escape(", ".join(c.name for c in prep.controllers[1:]) or "none")],
        [
            "simulation",
            f"dt = {sc.simulation.dt:g} s, duration = {sc.simulation.duration:g} s, "
            f"integrator {html.escape(str(sc.simulation.integrator))}"
            + (f", sampled at {sc.simulation.control_rate:g} Hz" if sc.simulation.mode == "sampled" else ""),
        ],
        [
            "payloads",
            "<br>".join(
                f"{html.escape(p['name'])}: {p['mass']:g} kg at {html.escape(p['frame'])}, attached {p['t_on']:g} s"
                + (f", detached {p['t_off']:g} s" if p.get("t_off") is not None else "")
                for p in summary.get("payloads", [])
            )
            or "none",
        ],
        ["seed", str(summary.get("seed"))],
        ["complete", "yes" if summary.get("complete") else '<b class="bad">no (a controller diverged)</b>'],
        ["scenario sha256", f"<code>{html.escape(str(summary.get('scenario_sha256', '')))}</code>"],
        ["versions", html.escape(", ".join(f"{k} {v}" for k, v in summary.get("versions", {}).items()))],
    ]
    return html_table(["", ""], rows, cls="summary", raw=True)


def estimates_table(summary: dict, heading: bool = True) -> str:
    """The controller under test's estimates (initial, final, true) as a table; ``""`` without estimates."""
    params = summary.get("parameters") or {}
    if not params:
        return ""
    rows = [[name, v.get("initial"), v.get("final"), v.get("true")] for name, v in params.items()]
    return ("<h3>Estimates (controller under test)</h3>" if heading else "") + html_table(
        ["parameter", "initial", "final", "true (last phase)"], rows, cls="metrics"
    )


def is_number(value: Any) -> bool:
    """Whether ``value`` is a finite int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def estimate_notes(summary: dict, adapted: int | None, identifiable: int | None, excited: int | None) -> list[str]:
    """Notes on the controller under test's estimates, each saying what it means and what to do (HTML).

    Args:
        summary: The run's ``summary.json`` content (its ``diagnostics.physical`` entry).
        adapted: Number of adapted parameters, or ``None`` (not adaptive).
        identifiable: How many combinations of them any motion determines (rank of :math:`YP`
            over every state), or ``None``.
        excited: How many this run determines (rank over the run), or ``None``.
    """
    notes: list[str] = []
    physical = (summary.get("diagnostics") or {}).get("physical") or {}
    for body, entry in physical.items():
        if not isinstance(entry, dict) or not is_number(entry.get("min_eig_final")):
            continue
        low = float(entry["min_eig_final"])
        name = html.escape(str(body))
        if low <= 0:
            notes.append(
                f"<b>The final estimates of {name} are not a realizable rigid body</b>: no distribution of mass has"
                f" this mass, centre of mass and inertia together (the smallest eigenvalue of its pseudo-inertia is"
                f" {low:.3g} kg m&sup2;; a real body's is positive). <i>What it means</i>: the tracking numbers above"
                " stand &mdash; the adaptive law needs the estimates only to produce the torques this motion needs"
                " &mdash; but these numbers are not the body's mass properties: do not report them as such or reuse"
                " them as a model (computed torque, a simulator, another trajectory), where they can give a wrong or"
                " indefinite mass matrix. <i>What to do</i>: adapt with <code>controller.adaptation.law:"
                " physically_consistent</code>, which keeps every adapted body physical (see"
                " <code>scenarios/panda_physically_consistent.yaml</code>), or drive a trajectory that excites the"
                " body more (<code>trajectory.optimize</code>), so that the estimates approach the truth."
            )
        elif entry.get("always_physical") is False:
            low_run = entry.get("min_eig_min")
            notes.append(
                f"The estimates of {name} left the physically realizable set during the run (smallest"
                f" pseudo-inertia eigenvalue {format_value(low_run)} kg m&sup2;) and are physical again at the end:"
                " read the estimates of the earlier part of the run as numbers that fit the torques, not as a body;"
                " <code>controller.adaptation.law: physically_consistent</code> keeps them physical throughout."
            )
    if adapted is not None and identifiable is not None and identifiable < adapted:
        notes.append(
            f"<b>Only {identifiable} combinations of the {adapted} adapted parameters act on the joint torques</b>"
            " (the others regroup with them): no motion can tell the individual values apart. <i>What it means</i>:"
            f" {adapted - identifiable} directions of the estimates stay wherever the adaptation leaves them; their"
            " error does not affect any torque. <i>What to do</i>: adapt base parameters"
            " (<code>controller.parameterization.kind: base</code>, see"
            " <code>scenarios/panda_base_parameters.yaml</code>) and read them as the combinations they are."
        )
    elif adapted is not None and excited is not None and excited < adapted:
        notes.append(
            f"<b>This run excites {excited} of the {adapted} adapted directions</b>: "
            f"{adapted - excited} combinations of"
            " the estimates are not determined by its data, and need not approach the truth. <i>What it means</i>:"
            " the tracking on this motion is unaffected, but those estimates are not measurements; another motion"
            " may show their error in the torques. <i>What to do</i>: use an exciting trajectory"
            " (<code>trajectory.optimize</code>, see <code>scenarios/lesson_excitation.yaml</code>), a longer run, or"
            " adapt only what the motion determines (<code>controller.parameterization.kind: base</code>)."
        )
    return notes
