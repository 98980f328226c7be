r"""Self-contained, offline HTML reports: one page per run, one per sweep.

A run's ``report.html`` holds the scenario summary, the metrics tables of ``summary.json`` (per
controller, per payload phase, and whatever else summary.json reports per controller), the
figures of :mod:`adaptrack.plots` as interactive Plotly charts (zoom, hover, a toggle per
controller) and the meshcat animation of the run, whose time cursor is shared with every chart
(drag the slider, press play, or click a chart). A sweep's ``report.html`` holds each metric
against each varied field, the whole table (sortable by any column) and the runs that failed or
diverged with their messages.

The pages make no network request: Plotly's and meshcat's JavaScript are inlined, gzip-compressed
and base64-encoded together with the data, and inflated by the browser's own
``DecompressionStream`` when the page opens (a Panda report: about 3 MB instead of 9 MB). The
plotted series are decimated (:data:`REPORT_POINTS` points each, min/max per bucket, so peaks
survive); the CSVs keep every sample.
"""

from __future__ import annotations

import base64
import functools
import gzip
import html
import json
import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from .plots import FigureSpec, controller_colors, log_axis, outcome_specs
from .results import atomic_write_text

__all__ = ["REPORT_POINTS", "figure_json", "run_report_html", "sweep_report_html", "write_run_report",
           "write_sweep_report"]

#: Points per plotted series in a report (the PNGs use :data:`adaptrack.plots.MAX_POINTS`).
REPORT_POINTS = 1000
_PANEL_PX = 190
_CURSOR = "#e6007e"


# ----------------------------------------------------------------------------------------------
# encoding
# ----------------------------------------------------------------------------------------------


def _numbers(values: np.ndarray) -> list:
    """Floats with 6 significant digits, NaN/inf as ``None`` (JSON ``null``: a gap)."""
    values = np.asarray(values, dtype=float)
    out: list = []
    for v in values.tolist():
        out.append(float(f"{v:.6g}") if math.isfinite(v) else None)
    return out


def _packed(data: bytes | str, level: int = 6) -> str:
    """gzip (no timestamp, so equal input gives equal pages) and base64."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    return base64.b64encode(gzip.compress(raw, compresslevel=level, mtime=0)).decode("ascii")


@functools.lru_cache(maxsize=None)
def _packed_asset(which: str) -> str:
    """Plotly's or meshcat's JavaScript, packed once per process (a sweep writes many pages)."""
    return _packed(_plotly_js() if which == "plotly" else _meshcat_js())


def _asset(package: str, *parts: str) -> str:
    import importlib

    module = importlib.import_module(package)
    return Path(module.__file__).parent.joinpath(*parts).read_text(encoding="utf-8")


def _plotly_js() -> str:
    return _asset("plotly", "package_data", "plotly.min.js")


def _meshcat_js() -> str:
    return _asset("meshcat", "viewer", "dist", "main.min.js")


# ----------------------------------------------------------------------------------------------
# figures -> Plotly JSON
# ----------------------------------------------------------------------------------------------


def figure_json(spec: FigureSpec) -> dict:
    """A :class:`~adaptrack.plots.FigureSpec` as a Plotly figure (``{"data", "layout"}``).

    Panels share one x axis (zooming one zooms all), each has its own legend beside it, payload
    events are dotted vertical lines labelled at the top, and ``layout.shapes[0]`` is the time
    cursor. Every trace carries ``meta`` = its controller (``""`` for others), which the page's
    controller toggles use.
    """
    n = len(spec.panels)
    gap = 0.045 if n > 1 else 0.0
    height_px = _PANEL_PX * n + 120
    span = (1.0 - gap * (n - 1)) / n
    data: list[dict] = []
    layout: dict[str, Any] = {
        "title": {"text": html.escape(spec.title) + (f'<br><span style="font-size:11px;color:#555">{html.escape(spec.caption)}'
                                                      "</span>" if spec.caption else ""),
                  "x": 0.01, "xanchor": "left", "y": 0.995, "yanchor": "top", "font": {"size": 14}},
        "height": height_px,
        "margin": {"l": 78, "r": 200, "t": (70 if spec.events else 50) + (18 if spec.caption else 0), "b": 45},
        "hovermode": "x",
        "showlegend": True,
        "plot_bgcolor": "white",
        "xaxis": {"anchor": f"y{n}" if n > 1 else "y", "title": {"text": spec.xlabel}, "showgrid": True,
                  "gridcolor": "#eee", "zeroline": False, "linecolor": "#444", "mirror": True},
        "shapes": [{"type": "line", "xref": "x", "yref": "paper", "x0": 0, "x1": 0, "y0": 0, "y1": 1,
                    "line": {"color": _CURSOR, "width": 1.5}, "name": "time cursor"}],
        "annotations": [],
    }
    for k, panel in enumerate(spec.panels, start=1):
        top = 1.0 - (k - 1) * (span + gap)
        axis = "y" if k == 1 else f"y{k}"
        legend = "legend" if k == 1 else f"legend{k}"
        y_range = log_axis(panel)
        layout["yaxis" if k == 1 else f"yaxis{k}"] = {
            "domain": [max(0.0, top - span), top],
            "title": {"text": html.escape(panel.ylabel).replace(" [", "<br>[") if len(panel.ylabel) > 24
                      else html.escape(panel.ylabel), "font": {"size": 11}},
            "type": "log" if y_range else "linear", "showgrid": True, "gridcolor": "#eee",
            "exponentformat": "power" if y_range else "B", "linecolor": "#444", "mirror": True,
            "zeroline": False,
        }
        if y_range:
            layout["yaxis" if k == 1 else f"yaxis{k}"]["range"] = [math.log10(y_range[0]), math.log10(y_range[1])]
        layout[legend] = {"x": 1.01, "xanchor": "left", "y": top, "yanchor": "top", "font": {"size": 10},
                          "bgcolor": "rgba(255,255,255,0.8)", "tracegroupgap": 0}
        for tr in panel.traces:
            data.append({
                "type": "scattergl" if tr.x.size > 5000 else "scatter", "mode": "lines",
                "x": _numbers(tr.x), "y": _numbers(tr.y), "xaxis": "x", "yaxis": axis,
                "name": html.escape(tr.label) if tr.label else "", "showlegend": bool(tr.label and tr.legend),
                "legend": legend,
                "line": {"color": tr.color, "width": tr.width * (1.0 if tr.role != "desired" else 1.2),
                         "dash": "dash" if tr.dash else "solid"},
                "opacity": 0.6 if tr.role == "desired" else 1.0,
                "meta": tr.group, "hovertemplate": "%{y:.5g}",
            })
        if panel.note:
            layout["annotations"].append({
                "text": "<br>".join(html.escape(line) for line in textwrap.wrap(panel.note, 44)), "xref": "paper",
                "yref": f"{axis} domain", "x": 1.01, "y": 0.0, "xanchor": "left", "yanchor": "bottom", "align": "left",
                "showarrow": False, "font": {"size": 10, "color": "#444"},
            })
    for ev in spec.events:
        layout["shapes"].append({"type": "line", "xref": "x", "yref": "paper", "x0": ev.time, "x1": ev.time,
                                 "y0": 0, "y1": 1, "line": {"color": "#555", "width": 1, "dash": "dot"}})
        layout["annotations"].append({"text": html.escape(ev.label), "xref": "x", "yref": "paper", "x": ev.time,
                                      "y": 1.0, "yanchor": "bottom", "xanchor": "left", "showarrow": False,
                                      "font": {"size": 10, "color": "#333"}})
    return {"key": spec.key, "data": data, "layout": layout}


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if value is None:
        return "&ndash;"
    if isinstance(value, bool):
        return "yes" if value else "<b>no</b>"
    if isinstance(value, float):
        return "&ndash;" if not math.isfinite(value) else f"{value:.6g}"
    if isinstance(value, (list, tuple)) and all(isinstance(v, (int, float)) for v in value):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    matrix = _matrix(value)
    if matrix is not None:
        if np.count_nonzero(matrix - np.diag(np.diag(matrix))) == 0:
            return "diag(" + ", ".join(f"{v:.4g}" for v in np.diag(matrix)) + ")"
        rows = "<br>".join(" ".join(f"{v:.4g}" for v in row) for row in matrix)
        return f"<details><summary>{matrix.shape[0]}&times;{matrix.shape[1]} matrix</summary><code>{rows}</code></details>"
    if isinstance(value, dict):
        return "<br>".join(f"{html.escape(str(k))}: {_fmt(v)}" for k, v in value.items())
    if isinstance(value, list):
        return html.escape(json.dumps(value))
    return html.escape(str(value))


def _matrix(value: Any) -> np.ndarray | None:
    """A list of equal-length lists of numbers as an array (gains), else ``None``."""
    if not (isinstance(value, list) and value and all(isinstance(r, list) and r for r in value)):
        return None
    if len({len(r) for r in value}) != 1 or not all(_is_number(v) for r in value for v in r):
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


def _table(columns: list[str], rows: list[list[Any]], *, cls: str = "", table_id: str = "",
           raw: bool = False) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{v if raw else _fmt(v)}</td>" for v in row) + "</tr>" for row in rows)
    ident = f' id="{table_id}"' if table_id else ""
    return (f'<div class="scroll"><table class="{cls}"{ident}><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table></div>")


_UNITS = {"rmse": "rad", "rmse_last5": "rad", "max_abs_error": "rad", "wall_time": "s", "t_start": "s", "t_end": "s",
          "rmse_last2": "rad", "torque_rms": "N m", "torque_rms_per_joint": "N m", "recovery_time": "s", "t_event": "s",
          "level_before": "rad", "threshold": "rad", "Lambda": "1/s", "K_D": "N m s/rad", "K_p": "N m/rad",
          "K_v": "N m s/rad", "effort_rms": "N m", "rmse_per_joint": "rad", "rmse_last5_per_joint": "rad"}


def _column_label(column: str) -> str:
    """``slotine_li.rmse`` -> ``slotine_li.rmse [rad]``; ``wall_time`` -> ``wall_time [s]``."""
    unit = _UNITS.get(column.rsplit(".", 1)[-1])
    return f"{column} [{unit}]" if unit else column


def _label(key: str, table: str = "") -> str:
    """A column name with its unit: ``torque_rms_per_joint.panda_joint1 [N m]``.

    The unit comes from the column's last name part, else an earlier one, else the table's
    name (``rmse_per_joint`` columns are joints, in rad).
    """
    parts = (f"{table}.{key}" if table else key).split(".")
    unit = _UNITS.get(parts[-1]) or next((_UNITS[p] for p in reversed(parts[:-1]) if p in _UNITS), None)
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
             _table(["controller", *[_label(k) for k in scalars]],
                    [[name, *[entry.get(k) for k in scalars]] for name, entry in controllers.items()], cls="metrics")]
    for key in lists:
        cols: list[str] = []
        for entry in controllers.values():
            for row in entry.get(key) or []:
                cols.extend(c for c in row if c not in cols)
        rows = [[name, *[row.get(c) for c in cols]] for name, entry in controllers.items() for row in entry.get(key) or []]
        title = "Per payload phase" if key == "phases" else key
        parts += [f"<h3>{html.escape(title)}</h3>", _table(["controller", *[_label(c) for c in cols]], rows, cls="metrics")]
    for key, cols in flat.items():
        rows = [[name, *[_flatten(entry.get(key) or {}).get(c) for c in cols]] for name, entry in controllers.items()]
        # nested entries (torque_rms_per_joint.panda_joint1) are headed by their last part
        prefixes = sorted({c.rsplit(".", 1)[0] for c in cols if "." in c})
        title = key + (f" (then {', '.join(prefixes)})" if prefixes else "")
        heads = [_label(c, key).rsplit(".", 1)[-1] if "." in c else _label(c, key) for c in cols]
        parts += [f"<h3>{html.escape(title)}</h3>", _table(["controller", *heads], rows, cls="metrics")]
    for key in other:
        rows = [[name, entry.get(key)] for name, entry in controllers.items()]
        parts += [f"<h3>{html.escape(key)}</h3>", _table(["controller", key], rows, cls="metrics")]
    diverged = [[name, entry["diverged"].get("message", "")] for name, entry in controllers.items() if entry.get("diverged")]
    if diverged:
        parts += ['<h3 class="bad">Diverged</h3>', _table(["controller", "message"], diverged, cls="metrics bad")]
    return "\n".join(parts)


def _scenario_table(outcome, summary: dict) -> str:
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
                  + (f"; locked: {html.escape(', '.join(robot['locked_joints']))}" if robot.get("locked_joints") else "")],
        ["controller under test", html.escape(controller.name)
         + (f"; parameterization {html.escape(param.kind)} ({param.size} estimates)" if param is not None else "")
         + (f"; law {html.escape(type(law).__name__)}" if law is not None else "")],
        ["baselines", html.escape(", ".join(c.name for c in prep.controllers[1:]) or "none")],
        ["simulation", f"dt = {sc.simulation.dt:g} s, duration = {sc.simulation.duration:g} s, "
                       f"integrator {html.escape(str(sc.simulation.integrator))}"
                       + (f", sampled at {sc.simulation.control_rate:g} Hz" if sc.simulation.mode == "sampled" else "")],
        ["payloads", "<br>".join(
            f"{html.escape(p['name'])}: {p['mass']:g} kg at {html.escape(p['frame'])}, attached {p['t_on']:g} s"
            + (f", detached {p['t_off']:g} s" if p.get("t_off") is not None else "") for p in summary.get("payloads", []))
         or "none"],
        ["seed", str(summary.get("seed"))],
        ["complete", "yes" if summary.get("complete") else '<b class="bad">no (a controller diverged)</b>'],
        ["scenario sha256", f"<code>{html.escape(str(summary.get('scenario_sha256', '')))}</code>"],
        ["versions", html.escape(", ".join(f"{k} {v}" for k, v in summary.get("versions", {}).items()))],
    ]
    return _table(["", ""], rows, cls="summary", raw=True)


def _estimates_table(summary: dict) -> str:
    params = summary.get("parameters") or {}
    if not params:
        return ""
    rows = [[name, v.get("initial"), v.get("final"), v.get("true")] for name, v in params.items()]
    return "<h3>Estimates (controller under test)</h3>" + _table(["parameter", "initial", "final", "true (last phase)"],
                                                                  rows, cls="metrics")


# ----------------------------------------------------------------------------------------------
# the page
# ----------------------------------------------------------------------------------------------

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0; color: #222; }
header { padding: 10px 18px; background: #f4f6f8; border-bottom: 1px solid #ddd; }
header h1 { font-size: 19px; margin: 0 0 4px 0; }
main { padding: 0 18px 40px 18px; }
h2 { font-size: 16px; margin: 22px 0 8px 0; border-bottom: 1px solid #e3e3e3; padding-bottom: 3px; }
h3 { font-size: 14px; margin: 14px 0 6px 0; }
table { border-collapse: collapse; font-size: 13px; margin-bottom: 8px; }
td, th { border: 1px solid #d7d7d7; padding: 3px 8px; text-align: right; vertical-align: top; }
th { background: #f0f2f4; } td:first-child, th:first-child { text-align: left; }
table.summary td { text-align: left; } table.summary thead { display: none; }
.bad { color: #b00020; }
.scroll { overflow-x: auto; max-width: 100%; }
#controls { position: sticky; top: 0; z-index: 10; background: rgba(255,255,255,0.96); border-bottom: 1px solid #ddd;
            padding: 6px 18px; display: flex; gap: 18px; align-items: center; flex-wrap: wrap; font-size: 13px; }
#controls input[type=range] { width: 340px; }
#layout { display: flex; gap: 14px; align-items: flex-start; }
#plots { flex: 1 1 auto; min-width: 0; }
#viewer-box { flex: 0 0 460px; position: sticky; top: 52px; }
#viewer { width: 460px; height: 420px; border: 1px solid #ccc; position: relative; overflow: hidden; }
.plot { margin-bottom: 14px; border: 1px solid #eee; }
.note { color: #555; font-size: 12px; }
#runs td:last-child { text-align: left; min-width: 28em; }
.sortable th { cursor: pointer; user-select: none; } .sortable th:after { content: " \\2195"; color: #aaa; }
"""

_LOADER = """
async function adaptrackInflate(b64) {
  const raw = atob(b64);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  return await new Response(stream).text();
}
async function adaptrackScript(b64) {
  const s = document.createElement("script");
  s.textContent = await adaptrackInflate(b64);
  document.head.appendChild(s);
}
"""

_RUN_JS = """
(async function () {
  const R = window.report = {ready: false, time: 0, plots: []};
  try {
    await adaptrackScript(document.getElementById("plotly-js").textContent);
    const data = JSON.parse(await adaptrackInflate(document.getElementById("report-data").textContent));
    R.data = data;
    const box = document.getElementById("plots");
    for (const fig of data.figures) {
      const div = document.createElement("div");
      div.className = "plot"; div.id = "plot-" + fig.key;
      box.appendChild(div);
      await Plotly.newPlot(div, fig.data, fig.layout, {responsive: true, displaylogo: false});
      div.on("plotly_click", (ev) => { if (ev.points && ev.points.length) setTime(ev.points[0].x); });
      R.plots.push(div);
    }
    if (data.scene) {
      await adaptrackScript(document.getElementById("meshcat-js").textContent);
      const commands = JSON.parse(await adaptrackInflate(document.getElementById("scene-data").textContent));
      const pane = document.getElementById("viewer");
      const viewer = R.viewer = new MeshCat.Viewer(pane);
      // meshcat sizes its canvas to the window's height unless told otherwise
      viewer.set_3d_pane_size = (w, h) => MeshCat.Viewer.prototype.set_3d_pane_size.call(
          viewer, w === undefined ? pane.offsetWidth : w, h === undefined ? pane.offsetHeight : h);
      viewer.set_3d_pane_size();
      for (const c of commands) {
        const raw = atob(c);
        const bytes = new Uint8Array(raw.length);
        for (let j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
        viewer.handle_command_bytearray(bytes);
      }
      viewer.animator.play(); viewer.animator.pause();
      window.viewer = viewer;
    }
    const slider = document.getElementById("time");
    slider.max = data.duration; slider.step = "any";
    slider.addEventListener("input", () => setTime(parseFloat(slider.value)));
    document.getElementById("play").addEventListener("click", togglePlay);
    for (const box of document.querySelectorAll("input.controller")) {
      box.addEventListener("change", () => showController(box.value, box.checked));
    }
    setTime(0);
    R.ready = true;
  } catch (err) {
    R.error = String(err);
    document.getElementById("status").textContent = "report failed to load: " + err;
    throw err;
  }

  function setTime(t) {
    const d = R.data.duration;
    t = Math.min(Math.max(Number(t) || 0, 0), d);
    R.time = t;
    document.getElementById("time").value = t;
    document.getElementById("time-label").textContent = t.toFixed(2) + " s";
    for (const gd of R.plots) Plotly.relayout(gd, {"shapes[0].x0": t, "shapes[0].x1": t});
    if (R.viewer) {
      R.viewer.animator.seek(t);
      R.viewer.scene.updateMatrixWorld(true);
      R.viewer.set_dirty();
    }
  }
  R.setTime = setTime;

  let playing = null;
  function togglePlay() {
    const button = document.getElementById("play");
    if (playing) { cancelAnimationFrame(playing.frame); playing = null; button.textContent = "play"; return; }
    if (R.time >= R.data.duration) setTime(0);
    playing = {wall: performance.now(), start: R.time};
    button.textContent = "pause";
    const step = (now) => {
      if (!playing) return;
      const t = playing.start + (now - playing.wall) / 1000;
      setTime(t);
      if (t >= R.data.duration) { playing = null; button.textContent = "play"; return; }
      playing.frame = requestAnimationFrame(step);
    };
    playing.frame = requestAnimationFrame(step);
  }

  function showController(name, visible) {
    for (const gd of R.plots) {
      const idx = [];
      gd.data.forEach((tr, i) => { if (tr.meta === name) idx.push(i); });
      if (idx.length) Plotly.restyle(gd, {visible: visible}, idx);
    }
  }
  R.showController = showController;
})();
"""


def _page(title: str, header: str, body: str, scripts: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
            f"<style>{_STYLE}</style>\n</head>\n<body>\n<header>{header}</header>\n{body}\n{scripts}\n</body>\n</html>\n")


def _blob(element_id: str, payload: str) -> str:
    return f'<script type="application/octet-stream" id="{element_id}">{payload}</script>'


def run_report_html(outcome, summary: dict, *, points: int = REPORT_POINTS,
                    animation: bool = True, fps: float = 10.0) -> str:
    """The report page of one run, as a string (see :func:`write_run_report`).

    Args:
        outcome: A :class:`~adaptrack.runner.RunOutcome`.
        summary: Its ``summary.json`` content (:func:`adaptrack.run_outputs.summary`).
        points: Points per plotted series at most.
        animation: Include the meshcat animation (controller under test, ghost: desired).
        fps: Key frames per second of the recorded animation (the viewer interpolates).
    """
    prep = outcome.prepared
    specs = outcome_specs(outcome, max_points=points)
    main = outcome.main
    duration = float(main.time[-1]) if main.time.size else 0.0
    data: dict[str, Any] = {"name": prep.file.name, "duration": duration,
                            "figures": [figure_json(s) for s in specs], "controllers": list(outcome.results)}
    scene_note, scene_blob = "", ""
    if animation and main.time.size >= 2:
        from .viz.offline import build_offline_scene

        schedule = [(item.payload, item.t_on, item.t_off) for item in prep.payloads]
        # The end-effector paths need no more than 100 samples per second; the animation is
        # resampled at fps anyway (linear interpolation of q between samples).
        stride = max(1, int(round(0.01 / max(float(np.median(np.diff(main.time))), 1e-9))))
        index = np.unique(np.append(np.arange(0, main.time.size, stride), main.time.size - 1))
        window, _, meta = build_offline_scene(prep.robot, main.time[index], main.q[index], main.q_d[index], schedule,
                                              fps=fps, autoplay=False)
        # meshes and key frames are floats: a harder gzip level gains little and costs seconds
        scene_blob = _packed(json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands()]), level=1)
        data["scene"] = {"meta": meta, "fps": fps}
        scene_note = (f"arm: {html.escape(main.controller)} (controller under test); translucent ghost: the desired"
                      " motion; payloads shown while attached")
    colors = controller_colors(outcome.results)
    toggles = " ".join(
        f'<label style="color:{colors[name]}"><input type="checkbox" class="controller" value="{html.escape(name)}" '
        f'checked> {html.escape(name)}</label>' for name in outcome.results)
    controls = (f'<div id="controls"><button id="play">play</button>'
                f'<input type="range" id="time" min="0" max="{duration:g}" value="0" step="any">'
                f'<span id="time-label">0.00 s</span><span>controllers: {toggles}</span>'
                f'<span id="status" class="bad"></span></div>')
    status = "complete" if outcome.complete else '<b class="bad">incomplete: a controller diverged</b>'
    header = (f"<h1>adaptrack report: {html.escape(prep.file.name)}</h1>"
              f'<div class="note">{html.escape(prep.file.scenario.description or "")} &mdash; {status}</div>')
    viewer = (f'<div id="viewer-box"><div id="viewer"></div><div class="note">{scene_note}<br>'
              "drag the slider, press play or click a chart to move the time cursor</div></div>"
              if "scene" in data else "")
    body = (controls + "<main>"
            f"<h2>Scenario</h2>{_scenario_table(outcome, summary)}"
            f"<h2>Metrics</h2>{metrics_tables(summary)}{_estimates_table(summary)}"
            f'<h2>Plots</h2><p class="note">Zoom: drag on a chart (double-click resets); hover for values; the'
            ' checkboxes above show or hide a controller on every chart; a legend click hides one trace.</p>'
            f'<div id="layout"><div id="plots"></div>{viewer}</div></main>')
    scripts = (_blob("plotly-js", _packed_asset("plotly"))
               + (_blob("meshcat-js", _packed_asset("meshcat")) + _blob("scene-data", scene_blob) if "scene" in data else "")
               + _blob("report-data", _packed(json.dumps(data, separators=(",", ":"))))
               + f"<script>{_LOADER}{_RUN_JS}</script>")
    return _page(f"adaptrack report - {prep.file.name}", header, body, scripts)


def write_run_report(outcome, path: str | Path, summary: dict, **options) -> Path:
    """Write a run's self-contained, offline ``report.html`` atomically.

    Args:
        outcome: A :class:`~adaptrack.runner.RunOutcome`.
        path: Output file.
        summary: Its ``summary.json`` content (:func:`adaptrack.run_outputs.summary`).
        **options: As :func:`run_report_html`.

    Returns:
        The path written.
    """
    path = Path(path)
    atomic_write_text(path, run_report_html(outcome, summary, **options))
    return path


# ----------------------------------------------------------------------------------------------
# sweeps
# ----------------------------------------------------------------------------------------------

_SWEEP_JS = """
(async function () {
  const R = window.report = {ready: false, plots: []};
  try {
    await adaptrackScript(document.getElementById("plotly-js").textContent);
    const data = JSON.parse(await adaptrackInflate(document.getElementById("report-data").textContent));
    R.data = data;
    const box = document.getElementById("plots");
    for (const fig of data.figures) {
      const div = document.createElement("div");
      div.className = "plot"; div.id = "plot-" + fig.key;
      box.appendChild(div);
      await Plotly.newPlot(div, fig.data, fig.layout, {responsive: true, displaylogo: false});
      R.plots.push(div);
    }
    for (const box of document.querySelectorAll("input.controller")) {
      box.addEventListener("change", () => {
        for (const gd of R.plots) {
          const idx = [];
          gd.data.forEach((tr, i) => { if (tr.meta === box.value) idx.push(i); });
          if (idx.length) Plotly.restyle(gd, {visible: box.checked}, idx);
        }
      });
    }
    const table = document.getElementById("runs");
    table.querySelectorAll("th").forEach((th, col) => th.addEventListener("click", () => sortBy(table, col)));
    R.sortBy = (col) => sortBy(table, col);
    R.ready = true;
  } catch (err) {
    R.error = String(err);
    document.getElementById("status").textContent = "report failed to load: " + err;
    throw err;
  }
  function sortBy(table, col) {
    const body = table.tBodies[0];
    const rows = Array.from(body.rows);
    const dir = table.dataset.col == col && table.dataset.dir == "1" ? -1 : 1;
    const key = (r) => { const t = r.cells[col].dataset.v ?? r.cells[col].textContent;
                         const x = parseFloat(t); return isNaN(x) ? t : x; };
    rows.sort((a, b) => { const x = key(a), y = key(b);
      if (typeof x === typeof y) return (x < y ? -1 : x > y ? 1 : 0) * dir;
      return (typeof x === "number" ? -1 : 1) * dir; });
    for (const r of rows) body.appendChild(r);
    table.dataset.col = col; table.dataset.dir = dir;
  }
})();
"""


def _sweep_figure(key: str, title: str, x_name: str, y_name: str, series: dict[str, list[tuple[float, float]]],
                  failed: list[tuple[float, str]], colors: dict[str, str], connect: bool) -> dict:
    data = []
    for controller, points in series.items():
        points = sorted(points)
        data.append({"type": "scatter", "mode": "lines+markers" if connect else "markers",
                     "x": [p[0] for p in points], "y": [p[1] for p in points], "name": html.escape(controller),
                     "meta": controller, "marker": {"color": colors[controller], "size": 7},
                     "line": {"color": colors[controller], "width": 1.5}})
    xs = [p[0] for points in series.values() for p in points]
    xaxis: dict[str, Any] = {"title": {"text": html.escape(x_name)}, "gridcolor": "#eee", "linecolor": "#444",
                             "mirror": True}
    note = ""
    if xs:
        lo, hi = min(xs), max(xs)
        if lo > 0 and hi / lo > 100:  # values over decades (gains, masses): a log axis
            xaxis["type"] = "log"
        # the axis spans the completed runs; a failed run far outside (a diverging gain) is named
        outside = [x for x, _ in failed if not lo <= x <= hi]
        if outside:
            note = "failed runs outside the axis at " + ", ".join(f"{x:g}" for x in sorted(set(outside)))
            failed = [(x, m) for x, m in failed if lo <= x <= hi]
        if hi > lo:
            if xaxis.get("type") == "log":
                pad = 0.05 * (math.log10(hi) - math.log10(lo))
                xaxis["range"] = [math.log10(lo) - pad, math.log10(hi) + pad]
            else:
                pad = 0.05 * (hi - lo)
                xaxis["range"] = [lo - pad, hi + pad]
    shapes = [{"type": "line", "xref": "x", "yref": "paper", "x0": x, "x1": x, "y0": 0, "y1": 1,
               "line": {"color": "rgba(200,0,0,0.35)", "width": 2}} for x, _ in failed]
    if failed:
        data.append({"type": "scatter", "mode": "markers", "x": [x for x, _ in failed], "y": [None] * len(failed),
                     "name": "failed / diverged runs (red lines)", "meta": "", "marker": {"color": "#c00"},
                     "visible": "legendonly"})
    layout = {"title": {"text": html.escape(title), "x": 0.01, "xanchor": "left", "font": {"size": 14}},
              "height": 360, "margin": {"l": 80, "r": 230, "t": 50, "b": 50}, "plot_bgcolor": "white",
              "xaxis": xaxis,
              "yaxis": {"title": {"text": html.escape(y_name)}, "gridcolor": "#eee", "linecolor": "#444", "mirror": True},
              "shapes": shapes, "legend": {"x": 1.01, "xanchor": "left", "y": 1, "yanchor": "top"}, "hovermode": "closest",
              "annotations": [{"text": html.escape(note), "xref": "paper", "yref": "paper", "x": 1.01, "y": 0.0,
                               "xanchor": "left", "yanchor": "bottom", "showarrow": False,
                               "font": {"size": 10, "color": "#b00020"}}] if note else []}
    return {"key": key, "data": data, "layout": layout}


def sweep_report_html(table: list[dict], varied: list[str], *, name: str = "sweep", meta: dict | None = None,
                      monte_carlo: bool = False) -> str:
    """The report page of a sweep, as a string (see :func:`write_sweep_report`).

    Args:
        table: One dict per run (``results.csv`` rows: ``run``, the varied fields, ``status``,
            ``<controller>.<metric>``, ``message``...).
        varied: The varied fields, in order.
        name: Sweep name.
        meta: ``sweep.json`` content (runs, workers, wall time), shown in the header.
        monte_carlo: Draws rather than a grid (points are not joined).
    """
    from .sweep_schema import METRICS
    from .sweep_table import table_columns

    columns = table_columns(table, varied)
    controllers = [c[: -len(".rmse")] for c in columns if c.endswith(".rmse")]
    colors = controller_colors(controllers)
    numeric = [k for k in varied if table and all(_is_number(r.get(k)) for r in table)]
    figures = []
    for x_name in numeric:
        failed = [(float(r[x_name]), str(r.get("message") or r.get("status"))) for r in table if r.get("status") != "ok"]
        for metric in METRICS:
            if metric == "completed":
                continue
            series = {c: [(float(r[x_name]), float(r[f"{c}.{metric}"])) for r in table
                          if r.get("status") == "ok" and r.get(f"{c}.completed") is not False
                          and _is_number(r.get(f"{c}.{metric}"))] for c in controllers}
            series = {c: pts for c, pts in series.items() if pts}
            unit = _UNITS.get(metric, "")
            figures.append(_sweep_figure(f"{metric}-vs-{x_name}", f"{metric} against {x_name}", x_name,
                                         f"{metric} [{unit}]" if unit else metric, series, failed, colors,
                                         not monte_carlo))
    bad = [r for r in table if r.get("status") != "ok" or any(r.get(f"{c}.completed") is False for c in controllers)]
    bad_rows = [[r.get("run"), *[r.get(k) for k in varied], r.get("status"),
                 ", ".join(c for c in controllers if r.get(f"{c}.completed") is False) or "&ndash;",
                 str(r.get("message") or "")] for r in bad]
    body_rows = []
    for r in table:
        cells = []
        for c in columns:
            v = r.get(c)
            sort_key = "" if v is None else (repr(float(v)) if _is_number(v) else html.escape(str(v)))
            cells.append(f'<td data-v="{sort_key}">{_fmt(v)}</td>')
        body_rows.append(f'<tr class="{"bad" if r in bad else ""}">' + "".join(cells) + "</tr>")
    head = "".join(f"<th>{html.escape(_column_label(c))}</th>" for c in columns)
    runs_table = (f'<div class="scroll"><table class="metrics sortable" id="runs"><thead><tr>{head}</tr></thead>'
                  f'<tbody>{"".join(body_rows)}</tbody></table></div>')
    meta = meta or {}
    status = ", ".join(f"{n} {s}" for s, n in (meta.get("status") or {}).items())
    header = (f"<h1>adaptrack sweep report: {html.escape(name)}</h1>"
              f'<div class="note">{len(table)} runs of {html.escape(str(meta.get("base", "")))}; {html.escape(status)}'
              + (f"; {meta['workers']} workers, {meta['wall_time']:.1f} s" if "workers" in meta and "wall_time" in meta
                 else "") + "</div>")
    toggles = " ".join(
        f'<label style="color:{colors[c]}"><input type="checkbox" class="controller" value="{html.escape(c)}" checked>'
        f" {html.escape(c)}</label>" for c in controllers)
    failed_html = (_table(["run", *varied, "status", "diverged controllers", "message"], bad_rows, cls="metrics bad", raw=False)
                   if bad else "<p>Every run completed.</p>")
    no_plot = "" if figures else f'<p class="note">No numeric varied field ({html.escape(", ".join(varied))}) to plot against.</p>'
    body = (f'<div id="controls"><span>controllers: {toggles}</span><span id="status" class="bad"></span></div><main>'
            f"<h2>Failed or diverged runs</h2>{failed_html}"
            f'<h2>Metrics against the varied fields</h2>{no_plot}<div id="plots"></div>'
            f'<h2>All runs</h2><p class="note">Click a column header to sort by it (again: reverse).</p>{runs_table}</main>')
    data = {"name": name, "figures": figures}
    scripts = (_blob("plotly-js", _packed_asset("plotly")) + _blob("report-data", _packed(json.dumps(data)))
               + f"<script>{_LOADER}{_SWEEP_JS}</script>")
    return _page(f"adaptrack sweep report - {name}", header, body, scripts)


def write_sweep_report(path: str | Path, table: list[dict], varied: list[str], **options) -> Path:
    """Write a sweep's self-contained, offline ``report.html`` atomically.

    Args:
        path: Output file.
        table: The sweep's rows (see :func:`sweep_report_html`).
        varied: The varied fields.
        **options: As :func:`sweep_report_html`.

    Returns:
        The path written.
    """
    path = Path(path)
    atomic_write_text(path, sweep_report_html(table, varied, **options))
    return path


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
