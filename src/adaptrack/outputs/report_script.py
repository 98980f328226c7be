"""The run report page's script: charts built from the data, the time cursor, the arm selector.

The page (:func:`adaptrack.outputs.report.run_report_html`) inflates Plotly, meshcat and its data, then
runs :data:`RUN_JS`: ``buildFigure`` lays out each chart from :func:`adaptrack.outputs.report.chart_data`
(stacked panels, each with its own matched time axis and tick labels), ``setTime`` moves the
cursor of every chart and the 3-D view, ``placeArm`` poses the chosen controller's arm from
:func:`adaptrack.outputs.report_arms.arm_poses`. ``window.report`` exposes the state to tests.
"""

from __future__ import annotations

__all__ = ["CURSOR", "PANEL_PX", "RUN_JS"]

#: Height of one chart panel [px].
PANEL_PX = 190
#: Colour of the time cursor.
CURSOR = "#e6007e"

RUN_JS = """
(async function () {
  const R = window.report = {ready: false, time: 0, plots: [], arm: null};
  try {
    await adaptrackScript(document.getElementById("plotly-js").textContent);
    const data = JSON.parse(await adaptrackInflate(document.getElementById("report-data").textContent));
    R.data = data;
    const box = document.getElementById("plots");
    for (const fig of data.figures) {
      const div = document.createElement("div");
      div.className = "plot"; div.id = "plot-" + fig.key;
      box.appendChild(div);
      const built = buildFigure(fig);
      await Plotly.newPlot(div, built.data, built.layout, {responsive: true, displaylogo: false});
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
      for (const c of commands) viewer.handle_command_bytearray(bytesOf(c));
      viewer.animator.play(); viewer.animator.pause();
      window.viewer = viewer;
      if (data.arms) {
        R.arms = {times: floats(data.arms.times), poses: {}};
        for (const [name, b64] of Object.entries(data.arms.poses)) R.arms.poses[name] = floats(b64);
        R.arms.objects = data.arms.nodes.map(p => viewer.scene_tree.find(p.split("/").filter(s => s)).object);
        R.arm = data.main;
        for (const input of document.querySelectorAll("input[name=arm]")) {
          input.addEventListener("change", () => { if (input.checked) showArm(input.value); });
        }
      }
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

  function bytesOf(b64) {
    const raw = atob(b64);
    const bytes = new Uint8Array(raw.length);
    for (let j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
    return bytes;
  }
  function floats(b64) { return new Float32Array(bytesOf(b64).buffer); }
  function series(b64) {  // NaN (a gap) as null, which Plotly draws as a break
    const f = floats(b64), out = new Array(f.length);
    for (let i = 0; i < f.length; i++) out[i] = Number.isFinite(f[i]) ? f[i] : null;
    return out;
  }

  // A figure of stacked panels: each panel its own x axis with tick labels, all matched to the
  // first (zooming one zooms all); its own legend beside it; the time cursor is shapes[0].
  function buildFigure(fig) {
    const n = fig.panels.length, panelPx = %(panel_px)d;
    const caption = fig.caption ? wrap(fig.caption, 150) : "", lines = caption ? caption.split("<br>").length : 0;
    const top = 44 + 15 * lines + (fig.events.length ? 22 : 0), bottom = 45;
    const height = panelPx * n + top + bottom;
    const gap = n > 1 ? 34 / (height - top - bottom) : 0;  // room for a panel's time tick labels
    const span = (1 - gap * (n - 1)) / n;
    const data = [];
    const layout = {
      title: {text: fig.title + (caption ? '<br><span style="font-size:11px;color:#555">' + caption + "</span>" : ""),
              x: 0.01, xanchor: "left", xref: "container", y: 1, yref: "container", yanchor: "top",
              pad: {t: 10}, font: {size: 14}},
      height: height, margin: {l: 78, r: 200, t: top, b: bottom}, hovermode: "x", showlegend: true,
      plot_bgcolor: "white", annotations: [],
      shapes: [{type: "line", xref: "x", yref: "paper", x0: 0, x1: 0, y0: 0, y1: 1,
                line: {color: "%(cursor)s", width: 1.5}, name: "time cursor"}],
    };
    fig.panels.forEach((panel, i) => {
      const k = i + 1, suffix = k === 1 ? "" : String(k), upper = 1 - i * (span + gap);
      layout["xaxis" + suffix] = {anchor: "y" + suffix, showticklabels: true, showgrid: true, gridcolor: "#eee",
                                  zeroline: false, linecolor: "#444", mirror: true, ticks: "outside", ticklen: 3,
                                  tickfont: {size: 10}};
      if (k === 1) layout.xaxis.range = [-0.01 * fig.t_max, 1.005 * fig.t_max];
      else layout["xaxis" + suffix].matches = "x";
      if (k === n) layout["xaxis" + suffix].title = {text: fig.xlabel, standoff: 4};
      const yaxis = layout["yaxis" + suffix] = {
        domain: [Math.max(0, upper - span), upper], showgrid: true, gridcolor: "#eee", linecolor: "#444",
        mirror: true, zeroline: false, type: panel.log ? "log" : "linear", exponentformat: panel.log ? "power" : "B",
        title: {text: panel.ylabel.length > 24 ? panel.ylabel.replace(" [", "<br>[") : panel.ylabel, font: {size: 11}}};
      if (panel.log) yaxis.range = panel.log;
      else if (panel.range) yaxis.range = panel.range;
      const legend = "legend" + suffix;
      layout[legend] = {x: 1.01, xanchor: "left", y: upper, yanchor: "top", font: {size: 10},
                        bgcolor: "rgba(255,255,255,0.8)", tracegroupgap: 0};
      for (const tr of panel.traces) {
        const x = series(tr.x), y = series(tr.y);
        data.push({type: x.length > 5000 ? "scattergl" : "scatter", mode: "lines", x: x, y: y,
                   xaxis: "x" + suffix, yaxis: "y" + suffix, name: tr.label, showlegend: tr.legend, legend: legend,
                   line: {color: tr.color, width: tr.width * (tr.role === "desired" ? 1.2 : 1),
                          dash: tr.dash ? "dash" : "solid"},
                   opacity: tr.role === "desired" ? 0.6 : 1, meta: tr.group, hovertemplate: "%%{y:.5g}"});
      }
      if (panel.note) layout.annotations.push({
        text: wrap(panel.note, 44), xref: "paper", yref: "y" + suffix + " domain", x: 1.01, y: 0, xanchor: "left",
        yanchor: "bottom", align: "left", showarrow: false, font: {size: 10, color: "#444"}});
    });
    for (const [t, label] of fig.events) {
      layout.shapes.push({type: "line", xref: "x", yref: "paper", x0: t, x1: t, y0: 0, y1: 1,
                          line: {color: "#555", width: 1, dash: "dot"}});
      layout.annotations.push({text: label, xref: "x", yref: "paper", x: t, y: 1, yanchor: "bottom", xanchor: "left",
                               showarrow: false, font: {size: 10, color: "#333"}});
    }
    return {data: data, layout: layout};
  }
  function wrap(text, width) {
    const lines = []; let line = "";
    for (const word of text.split(" ")) {
      if (line && line.length + 1 + word.length > width) { lines.push(line); line = word; }
      else line = line ? line + " " + word : word;
    }
    if (line) lines.push(line);
    return lines.join("<br>");
  }
  R.buildFigure = buildFigure;

  function setTime(t) {
    const d = R.data.duration;
    t = Math.min(Math.max(Number(t) || 0, 0), d);
    R.time = t;
    document.getElementById("time").value = t;
    document.getElementById("time-label").textContent = t.toFixed(2) + " s";
    for (const gd of R.plots) Plotly.relayout(gd, {"shapes[0].x0": t, "shapes[0].x1": t});
    if (R.viewer) {
      R.viewer.animator.seek(t);
      if (R.arms) placeArm(t);
      R.viewer.scene.updateMatrixWorld(true);
      R.viewer.set_dirty();
    }
  }
  R.setTime = setTime;

  // The selected controller's arm (and its payloads) at time t: positions interpolated, unit
  // quaternions normalized-linearly between the recorded frames.
  function placeArm(t) {
    const T = R.arms.times, pose = R.arms.poses[R.arm], objects = R.arms.objects, m = objects.length;
    let i = 0;
    while (i < T.length - 2 && T[i + 1] <= t) i++;
    const a = T.length > 1 ? Math.min(Math.max((t - T[i]) / ((T[i + 1] - T[i]) || 1), 0), 1) : 0;
    const j = Math.min(i + 1, T.length - 1);
    for (let k = 0; k < m; k++) {
      const p = (i * m + k) * 7, q = (j * m + k) * 7, o = objects[k];
      const s = (pose[p + 3] * pose[q + 3] + pose[p + 4] * pose[q + 4] + pose[p + 5] * pose[q + 5]
                 + pose[p + 6] * pose[q + 6]) < 0 ? -1 : 1;
      const quat = [0, 1, 2, 3].map(c => (1 - a) * pose[p + 3 + c] + a * s * pose[q + 3 + c]);
      const norm = Math.hypot(...quat) || 1;
      o.position.set((1 - a) * pose[p] + a * pose[q], (1 - a) * pose[p + 1] + a * pose[q + 1],
                     (1 - a) * pose[p + 2] + a * pose[q + 2]);
      o.quaternion.set(quat[0] / norm, quat[1] / norm, quat[2] / norm, quat[3] / norm);
      o.updateMatrix();
    }
  }

  function showArm(name) {
    R.arm = name;
    const path = R.viewer.scene_tree.find(["meshcat", "adaptrack", "paths", "actual"]);
    if (path && path.object) path.object.visible = name === R.data.main;  // the path drawn is the main arm's
    const note = document.getElementById("arm-note");
    if (note) note.textContent = R.data.arms.held[name] !== undefined ?
        name + " diverged: its last finite pose (t = " + R.data.arms.held[name].toFixed(3) + " s) is held. " : "";
    setTime(R.time);
  }
  R.showArm = showArm;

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
""" % {"panel_px": PANEL_PX, "cursor": CURSOR}  # noqa: UP031 (a JavaScript template: its braces would all need escaping for format)
