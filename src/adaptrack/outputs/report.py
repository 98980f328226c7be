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
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from adaptrack.io.atomic import atomic_write_text
from adaptrack.outputs.figure_spec import FigureSpec, controller_colors
from adaptrack.outputs.plots import outcome_specs
from adaptrack.outputs.render import log_axis
from adaptrack.outputs.report_tables import estimates_table, metrics_tables, scenario_table

__all__ = ["LOADER", "REPORT_POINTS", "SceneJob", "report_figures", "blob", "figure_json", "metrics_tables", "packed",
           "packed_asset", "page", "run_report_html", "write_run_report"]

#: Points per plotted series in a report (the PNGs use :data:`adaptrack.outputs.figure_spec.MAX_POINTS`).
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
# figures -> Plotly JSON
# ----------------------------------------------------------------------------------------------


def figure_json(spec: FigureSpec) -> dict:
    """A :class:`~adaptrack.outputs.plots.FigureSpec` as a Plotly figure (``{"data", "layout"}``).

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
        "title": {"text": html.escape(spec.title) + ('<br><span style="font-size:11px;color:#555">'
                                                      f"{html.escape(spec.caption)}"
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


def page(title: str, header: str, body: str, scripts: str) -> str:
    """A whole HTML page: ``title`` (escaped here), then ``header``, ``body`` and ``scripts`` as given (HTML)."""
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
            f"<style>{_STYLE}</style>\n</head>\n<body>\n<header>{header}</header>\n{body}\n{scripts}\n</body>\n</html>\n")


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

        window, _, meta = build_offline_scene(self.robot, self.times, self.q, self.q_d, self.schedule, fps=self.fps,
                                              autoplay=False)
        # meshes and key frames are floats: a harder gzip level gains little and costs seconds
        blob_text = packed(json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands()]), level=1)
        return json.dumps({"blob": blob_text, "meta": meta}).encode("utf-8")


def report_figures(outcome, points: int = REPORT_POINTS) -> list[dict]:
    """The page's charts (Plotly JSON of every figure that applies), for :func:`run_report_html`'s ``figures``."""
    return [figure_json(s) for s in outcome_specs(outcome, max_points=points)]


def run_report_html(outcome, summary: dict, *, points: int = REPORT_POINTS,
                    animation: bool = True, fps: float = 10.0, scene: bytes | None = None,
                    figures: list[dict] | None = None) -> str:
    """The report page of one run, as a string (see :func:`write_run_report`).

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        summary: Its ``summary.json`` content (:func:`adaptrack.outputs.run_outputs.summary`).
        points: Points per plotted series at most.
        animation: Include the meshcat animation (controller under test, ghost: desired).
        fps: Key frames per second of the recorded animation (the viewer interpolates).
        scene: The animation already built (:meth:`SceneJob.render` of this outcome, e.g. by a
            figure worker); default: built here.
        figures: The charts already computed (:func:`report_figures` with ``points``);
            default: computed here.
    """
    prep = outcome.prepared
    main = outcome.main
    duration = float(main.time[-1]) if main.time.size else 0.0
    data: dict[str, Any] = {"name": prep.file.name, "duration": duration,
                            "figures": report_figures(outcome, points) if figures is None else figures,
                            "controllers": list(outcome.results)}
    scene_note, scene_blob = "", ""
    if animation and main.time.size >= 2:
        built = json.loads(scene if scene is not None else SceneJob(prep, main, fps).render())
        scene_blob = built["blob"]
        data["scene"] = {"meta": built["meta"], "fps": fps}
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
            f"<h2>Scenario</h2>{scenario_table(outcome, summary)}"
            f"<h2>Metrics</h2>{metrics_tables(summary)}{estimates_table(summary)}"
            f'<h2>Plots</h2><p class="note">Zoom: drag on a chart (double-click resets); hover for values; the'
            ' checkboxes above show or hide a controller on every chart; a legend click hides one trace.</p>'
            f'<div id="layout"><div id="plots"></div>{viewer}</div></main>')
    scripts = (
        blob("plotly-js", packed_asset("plotly"))
        + (blob("meshcat-js", packed_asset("meshcat")) + blob("scene-data", scene_blob) if "scene" in data else "")
        + blob("report-data", packed(json.dumps(data, separators=(",", ":"))))
        + f"<script>{LOADER}{_RUN_JS}</script>"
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
