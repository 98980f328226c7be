"""A sweep's ``report.html``: each metric against each varied field, the sortable table, failed runs.

Self-contained and offline like the run report (:mod:`adaptrack.outputs.report`), whose page shell and
packed assets it shares.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

from adaptrack.io.atomic import atomic_write_text
from adaptrack.outputs.figure_spec import controller_colors
from adaptrack.outputs.report import LOADER, blob, packed, packed_asset, page
from adaptrack.outputs.report_tables import UNITS, column_label, format_value, html_table, is_number

__all__ = ["sweep_report_html", "write_sweep_report"]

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


def _sweep_figure(
    key: str,
    title: str,
    x_name: str,
    y_name: str,
    series: dict[str, list[tuple[float, float]]],
    failed: list[tuple[float, str]],
    colors: dict[str, str],
    connect: bool,
) -> dict:
    data: list[dict[str, Any]] = []
    for controller, points in series.items():
        points = sorted(points)
        data.append(
            {
                "type": "scatter",
                "mode": "lines+markers" if connect else "markers",
                "x": [p[0] for p in points],
                "y": [p[1] for p in points],
                "name": html.escape(controller),
                "meta": controller,
                "marker": {"color": colors[controller], "size": 7},
                "line": {"color": colors[controller], "width": 1.5},
            }
        )
    xs = [p[0] for points in series.values() for p in points]
    xaxis: dict[str, Any] = {
        "title": {"text": html.escape(x_name)},
        "gridcolor": "#eee",
        "linecolor": "#444",
        "mirror": True,
    }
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
    shapes = [
        {
            "type": "line",
            "xref": "x",
            "yref": "paper",
            "x0": x,
            "x1": x,
            "y0": 0,
            "y1": 1,
            "line": {"color": "rgba(200,0,0,0.35)", "width": 2},
        }
        for x, _ in failed
    ]
    if failed:
        data.append(
            {
                "type": "scatter",
                "mode": "markers",
                "x": [x for x, _ in failed],
                "y": [None] * len(failed),
                "name": "failed / diverged runs (red lines)",
                "meta": "",
                "marker": {"color": "#c00"},
                "visible": "legendonly",
            }
        )
    layout = {
        "title": {"text": html.escape(title), "x": 0.01, "xanchor": "left", "font": {"size": 14}},
        "height": 360,
        "margin": {"l": 80, "r": 230, "t": 50, "b": 50},
        "plot_bgcolor": "white",
        "xaxis": xaxis,
        "yaxis": {"title": {"text": html.escape(y_name)}, "gridcolor": "#eee", "linecolor": "#444", "mirror": True},
        "shapes": shapes,
        "legend": {"x": 1.01, "xanchor": "left", "y": 1, "yanchor": "top"},
        "hovermode": "closest",
        "annotations": [
            {
                "text": html.escape(note),
                "xref": "paper",
                "yref": "paper",
                "x": 1.01,
                "y": 0.0,
                "xanchor": "left",
                "yanchor": "bottom",
                "showarrow": False,
                "font": {"size": 10, "color": "#b00020"},
            }
        ]
        if note
        else [],
    }
    return {"key": key, "data": data, "layout": layout}


def sweep_report_html(
    table: list[dict], varied: list[str], *, name: str = "sweep", meta: dict | None = None, monte_carlo: bool = False
) -> str:
    """The report page of a sweep, as a string (see :func:`write_sweep_report`).

    Args:
        table: One dict per run (``results.csv`` rows: ``run``, the varied fields, ``status``,
            ``<controller>.<metric>``, ``message``...).
        varied: The varied fields, in order.
        name: Sweep name.
        meta: ``sweep.json`` content (runs, workers, wall time), shown in the header.
        monte_carlo: Draws rather than a grid (points are not joined).
    """
    from adaptrack.sweeps.schema import METRICS
    from adaptrack.sweeps.table import table_columns

    columns = table_columns(table, varied)
    controllers = [c[: -len(".rmse")] for c in columns if c.endswith(".rmse")]
    colors = controller_colors(controllers)
    numeric = [k for k in varied if table and all(is_number(r.get(k)) for r in table)]
    figures = []
    for x_name in numeric:
        failed = [
            (float(r[x_name]), str(r.get("message") or r.get("status"))) for r in table if r.get("status") != "ok"
        ]
        for metric in METRICS:
            if metric == "completed":
                continue
            series = {
                c: [
                    (float(r[x_name]), float(r[f"{c}.{metric}"]))
                    for r in table
                    if r.get("status") == "ok"
                    and r.get(f"{c}.completed") is not False
                    and is_number(r.get(f"{c}.{metric}"))
                ]
                for c in controllers
            }
            series = {c: pts for c, pts in series.items() if pts}
            unit = UNITS.get(metric, "")
            figures.append(
                _sweep_figure(
                    f"{metric}-vs-{x_name}",
                    f"{metric} against {x_name}",
                    x_name,
                    f"{metric} [{unit}]" if unit else metric,
                    series,
                    failed,
                    colors,
                    not monte_carlo,
                )
            )
    bad = [r for r in table if r.get("status") != "ok" or any(r.get(f"{c}.completed") is False for c in controllers)]
    bad_rows = [
        [
            r.get("run"),
            *[r.get(k) for k in varied],
            r.get("status"),
            ", ".join(c for c in controllers if r.get(f"{c}.completed") is False) or "&ndash;",
            str(r.get("message") or ""),
        ]
        for r in bad
    ]
    body_rows = []
    for r in table:
        cells = []
        for c in columns:
            v = r.get(c)
            sort_key = "" if v is None else (repr(float(v)) if is_number(v) else html.escape(str(v)))
            cells.append(f'<td data-v="{sort_key}">{format_value(v)}</td>')
        body_rows.append(f'<tr class="{"bad" if r in bad else ""}">' + "".join(cells) + "</tr>")
    head = "".join(f"<th>{html.escape(column_label(c))}</th>" for c in columns)
    runs_table = (
        f'<div class="scroll"><table class="metrics sortable" id="runs"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body_rows)}</tbody></table></div>"
    )
    meta = meta or {}
    status = ", ".join(f"{n} {s}" for s, n in (meta.get("status") or {}).items())
    header = (
        f"<h1>adaptrack sweep report: {html.escape(name)}</h1>"
        f'<div class="note">{len(table)} runs of {html.escape(str(meta.get("base", "")))}; {html.escape(status)}'
        + (
            f"; {meta['workers']} workers, {meta['wall_time']:.1f} s"
            if "workers" in meta and "wall_time" in meta
            else ""
        )
        + "</div>"
    )
    toggles = " ".join(
        f'<label style="color:{colors[c]}"><input type="checkbox" class="controller" value="{html.escape(c)}" checked>'
        f" {html.escape(c)}</label>"
        for c in controllers
    )
    failed_html = (
        html_table(
            ["run", *varied, "status", "diverged controllers", "message"], bad_rows, cls="metrics bad", raw=False
        )
        if bad
        else "<p>Every run completed.</p>"
    )
    no_plot = (
        ""
        if figures
        else f'<p class="note">No numeric varied field ({html.escape(", ".join(varied))}) to plot against.</p>'
    )
    body = (
        f'<div id="controls"><span>controllers: {toggles}</span><span id="status" class="bad"></span></div><main>'
        f"<h2>Failed or diverged runs</h2>{failed_html}"
        f'<h2>Metrics against the varied fields</h2>{no_plot}<div id="plots"></div>'
        f'<h2>All runs</h2><p class="note">Click a column header to sort by it (again: reverse).</p>{runs_table}</main>'
    )
    data = {"name": name, "figures": figures}
    scripts = (
        blob("plotly-js", packed_asset("plotly"))
        + blob("report-data", packed(json.dumps(data)))
        + f"<script>{LOADER}{_SWEEP_JS}</script>"
    )
    return page(f"adaptrack sweep report - {name}", header, body, scripts)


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
