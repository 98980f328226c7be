"""report.html of a run and of a sweep, opened in a real headless Chromium with the network blocked."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.outputs.figure_spec import controller_colors
from adaptrack.outputs.figures.registry import figure_names

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEW = {"width": 1500, "height": 1000}
ARTIFACTS = Path(__file__).resolve().parent / "artifacts" / "screenshots"

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium; skipped when absent, except under CI where it must exist."""
    reason = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        reason = "playwright is not installed"
    if reason is None and not os.path.exists(CHROMIUM):
        reason = f"{CHROMIUM} is missing"
    if reason is not None:
        if os.environ.get("CI"):
            pytest.fail(f"browser tests are required under CI: {reason}")
        pytest.skip(reason)
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        yield b
        b.close()


class Page:
    """A page that blocks every non-file request and logs errors and attempted requests."""

    def __init__(self, browser, path: Path):
        self.page = browser.new_page(viewport=VIEW)
        self.errors: list[str] = []
        self.blocked: list[str] = []
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on("console", lambda m: self.errors.append(f"console: {m.text}") if m.type == "error" else None)
        self.page.route("**/*", self._route)
        self.page.goto(path.as_uri())
        self.page.wait_for_function("window.report && (window.report.ready || window.report.error)", timeout=180_000)
        assert self.js("() => window.report.error || null") is None

    def _route(self, route):
        url = route.request.url
        if url.startswith("file:"):
            route.continue_()
        else:
            self.blocked.append(url)
            route.abort()

    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)

    def pixels(self, selector: str, path: str | None = None) -> np.ndarray:
        from PIL import Image

        png = self.page.locator(selector).screenshot(path=path)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def _color_pixels(image: np.ndarray, hex_color: str, tol: int = 40) -> int:
    rgb = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(image - rgb).sum(axis=2) < tol).sum())


def _ink(image: np.ndarray) -> float:
    """Share of pixels that are not (near) white."""
    return float(((255 - image).sum(axis=2) > 60).mean())


@pytest.fixture(scope="module")
def swap_run(tmp_path_factory):
    """panda_payload_swap through the command line, as a user runs it: report.html by default."""
    out = tmp_path_factory.mktemp("swap")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "adaptrack",
            "run",
            str(SCENARIOS / "panda_payload_swap.yaml"),
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr
    assert (out / "report.html").is_file()
    return out


@pytest.fixture(scope="module")
def swap_page(browser, swap_run):
    pg = Page(browser, swap_run / "report.html")
    yield pg
    pg.page.close()


def test_run_report_is_offline_and_loads_without_errors(swap_run, swap_page):
    pg = swap_page
    assert pg.blocked == [] and pg.errors == []
    size = (swap_run / "report.html").stat().st_size
    assert size < 12_000_000, size  # small enough to attach (about 7.8 MB: meshes, Plotly, data)
    text = (swap_run / "report.html").read_text()
    assert "https://" not in text.split("<script", 1)[0]  # no stylesheet or font from a CDN
    # the metrics tables are there: per controller, per payload phase
    body = pg.js("() => document.body.innerText")
    controllers = pg.js("() => window.report.data.controllers")
    assert controllers[0] == "slotine_li" and len(controllers) == 2  # under test, then the scenario's baseline
    for needle in ("Results", "Per controller", "Per payload phase", *controllers):
        assert needle in body, needle
    # folded tables are in the page (closed): their text is there, not shown
    assert "panda_link7.m" in pg.js("() => document.getElementById('details').textContent")


def test_every_plot_is_drawn(swap_page):
    pg = swap_page
    keys = pg.js("() => window.report.plots.map(d => d.id)")
    assert keys == [f"plot-{k}" for k in figure_names()]
    colors = controller_colors(pg.js("() => window.report.data.controllers"))
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for key in figure_names():
        image = pg.pixels(f"#plot-{key}", str(ARTIFACTS / f"report_plot_{key}.png"))
        assert _ink(image) > 0.01, key
        if key not in ("estimates", "identification"):  # these draw the controller under test only
            for name, color in colors.items():
                assert _color_pixels(image, color) > 200, (key, name)
        # Plotly drew one curve element per trace with data (legend keys have none)
        n_traces, n_paths = pg.js(f"""() => {{ const gd = document.getElementById('plot-{key}');
            return [gd.data.filter(t => t.x.length > 0).length,
                    gd.querySelectorAll('.scatterlayer .trace').length]; }}""")
        assert n_paths == n_traces > 0, key


def test_the_scene_is_drawn(swap_page):
    pg = swap_page
    image = pg.pixels("#viewer", str(ARTIFACTS / "report_viewer.png"))
    meshes = pg.js("""() => { let n = 0; viewer.scene_tree.find(['meshcat','adaptrack','robot']).object.traverse(
                          c => { if (c.isMesh) n++; }); return n; }""")
    assert meshes >= 8  # the Panda's visual meshes
    # hide the robot and the ghost: many pixels change
    pg.js(
        "() => { for (const p of ['robot', 'ghost']) viewer.scene_tree.find(['meshcat','adaptrack',p]).object.visible"
        " = false; viewer.set_dirty(); }"
    )
    pg.page.wait_for_timeout(300)
    hidden = pg.pixels("#viewer")
    pg.js(
        "() => { for (const p of ['robot', 'ghost']) viewer.scene_tree.find(['meshcat','adaptrack',p]).object.visible"
        " = true; viewer.set_dirty(); }"
    )
    changed = int((np.abs(image - hidden).sum(axis=2) > 30).sum())
    assert changed > 0.02 * image.shape[0] * image.shape[1], changed


def _trajectory(out: Path):
    header = (out / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    q_cols = [i for i, h in enumerate(header) if h.startswith("q_") and not h.startswith("q_d_")]
    return data[:, 0], data[:, q_cols]


def test_the_time_cursor_moves_the_arm_to_the_logged_pose(swap_run, swap_page, get_robot):
    """Drag the slider: the arm's link poses are Pinocchio's placements of the logged q(t)."""
    pg = swap_page
    robot = get_robot("panda")
    gmodel = robot.visual_model
    gdata = gmodel.createData()
    data = robot.model.createData()
    time, q = _trajectory(swap_run)
    meta = pg.js("() => window.report.data.scene.meta")
    nodes = meta["robot_nodes"]
    fps = pg.js("() => window.report.data.scene.fps")
    poses = {}
    duration = pg.js("() => window.report.data.duration")
    for t in (int(f * duration * fps) / fps for f in (0.1, 0.45, 0.9)):  # key frames of the animation
        pg.page.locator("#time").fill(f"{t}")
        assert pg.js("() => window.report.time") == pytest.approx(t, abs=1e-9)
        cursors = pg.js("() => window.report.plots.map(gd => gd.layout.shapes[0].x0)")
        assert cursors == pytest.approx([t] * len(figure_names()), abs=1e-9)
        root = (
            np.array(
                pg.js(
                    "() => { const o = viewer.scene_tree.find(['meshcat','adaptrack']).object;"
                    " o.updateMatrixWorld(true); return Array.from(o.matrixWorld.elements); }"
                )
            )
            .reshape(4, 4)
            .T
        )
        q_t = np.array([np.interp(t, time, q[:, j]) for j in range(q.shape[1])])
        pin.forwardKinematics(robot.model, data, q_t)
        pin.updateGeometryPlacements(robot.model, data, gmodel, gdata)
        worst = 0.0
        for path in nodes:
            k = int(path.rsplit("/", 1)[1].split("_", 1)[0])
            world = np.array(
                pg.js(
                    "(p) => { const o = viewer.scene_tree.find(p.split('/').filter(s => s)).object;"
                    " o.updateMatrixWorld(true); return Array.from(o.matrixWorld.elements); }",
                    path,
                )
            )
            world = world.reshape(4, 4).T
            expected = gdata.oMg[k].homogeneous
            worst = max(worst, float(np.abs(np.linalg.solve(root, world) - expected).max()))
        assert worst < 2e-4, (t, worst)
        poses[t] = world
    first, *rest = poses.values()
    assert all(np.abs(first - other).max() > 0.01 for other in rest)  # and it did move


def test_toggling_a_controller_hides_its_traces(swap_page):
    pg = swap_page
    controllers = pg.js("() => window.report.data.controllers")
    baseline = controllers[1]
    red = controller_colors(controllers)[baseline]
    before = _color_pixels(pg.pixels("#plot-tracking"), red)
    assert before > 500
    pg.page.locator(f'input.controller[value="{baseline}"]').uncheck()
    hidden = pg.js(
        """(name) => window.report.plots.map(gd => gd.data.filter(t => t.meta === name)
                                                         .every(t => t.visible === false))""",
        baseline,
    )
    assert all(hidden)
    after = _color_pixels(pg.pixels("#plot-tracking"), red)
    assert after < 0.05 * before, (before, after)
    others = pg.js(
        """(name) => window.report.plots.map(gd => gd.data.filter(t => t.meta !== name)
                                                         .every(t => t.visible !== false))""",
        baseline,
    )
    assert all(others)
    pg.page.locator(f'input.controller[value="{baseline}"]').check()
    assert _color_pixels(pg.pixels("#plot-tracking"), red) > 0.9 * before
    assert pg.errors == []


def test_the_page_reads_top_down_headline_plots_then_folded_details(swap_run, swap_page):
    """The headline table (units, a status per controller) and the charts come first; every
    other table is folded below them, closed."""
    import json

    pg = swap_page
    summary = json.loads((swap_run / "summary.json").read_text())
    tops = pg.js("""() => ['#headline', '#plots', '#details'].map(
                        s => document.querySelector(s).getBoundingClientRect().top + window.scrollY)""")
    assert tops == sorted(tops) and tops[1] - tops[0] < 900, tops  # the plots within a screen of the top
    head = pg.js("() => Array.from(document.querySelectorAll('#headline th')).map(th => th.innerText)")
    assert head == ["controller", "RMSE [rad]", "RMSE, last 5 s [rad]", "max |e| [rad]", "torque RMS [N m]", "status"]
    rows = pg.js(
        "() => Array.from(document.querySelectorAll('#headline tbody tr')).map("
        "r => Array.from(r.cells).map(c => c.innerText))"
    )
    for row, (name, entry) in zip(rows, summary["controllers"].items(), strict=True):
        assert row[0] == name and row[-1] == "ok"
        assert [float(v) for v in row[1:5]] == pytest.approx(
            [entry["rmse"], entry["rmse_last5"], entry["max_abs_error"], entry["effort"]["torque_rms"]], rel=1e-5
        )
    # every table but the headline is inside a closed <details>
    outside = pg.js(
        "() => Array.from(document.querySelectorAll('main table')).filter("
        "t => t.id !== 'headline' && !t.closest('details')).length"
    )
    assert outside == 0
    assert pg.js("() => Array.from(document.querySelectorAll('details')).every(d => !d.open)")
    titles = pg.js("() => Array.from(document.querySelectorAll('details > summary')).map(s => s.innerText)")
    for title in ("Scenario", "Per payload phase", "Integration accuracy", "Torque RMS", "Gains"):
        assert title in titles, (title, titles)
    shown = pg.js("() => document.querySelector('main').innerText")
    for dump in ("(then", "recovery: []", "window: [", "integration"):
        assert dump not in shown, dump


def test_every_chart_panel_labels_its_time_axis(swap_page):
    """Each stacked panel of every chart draws its own time tick labels (middle ones had none)."""
    pg = swap_page
    # Plotly draws the ticks of x axis "x2" as "g.x2tick" groups
    counts = pg.js("""() => window.report.plots.map(gd => {
        const L = gd._fullLayout;
        const n = Object.keys(L).filter(k => /^yaxis[0-9]*$/.test(k)).length;
        const per = Object.keys(L).filter(k => /^xaxis[0-9]*$/.test(k)).map(k => L[k]._id).map(id =>
            Array.from(gd.querySelectorAll('.' + id + 'tick text')).filter(t => t.textContent.trim()).length);
        return {key: gd.id, panels: n, ticks: per}; })""")
    for chart in counts:
        assert len(chart["ticks"]) == chart["panels"] > 0, chart
        assert all(n >= 3 for n in chart["ticks"]), chart
    # zooming one panel zooms every panel (the axes match)
    pg.js("() => Plotly.relayout(window.report.plots[0], {'xaxis.range': [2, 3]})")
    ranges = pg.js("""() => { const L = window.report.plots[0]._fullLayout;
        return Object.keys(L).filter(k => /^xaxis[0-9]*$/.test(k)).map(k => L[k].range); }""")
    assert ranges and all(r == pytest.approx([2, 3]) for r in ranges), ranges
    pg.js("() => Plotly.relayout(window.report.plots[0], {'xaxis.autorange': true})")


def test_torque_charts_are_scaled_to_the_data(swap_run, swap_page):
    """Each torque panel's axis holds the torques and is at most about twice their peak."""
    pg = swap_page
    panels = pg.js("""() => { const gd = document.getElementById('plot-torque'); const L = gd._fullLayout;
        return Object.keys(L).filter(k => /^yaxis[0-9]*$/.test(k)).sort((a, b) =>
            (parseInt(a.slice(5)) || 1) - (parseInt(b.slice(5)) || 1)).map(k => {
            const id = 'y' + k.slice(5);
            const ys = gd.data.filter(t => t.yaxis === id && t.meta)
                .flatMap(t => Array.from(t.y).filter(v => v !== null));
            return {range: L[k].range, lo: Math.min(...ys), hi: Math.max(...ys)}; }); }""")
    assert len(panels) == 7
    for j, panel in enumerate(panels):
        lo, hi = panel["range"]
        peak = max(abs(panel["lo"]), abs(panel["hi"]))
        assert lo <= panel["lo"] and hi >= panel["hi"], (j, panel)
        assert max(abs(lo), abs(hi)) <= 2.2 * peak, (j, panel)


def test_the_3d_view_shows_each_controllers_arm(swap_run, swap_page, get_robot):
    """The arm selector poses the arm from the chosen controller's logged q (the baseline that
    tracks badly is viewable), and back."""
    pg = swap_page
    robot = get_robot("panda")
    gmodel = robot.visual_model
    gdata = gmodel.createData()
    data = robot.model.createData()
    controllers = pg.js("() => window.report.data.controllers")
    radios = pg.js("() => Array.from(document.querySelectorAll('input[name=arm]')).map(i => [i.value, i.checked])")
    assert radios == [[c, c == controllers[0]] for c in controllers]
    fps = pg.js("() => window.report.data.scene.fps")
    t = int(0.8 * pg.js("() => window.report.data.duration") * fps) / fps
    nodes = pg.js("() => window.report.data.scene.meta.robot_nodes")

    def worst_against(csv_name):
        header = (swap_run / csv_name).read_text().split("\n", 1)[0].split(",")
        cols = [i for i, h in enumerate(header) if h.startswith("q_") and not h.startswith("q_d_")]
        table = np.loadtxt(swap_run / csv_name, delimiter=",", skiprows=1, usecols=[0, *cols])
        q_t = np.array([np.interp(t, table[:, 0], table[:, c]) for c in range(1, table.shape[1])])
        pin.forwardKinematics(robot.model, data, q_t)
        pin.updateGeometryPlacements(robot.model, data, gmodel, gdata)
        root = (
            np.array(
                pg.js(
                    "() => { const o = viewer.scene_tree.find(['meshcat','adaptrack']).object;"
                    " o.updateMatrixWorld(true); return Array.from(o.matrixWorld.elements); }"
                )
            )
            .reshape(4, 4)
            .T
        )
        worst = 0.0
        for path in nodes:
            k = int(path.rsplit("/", 1)[1].split("_", 1)[0])
            world = np.array(
                pg.js(
                    "(p) => { const o = viewer.scene_tree.find(p.split('/').filter(s => s)).object;"
                    " o.updateMatrixWorld(true); return Array.from(o.matrixWorld.elements); }",
                    path,
                )
            )
            worst = max(
                worst, float(np.abs(np.linalg.solve(root, world.reshape(4, 4).T) - gdata.oMg[k].homogeneous).max())
            )
        return worst

    files = {c: "trajectory.csv" if i == 0 else f"trajectory_{c}.csv" for i, c in enumerate(controllers)}
    pg.page.locator("#time").fill(f"{t}")
    main_image = pg.pixels("#viewer")
    assert worst_against(files[controllers[0]]) < 2e-4
    baseline = controllers[1]
    pg.page.locator(f'input[name=arm][value="{baseline}"]').check()
    assert pg.js("() => window.report.arm") == baseline
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    image = pg.pixels("#viewer", str(ARTIFACTS / "report_viewer_baseline.png"))
    assert worst_against(files[baseline]) < 2e-4
    assert worst_against(files[controllers[0]]) > 1e-3  # a different pose: the baseline's
    assert float(np.mean(np.abs(image - main_image).sum(axis=2) > 60)) > 0.001  # and it shows
    pg.page.locator(f'input[name=arm][value="{controllers[0]}"]').check()
    assert worst_against(files[controllers[0]]) < 2e-4
    assert pg.errors == []


# ----------------------------------------------------------------------------------------------

SWEEP = f"""
name: two_link_gamma_report
base: {SCENARIOS / "two_link.yaml"}
set:
  simulation.duration: 1.0
  compare: [computed_torque]
grid:
  controller.adaptation.gamma: [0.5, 2.0, 1.0e12, 1.0]   # 1e12: diverges within a few steps
"""


@pytest.fixture(scope="module")
def sweep_page(browser, tmp_path_factory):
    pytest.importorskip("distributed")
    from adaptrack.sweeps.sweep import load_sweep, run_sweep

    folder = tmp_path_factory.mktemp("sweep")
    path = folder / "sweep.yaml"
    path.write_text(SWEEP)
    file = load_sweep(path)
    table = run_sweep(file.sweep, folder / "out", base_dir=folder, workers=1, progress=False, name=file.name)
    pg = Page(browser, folder / "out" / "report.html")
    yield pg, table
    pg.page.close()


def test_sweep_report(sweep_page):
    pg, table = sweep_page
    assert pg.blocked == [] and pg.errors == []
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.page.screenshot(path=str(ARTIFACTS / "sweep_report.png"), full_page=True)
    keys = pg.js("() => window.report.plots.map(d => d.id)")
    assert keys == [f"plot-{m}-vs-controller.adaptation.gamma" for m in ("rmse", "rmse_last5", "max_abs_error")]
    colors = controller_colors(["slotine_li", "computed_torque"])
    for key in keys:
        image = pg.pixels(f'[id="{key}"]')
        assert _ink(image) > 0.01, key
        for name, color in colors.items():
            assert _color_pixels(image, color) > 30, (key, name)
    # the axis spans the completed runs (0.5 to 2), the diverging gain is named beside it
    layout = pg.js(
        "(id) => { const gd = document.getElementById(id);"
        " return {range: gd.layout.xaxis.range, notes: gd.layout.annotations.map(a => a.text)}; }",
        keys[0],
    )
    assert layout["range"][0] < 0.5 and 2.0 < layout["range"][1] < 3.0
    assert layout["notes"] == ["failed runs outside the axis at 1e+12"]
    # the diverged run is listed with its message
    failed = pg.js("() => Array.from(document.querySelectorAll('table.bad tbody tr')).map(r => r.innerText)")
    assert len(failed) == 1 and "diverged" in failed[0] and "1e+12" in failed[0]
    message = next(r["message"] for r in table if r["status"] != "ok")
    assert message in failed[0]  # as written, quotes and all (escaped once, shown as text)
    # sortable by any column: sort by slotine_li.rmse, then reverse
    header = pg.js("() => Array.from(document.querySelectorAll('#runs th')).map(th => th.innerText)")
    col = header.index("slotine_li.rmse [rad]")
    pg.page.locator("#runs th").nth(col).click()
    values = pg.js(f"() => Array.from(document.querySelectorAll('#runs tbody tr')).map(r => r.cells[{col}].dataset.v)")
    numbers = [float(v) for v in values if v not in ("", "nan")]
    assert numbers == sorted(numbers) and len(numbers) >= 3
    pg.page.locator("#runs th").nth(col).click()
    values = pg.js(f"() => Array.from(document.querySelectorAll('#runs tbody tr')).map(r => r.cells[{col}].dataset.v)")
    numbers = [float(v) for v in values if v not in ("", "nan")]
    assert numbers == sorted(numbers, reverse=True)
    assert pg.errors == []


def test_metrics_tables_show_every_summary_entry_with_units():
    """summary.json's per-controller entries, nested or not, become tables; units in the headers."""
    from adaptrack.outputs.report import metrics_tables

    summary = {
        "controllers": {
            "slotine_li": {
                "rmse": 0.01,
                "completed": True,
                "csv": "trajectory.csv",
                "phases": [{"t_start": 0.0, "t_end": 4.0, "rmse": 0.02}],
                "effort": {"torque_rms": 3.0, "torque_rms_per_joint": {"j1": 1.0, "j2": 2.0}},
                "gains": {"Lambda": [[8.0, 0.0], [0.0, 8.0]], "K_D": [[2.0, 0.5], [0.5, 3.0]]},
                "rmse_per_joint": {"j1": 0.1, "j2": 0.2},
                "recovery": [],
                "integration": {
                    "dt": 0.001,
                    "compared_over": [15.0, 20.0],
                    "q_error": 1e-10,
                    "method": "step doubling",
                    "warning": None,
                },
                "lyapunov": {"computed": True},
                "model": "nominal",
            },
            "pd_gravity": {
                "rmse": float("nan"),
                "completed": False,
                "model": {"scaled": 0.5},
                "lyapunov": {"computed": False, "reason": "not an adaptive controller (pd_gravity)"},
                "diverged": {"message": "simulation diverged at t = 0.1 s: q of 'j1' is not finite"},
            },
        }
    }
    text = metrics_tables(summary)
    for needle in (
        "<th>rmse [rad]</th>",
        "<th>t_start [s]</th>",
        "<th>torque RMS, all joints [N m]</th>",
        "<th>j2 [N m]</th>",
        "RMSE per joint [rad]",
        "<th>j1</th>",
        "<th>Lambda [1/s]</th>",
        "diag(8, 8)",
        "2&times;2 matrix",
        "Per payload phase",
        "<th>compared over [s]</th>",
        "15 &ndash; 20",
        "<th>q error [rad]</th>",
        "How: step doubling",
        "<th>V computed</th>",
        "not an adaptive controller (pd_gravity)",
        "Recovery after payload events: no payload event after the start, so nothing to recover from",
        "simulation diverged at t = 0.1 s: q of &#x27;j1&#x27; is not finite",
    ):
        assert needle in text, needle
    assert "trajectory.csv" not in text  # file names are the folder's business
    # no raw dumps: no "(then ...)" titles, no "key: value" text cells, no empty lists
    for dump in ("(then", "recovery: []", "[]", "window: [", "computed: yes", "<br>dt:"):
        assert dump not in text, dump
    # a model that is a name for one controller and a mapping for another (the crash of
    # slotine_li_two_link): both shown
    assert "nominal" in text and "scaled: 0.5" in text


def test_every_shape_of_a_field_is_a_table():
    """_flatten and the details take a value of any shape beside any other (str, mapping, list, number)."""
    from adaptrack.outputs.report_tables import _flatten, detail_sections

    assert _flatten("nominal") == {"": "nominal"}
    assert _flatten({"a": {"b": 1}, "c": "x"}) == {"a.b": 1, "c": "x"}
    shapes = ["nominal", {"scaled": 0.5}, [1.0, 2.0], 3.0, None, [{"t": 1.0}], {"perturbed": {"seed": 1}}]
    for first in shapes:
        for second in shapes:
            sections, _ = detail_sections(
                {"controllers": {"a": {"rmse": 0.1, "model": first}, "b": {"rmse": 0.2, "model": second}}}
            )
            assert sections and all(isinstance(t, str) and isinstance(h, str) for t, h in sections)


def test_the_two_link_comparison_writes_its_report(tmp_path):
    """slotine_li_two_link (models: a name and a mapping) renders its page; it crashed before."""
    from adaptrack.outputs.run_outputs import summary as summary_of
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    outcome = (
        prepare(load_scenario(SCENARIOS / "slotine_li_two_link.yaml", ["simulation.duration=1"])).execute().settle()
    )
    path = outcome.report(tmp_path / "report.html", animation=False)
    text = path.read_text()
    for name in outcome.results:
        assert name in text
    assert summary_of(outcome)["controllers"]["computed_torque_50"]["model"] == {"scaled": 0.5}


def test_notes_on_the_estimates_say_what_it_means_and_what_to_do():
    from adaptrack.outputs.report_tables import estimate_notes

    summary = {
        "diagnostics": {
            "physical": {"panda_link7": {"min_eig_min": -0.2, "min_eig_final": -0.035, "always_physical": False}}
        }
    }
    notes = estimate_notes(summary, adapted=10, identifiable=10, excited=10)
    assert len(notes) == 1
    note = notes[0]
    for needle in (
        "not a realizable rigid body",
        "-0.035",
        "What it means",
        "What to do",
        "physically_consistent",
        "tracking numbers above stand",
    ):
        assert needle in note, needle
    excited = estimate_notes({}, adapted=10, identifiable=10, excited=7)
    assert len(excited) == 1 and "excites 7 of the 10" in excited[0] and "What to do" in excited[0]
    regrouped = estimate_notes({}, adapted=10, identifiable=6, excited=6)
    assert len(regrouped) == 1 and "Only 6 combinations" in regrouped[0] and "kind: base" in regrouped[0]
    assert estimate_notes({"diagnostics": {"physical": {"absent": "no body"}}}, None, None, None) == []


def test_rotation_quaternions_are_pinocchios():
    """The 3-D view's arm poses: quaternions of rotation matrices, every branch of Shepperd's method."""
    from adaptrack.outputs.report import rotation_quaternions

    rng = np.random.default_rng(4)
    rotations = [pin.exp3(rng.standard_normal(3) * scale) for scale in (1e-3, 1.0, 3.0) for _ in range(40)]
    rotations += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]), np.eye(3)]
    quats = rotation_quaternions(np.array(rotations).reshape(4, -1, 3, 3)).reshape(-1, 4)
    for R, (x, y, z, w) in zip(rotations, quats, strict=True):
        assert np.linalg.norm([x, y, z, w]) == pytest.approx(1.0, abs=1e-15)
        assert np.abs(pin.Quaternion(w, x, y, z).toRotationMatrix() - R).max() < 1e-14


def test_a_diverged_controller_holds_its_last_pose_and_the_others_play_on():
    """The controller under test diverges at 2 ms: the 3-D view still spans the baseline's whole
    run, posed by forward kinematics of its q; the diverged arm holds its last finite pose."""
    import base64
    import json

    from adaptrack.outputs.report import SceneJob, arm_poses
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    prepared = prepare(
        load_scenario(
            SCENARIOS / "two_link.yaml",
            ["simulation.duration=0.5", "controller.adaptation.gamma=1e12", "compare=[computed_torque]"],
        )
    )
    outcome = prepared.execute()
    assert outcome.diverged and outcome.main.time[-1] < 0.01
    meta = json.loads(SceneJob(prepared, outcome.main).render())["meta"]
    arms = arm_poses(outcome, meta["arm"], fps=10.0)
    times = np.frombuffer(base64.b64decode(arms["times"]), dtype="<f4")
    assert times[-1] == pytest.approx(0.5) and arms["held"] == {
        "slotine_li": pytest.approx(float(outcome.main.time[-1]))
    }
    model, data = prepared.robot.model, prepared.robot.model.createData()
    nodes = meta["arm"]["nodes"]
    for name, result in outcome.results.items():
        poses = np.frombuffer(base64.b64decode(arms["poses"][name]), dtype="<f4").reshape(times.size, len(nodes), 7)
        pin.forwardKinematics(model, data, result.q[-1])  # the last frame: the last sample (held or not)
        for k, (_, joint, placement) in enumerate(nodes):
            expected = data.oMi[joint].homogeneous @ np.reshape(placement, (4, 4))
            assert np.abs(poses[-1, k, :3] - expected[:3, 3]).max() < 1e-6
            x, y, z, w = poses[-1, k, 3:].astype(float)
            assert np.abs(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix() - expected[:3, :3]).max() < 1e-6
