r"""Self-contained, offline HTML reports: one page per run, one per sweep.

A run's ``report.html`` holds the scenario summary, the metrics tables of ``summary.json`` (per
controller, per payload phase, and whatever else summary.json reports per controller), the
figures of :mod:`adaptrack.outputs.plots` as interactive Plotly charts (zoom, hover, a toggle per
controller) and the meshcat animation of the run, whose time cursor is shared with every chart
(drag the slider, press play, or click a chart). A sweep's page is
:mod:`adaptrack.sweeps.report`; the tables of both are :mod:`adaptrack.outputs.report_tables`.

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
from pathlib import Path
from typing import Any

import numpy as np

from adaptrack.io.atomic import atomic_write_text
from adaptrack.outputs.figure_spec import FigureSpec, controller_colors
from adaptrack.outputs.figures.identification import adapted_ranks
from adaptrack.outputs.plots import outcome_specs
from adaptrack.outputs.render import log_axis
from adaptrack.outputs.report_arms import arm_poses, rotation_quaternions, series_b64
from adaptrack.outputs.report_script import RUN_JS
from adaptrack.outputs.report_tables import (
    detail_sections,
    estimate_notes,
    estimates_table,
    headline_table,
    metrics_tables,
    scenario_table,
)

__all__ = [
    "LOADER",
    "REPORT_POINTS",
    "SceneJob",
    "arm_poses",
    "blob",
    "chart_data",
    "metrics_tables",
    "packed",
    "packed_asset",
    "page",
    "report_figures",
    "rotation_quaternions",
    "run_report_html",
    "series_b64",
    "write_run_report",
]

#: Points per plotted series in a report (the PNGs use :data:`adaptrack.outputs.figure_spec.MAX_POINTS`).
REPORT_POINTS = 1000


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


def packed(data: bytes | str, level: int = 6) -> str:
    """gzip (no timestamp, so equal input gives equal pages) and base64."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    return base64.b64encode(gzip.compress(raw, compresslevel=level, mtime=0)).decode("ascii")


@functools.cache
def packed_asset(which: str) -> str:
    """Plotly's or meshcat's JavaScript, packed once per process (a sweep writes many pages)."""
    return packed(_plotly_js() if which == "plotly" else _meshcat_js())


def _asset(package: str, *parts: str) -> str:
    import importlib

    module = importlib.import_module(package)
    assert module.__file__ is not None  # a regular package, not a namespace
    return Path(module.__file__).parent.joinpath(*parts).read_text(encoding="utf-8")


def _plotly_js() -> str:
    return _asset("plotly", "package_data", "plotly.min.js")


def _meshcat_js() -> str:
    return _asset("meshcat", "viewer", "dist", "main.min.js")


# ----------------------------------------------------------------------------------------------
# figures -> chart data (the browser builds the Plotly figures)
# ----------------------------------------------------------------------------------------------


def chart_data(spec: FigureSpec) -> dict:
    """A :class:`~adaptrack.outputs.figure_spec.FigureSpec` as the page's chart data (JSON-able).

    The data, labels (HTML-escaped), y ranges and notes of the figure; the page's script
    (``buildFigure``) lays them out as a Plotly figure: stacked panels, each with its own time
    axis and tick labels (all zoomed together), its legend beside it, payload events as dotted
    lines labelled on top and ``layout.shapes[0]`` the time cursor. Every trace carries its
    controller (``group``, ``""`` for others) for the controller toggles.
    """
    panels = []
    for panel in spec.panels:
        y_log = log_axis(panel)
        panels.append(
            {
                "ylabel": html.escape(panel.ylabel),
                "note": html.escape(panel.note),
                "log": [math.log10(y_log[0]), math.log10(y_log[1])] if y_log else None,
                "range": [float(panel.y_range[0]), float(panel.y_range[1])] if panel.y_range and not y_log else None,
                "traces": [
                    {
                        "label": html.escape(tr.label),
                        "color": tr.color,
                        "dash": bool(tr.dash),
                        "width": tr.width,
                        "group": tr.group,
                        "role": tr.role,
                        "legend": bool(tr.label and tr.legend),
                        "x": series_b64(tr.x),
                        "y": series_b64(tr.y),
                    }
                    for tr in panel.traces
                ],
            }
        )
    t_max = max((float(np.nanmax(tr.x)) for p in spec.panels for tr in p.traces if tr.x.size), default=1.0)
    return {
        "key": spec.key,
        "title": html.escape(spec.title),
        "caption": html.escape(spec.caption),
        "xlabel": html.escape(spec.xlabel),
        "t_max": t_max,
        "events": [[ev.time, html.escape(ev.label)] for ev in spec.events],
        "panels": panels,
    }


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
#arms { font-size: 13px; margin: 4px 0; } #arms label { margin-right: 10px; }
.estimate-note { font-size: 13px; max-width: 70em; background: #fff8e6; border-left: 3px solid #e0a000;
  padding: 6px 10px; }
details { margin: 4px 0; } details > summary { cursor: pointer; font-weight: 600; font-size: 14px; padding: 3px 0; }
#viewer { width: 460px; height: 420px; border: 1px solid #ccc; position: relative; overflow: hidden; }
.plot { margin-bottom: 14px; border: 1px solid #eee; }
.note { color: #555; font-size: 12px; }
#runs td:last-child { text-align: left; min-width: 28em; }
.sortable th { cursor: pointer; user-select: none; } .sortable th:after { content: " \\2195"; color: #aaa; }
"""

LOADER = """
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


def page(title: str, header: str, body: str, scripts: str) -> str:
    """A whole HTML page: ``title`` (escaped here), then ``header``, ``body`` and ``scripts`` as given (HTML)."""
    return (
        f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
        f"<style>{_STYLE}</style>\n</head>\n<body>\n<header>{header}</header>\n{body}\n{scripts}\n</body>\n</html>\n"
    )


def blob(element_id: str, payload: str) -> str:
    """``payload`` (text, e.g. base64) in an inert ``<script type="application/octet-stream">`` of id ``element_id``."""
    return f'<script type="application/octet-stream" id="{element_id}">{payload}</script>'


class SceneJob:
    """The report's 3-D animation as a job for a figure worker (:mod:`adaptrack.outputs.workers`).

    The controller under test, the desired motion as a ghost, the payloads while attached:
    picklable, and the dearest part of a report (the robot's meshes, meshcat's import, the
    recorded key frames), so that it is built while the run draws and writes everything else.

    :meth:`render` returns the page's scene as JSON bytes: ``{"blob": packed commands,
    "meta": ...}``, what :func:`run_report_html` takes as ``scene``.
    """

    #: Its key among a worker's results (never a file name: only PNGs are written from them).
    filename = "report.scene"
    #: Handed to a worker before any figure (it takes longer than the dearest one).
    cost = 1 << 30

    def __init__(self, prep, main, fps: float = 10.0):
        """The scene of one run.

        ``prep``: the :class:`~adaptrack.scenario.runner.PreparedRun`; ``main``: its controller under test's result.
        """
        self.robot = prep.robot
        self.schedule = [(item.payload, item.t_on, item.t_off) for item in prep.payloads]
        # The end-effector paths need no more than 100 samples per second; the animation is
        # resampled at fps anyway (linear interpolation of q between samples).
        stride = max(1, int(round(0.01 / max(float(np.median(np.diff(main.time))), 1e-9))))
        index = np.unique(np.append(np.arange(0, main.time.size, stride), main.time.size - 1))
        self.times, self.q, self.q_d = main.time[index], main.q[index], np.asarray(main.q_d[index])
        self.fps = float(fps)

    def render(self) -> bytes:
        from adaptrack.viz.offline import build_offline_scene

        window, scene, meta = build_offline_scene(
            self.robot, self.times, self.q, self.q_d, self.schedule, fps=self.fps, autoplay=False
        )
        meta["arm"] = scene.arm_layout()
        # meshes and key frames are floats: a harder gzip level gains little and costs seconds
        blob_text = packed(json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands()]), level=1)
        return json.dumps({"blob": blob_text, "meta": meta}).encode("utf-8")


def report_figures(outcome, points: int = REPORT_POINTS) -> list[dict]:
    """The page's charts (:func:`chart_data` of every figure that applies), for :func:`run_report_html`'s ``figures``.

    The figures are the PNGs' own (:func:`adaptrack.outputs.plots.outcome_specs`, computed once per
    run), decimated further to ``points`` per series: nothing is computed or drawn twice.
    """
    return [chart_data(spec.decimated(points)) for spec in outcome_specs(outcome, reuse=True)]


def _adapted_ranks(outcome) -> tuple[int | None, int | None, int | None]:
    """Adapted parameters of the controller under test, and how many combinations are identifiable / excited."""
    main = outcome.main
    if main.theta_hat is None or not main.theta_hat.size:
        return None, None, None
    parameterization = getattr(outcome.prepared.controllers[0], "parameterization", None)
    information = getattr(main.diagnostics, "information_matrix", None)
    identifiable, excited = adapted_ranks(parameterization, outcome.prepared.robot, information)
    return int(main.theta_hat.shape[1]), identifiable, excited


def run_report_html(
    outcome,
    summary: dict,
    *,
    points: int = REPORT_POINTS,
    animation: bool = True,
    fps: float = 10.0,
    scene: bytes | None = None,
    figures: list[dict] | None = None,
) -> str:
    """The report page of one run, as a string (see :func:`write_run_report`).

    Read top-down: the headline (per controller: RMSE, last-N-s RMSE, max |e|, torque RMS,
    status), notes on the estimates (what they mean, what to do), the charts beside the 3-D
    view (each controller's arm, chosen by a selector), then every other table folded.

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        summary: Its ``summary.json`` content (:func:`adaptrack.outputs.run_outputs.summary`).
        points: Points per plotted series at most.
        animation: Include the meshcat animation (every controller's arm, ghost: desired).
        fps: Key frames per second of the recorded animation (the viewer interpolates).
        scene: The animation already built (:meth:`SceneJob.render` of this outcome, e.g. by a
            figure worker); default: built here.
        figures: The charts already computed (:func:`report_figures` with ``points``);
            default: computed here.
    """
    prep = outcome.prepared
    main = outcome.main
    # the longest run's end: the slider reaches every controller's samples (the one under test may have diverged)
    duration = max((float(r.time[-1]) for r in outcome.results.values() if r.time.size), default=0.0)
    data: dict[str, Any] = {
        "name": prep.file.name,
        "duration": duration,
        "main": main.controller,
        "figures": report_figures(outcome, points) if figures is None else figures,
        "controllers": list(outcome.results),
    }
    scene_note, scene_blob, arms = "", "", ""
    if animation and main.time.size >= 2:
        built = json.loads(scene if scene is not None else SceneJob(prep, main, fps).render())
        scene_blob = built["blob"]
        data["scene"] = {"meta": built["meta"], "fps": fps}
        if "arm" in built["meta"]:
            data["arms"] = arm_poses(outcome, built["meta"]["arm"], fps)
            arms = "arm: " + " ".join(
                f'<label><input type="radio" name="arm" value="{html.escape(name)}"'
                f"{' checked' if name == main.controller else ''}> {html.escape(name)}</label>"
                for name in outcome.results
                if name in data["arms"]["poses"]
            )
        scene_note = (
            "translucent ghost: the desired motion; payloads shown while attached; the blue path: the"
            f" end effector of {html.escape(main.controller)}"
        )
    colors = controller_colors(outcome.results)
    toggles = " ".join(
        f'<label style="color:{colors[name]}"><input type="checkbox" class="controller" value="{html.escape(name)}" '
        f"checked> {html.escape(name)}</label>"
        for name in outcome.results
    )
    controls = (
        f'<div id="controls"><button id="play">play</button>'
        f'<input type="range" id="time" min="0" max="{duration:g}" value="0" step="any">'
        f'<span id="time-label">0.00 s</span><span>controllers: {toggles}</span>'
        f'<span id="status" class="bad"></span></div>'
    )
    sc = prep.file.scenario
    status = "complete" if outcome.complete else '<b class="bad">incomplete: a controller diverged</b>'
    robot = summary.get("robot", {})
    header = (
        f"<h1>adaptrack report: {html.escape(prep.file.name)}</h1>"
        f'<div class="note">{html.escape(sc.description or "")} &mdash; {status}<br>'
        f"{html.escape(str(robot.get('name', prep.robot.name)))}, {robot.get('dof', prep.robot.nv)} DOF;"
        f" {html.escape(main.controller)} under test against"
        f" {html.escape(', '.join(c.name for c in prep.controllers[1:]) or 'no baseline')};"
        f" {sc.simulation.duration:g} s at dt = {sc.simulation.dt:g} s</div>"
    )
    viewer = (
        f'<div id="viewer-box"><div id="viewer"></div><div id="arms">{arms}</div>'
        f'<div class="note"><span id="arm-note" class="bad"></span>{scene_note}<br>'
        "drag the slider, press play or click a chart to move the time cursor</div></div>"
        if "scene" in data
        else ""
    )
    adapted, identifiable, excited = _adapted_ranks(outcome)
    notes = estimate_notes(summary, adapted, identifiable, excited)
    sections, omitted = detail_sections(summary)
    estimates = estimates_table(summary, heading=False)
    sections = [("Scenario", scenario_table(outcome, summary)), *sections] + (
        [("Estimates (controller under test)", estimates)] if estimates else []
    )
    details = "".join(f"<details><summary>{html.escape(title)}</summary>{table}</details>" for title, table in sections)
    if omitted:
        details += '<p class="note">Not shown: ' + "; ".join(html.escape(o) for o in omitted) + ".</p>"
    body = (
        controls + "<main>"
        f"<h2>Results</h2>{headline_table(summary)}"
        '<p class="note">RMSE: root mean square of the joint position error e = q &minus; q_d over every joint'
        " and sample; torque RMS likewise over the applied torques.</p>"
        + ("".join(f'<p class="estimate-note">{n}</p>' for n in notes))
        + '<h2>Plots</h2><p class="note">Zoom: drag on a chart (double-click resets); hover for values; the'
        " checkboxes above show or hide a controller on every chart; a legend click hides one trace.</p>"
        f'<div id="layout"><div id="plots"></div>{viewer}</div>'
        f'<h2>Details</h2><div id="details">{details}</div></main>'
    )
    scripts = (
        blob("plotly-js", packed_asset("plotly"))
        + (blob("meshcat-js", packed_asset("meshcat")) + blob("scene-data", scene_blob) if "scene" in data else "")
        + blob("report-data", packed(json.dumps(data, separators=(",", ":"))))
        + f"<script>{LOADER}{RUN_JS}</script>"
    )
    return page(f"adaptrack report - {prep.file.name}", header, body, scripts)


def write_run_report(outcome, path: str | Path, summary: dict, **options) -> Path:
    """Write a run's self-contained, offline ``report.html`` atomically.

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        path: Output file.
        summary: Its ``summary.json`` content (:func:`adaptrack.outputs.run_outputs.summary`).
        **options: As :func:`run_report_html`.

    Returns:
        The path written.
    """
    path = Path(path)
    atomic_write_text(path, run_report_html(outcome, summary, **options))
    return path
