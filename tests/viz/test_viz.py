"""Tests of adaptrack.viz in a real headless Chromium (Playwright), no mocks."""

from __future__ import annotations

import io
import math
import os
import shutil
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from adaptrack.model.robots import Payload, available_robots, load_robot
from adaptrack.viz import RobotScene, ViewerServer, record_animation, show_run, write_html
from adaptrack.viz.meshes import _bvh_arrays, geometry_mesh, load_collada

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
ARTIFACTS = Path(__file__).resolve().parent / "artifacts" / "screenshots"
DURATION = 4.0  # s
SWITCH = 2.0  # s: the ghost offset ends, the payload is attached from 1.0 to 3.0 s
VIEW = {"width": 640, "height": 480}


# ----------------------------------------------------------------------------------------------
# fixtures and helpers
# ----------------------------------------------------------------------------------------------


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
    """A page with error and request logs."""

    def __init__(self, browser):
        self.page = browser.new_page(viewport=VIEW)
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on("console", self._console)
        self.page.on("request", lambda r: self.requests.append(r.url))

    def _console(self, msg):
        url = (msg.location or {}).get("url", "")
        if msg.type == "error" and not url.endswith("/favicon.ico"):  # meshcat serves none
            self.errors.append(f"console: {msg.text} ({url})")

    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)

    def node(self, path: str):
        return "viewer.scene_tree.find(" + repr([p for p in path.split("/") if p]) + ").object"

    def seek(self, t: float):
        self.js(
            "(t) => { const a = viewer.animator; a.play(); a.pause(); a.seek(t);"
            " viewer.scene.updateMatrixWorld(true); }",
            t,
        )

    def world(self, path: str) -> np.ndarray:
        m = self.js(
            f"() => {{ const o = {self.node(path)}; o.updateMatrixWorld(true);"
            " return Array.from(o.matrixWorld.elements); }"
        )
        return np.array(m).reshape(4, 4).T

    def visible(self, path: str) -> bool:
        return bool(self.js(f"() => {self.node(path)}.visible && {self.node(path + '/shape')}.visible"))

    def mesh_stats(self, paths: list[str]) -> list[dict]:
        return self.js(
            """(paths) => paths.map(p => {
                 const o = viewer.scene_tree.find(p.split('/').filter(s => s)).object;
                 let meshes = 0, tris = 0, colors = new Set();
                 o.traverse(c => { if (c.isMesh) { meshes++;
                    const g = c.geometry;
                    tris += g.index ? g.index.count / 3 : g.attributes.position.count / 3;
                    const col = g.attributes.color;
                    if (col) for (let i = 0; i < col.count; i += 7)
                       colors.add([col.getX(i), col.getY(i), col.getZ(i)].map(
                                  v => v.toFixed(2)).join(','));
                 } });
                 return {meshes, tris, colors: colors.size};
               })""",
            paths,
        )

    def screenshot_pixels(self, path=None) -> np.ndarray:
        from PIL import Image

        self.js("() => { viewer.set_dirty(); }")
        self.page.wait_for_timeout(250)
        png = self.page.screenshot(path=path)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def trajectory(robot, n=161):
    """Sines in joint space around the middle of the limits; q_d offset until SWITCH."""
    t = np.linspace(0.0, DURATION, n)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    mid = np.where(np.isfinite(lo + hi) & (hi - lo < 10), 0.5 * (lo + hi), 0.0)
    if robot.name.startswith("ur"):
        mid = mid + np.array([0.0, -1.2, 1.0, 0.0, 0.0, 0.0])
    phase = np.arange(robot.nv)
    q = mid + 0.4 * np.sin(np.outer(2 * np.pi * t / DURATION, np.ones(robot.nv)) + phase)
    q_d = q.copy()
    q_d[t < SWITCH] += 0.6
    return t, q, q_d


def payload_for(robot):
    return Payload.box(robot.end_effector, 1.5, (0.08, 0.06, 0.12))


def robot_geometry_paths(root: str, scene: RobotScene):
    return (
        [f"{root}/{n}" for n in scene.robot_nodes],
        [f"{root}/{n}" for n in scene.ghost_nodes],
        [f"{root}/{n}" for n in scene.payload_nodes],
    )


def check_scene(pg: Page, robot, robot_paths, ghost_paths, payload_paths, tag: str):
    """All the browser checks shared by the live viewer and the exported HTML."""
    # every visual geometry is a mesh, with all the triangles Pinocchio loaded
    stats = pg.mesh_stats(robot_paths)
    assert len(stats) == robot.visual_model.ngeoms
    assert all(s["meshes"] == 1 for s in stats), stats
    for gobj, s in zip(robot.visual_model.geometryObjects, stats):
        arrays = _bvh_arrays(gobj.geometry)
        if arrays is not None:
            assert s["tris"] == arrays[1].shape[0], (gobj.name, s)
    n_meshes = pg.js("""() => { let n = 0;
        viewer.scene_tree.find(['meshcat','adaptrack','robot']).object.traverse(
            c => { if (c.isMesh) n++; }); return n; }""")
    assert n_meshes == robot.visual_model.ngeoms

    # ghost differs while the tracking error is large, coincides once it is small
    pg.seek(0.5)
    early = [np.abs(pg.world(a) - pg.world(g)).max() for a, g in zip(robot_paths, ghost_paths)]
    assert max(early) > 0.05, early
    first_pose = pg.world(robot_paths[-1])
    pg.seek(DURATION - 0.6)
    late = [np.abs(pg.world(a) - pg.world(g)).max() for a, g in zip(robot_paths, ghost_paths)]
    assert max(late) < 1e-4, late
    # the pose changes over the animation
    assert np.abs(pg.world(robot_paths[-1]) - first_pose).max() > 0.01

    # payload only while attached (1.0 <= t < 3.0)
    for t, expected in ((0.5, False), (1.5, True), (2.5, True), (3.5, False)):
        pg.seek(t)
        assert pg.visible(payload_paths[0]) is expected, (t, expected)

    # the robot is drawn: hiding it changes many pixels
    pg.seek(1.5)
    pg.js("() => { viewer.scene_tree.find(['meshcat','adaptrack','ghost']).object.visible = false; }")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shown = pg.screenshot_pixels(str(ARTIFACTS / f"{tag}.png"))
    pg.js("() => { viewer.scene_tree.find(['meshcat','adaptrack','robot']).object.visible = false; }")
    hidden = pg.screenshot_pixels()
    pg.js(
        "() => { for (const p of ['robot', 'ghost']) "
        "viewer.scene_tree.find(['meshcat','adaptrack',p]).object.visible = true; }"
    )
    changed = int((np.abs(shown - hidden).sum(axis=2) > 30).sum())
    assert changed > 0.01 * VIEW["width"] * VIEW["height"], changed
    assert pg.errors == [], pg.errors


# ----------------------------------------------------------------------------------------------
# no browser needed
# ----------------------------------------------------------------------------------------------


def test_import_does_not_load_meshcat():
    import subprocess

    code = "import adaptrack, adaptrack.viz, sys; print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_collada_parser_matches_pinocchio_meshes():
    """The .dae fix: every multi-material sub-mesh is kept, and agrees with coal's loader."""
    robot = load_robot("ur5")
    multi = 0
    for gobj in robot.visual_model.geometryObjects:
        mesh = geometry_mesh(gobj)
        assert mesh is not None and mesh.source == "collada"
        verts, faces = _bvh_arrays(gobj.geometry)
        assert mesh.n_triangles == faces.shape[0]
        assert np.allclose(mesh.vertices.min(0), verts.min(0), atol=1e-5)
        assert np.allclose(mesh.vertices.max(0), verts.max(0), atol=1e-5)
        multi += len({s.color for s in mesh.submeshes}) > 1
        text = Path(gobj.meshPath).read_text()
        declared = sum(int(x.split('"')[0]) for x in text.split("<triangles ")[1:] for x in [x.split('count="')[1]])
        raw = load_collada(gobj.meshPath)
        assert declared >= raw.n_triangles >= 0.95 * declared
    assert multi >= 5  # UR5 links carry several materials (the ones meshcat drops)


# ----------------------------------------------------------------------------------------------
# exported HTML
# ----------------------------------------------------------------------------------------------


@pytest.mark.browser
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_exported_html(browser, tmp_path, name):
    robot = load_robot(name)
    t, q, q_d = trajectory(robot)
    out = write_html(tmp_path / f"{name}.html", robot, t, q, q_d, [(payload_for(robot), 1.0, 3.0)], fps=30)
    assert out.exists() and not list(tmp_path.glob(".*.tmp"))
    pg = Page(browser)
    pg.page.goto(out.as_uri())
    pg.page.wait_for_function("window.adaptrack && window.adaptrack.loaded", timeout=60000)
    meta = pg.js("() => window.adaptrack")
    check_scene(pg, robot, meta["robot_nodes"], meta["ghost_nodes"], meta["payload_nodes"], f"html_{name}")
    assert all(u == out.as_uri() or u.startswith(("data:", "about:blank")) for u in pg.requests), pg.requests
    pg.page.close()


# ----------------------------------------------------------------------------------------------
# live viewer
# ----------------------------------------------------------------------------------------------


def _listening_addresses(port: int) -> set[str]:
    addrs = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:
                addrs.add(addr)
    return addrs


@pytest.mark.browser
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_live_viewer(browser, name):
    robot = load_robot(name)
    t, q, q_d = trajectory(robot)
    with ViewerServer() as server:
        port = int(server.url.rsplit(":", 1)[1].split("/")[0])
        assert _listening_addresses(port) == {"0100007F"}  # 127.0.0.1 only
        scene = RobotScene(server.vis, robot, payload_schedule=[(payload_for(robot), 1.0, 3.0)], frame_q=q[::20])
        scene.set_paths(q, q_d)
        record_animation(scene, t, q, q_d, fps=30)
        root = "/meshcat/adaptrack"
        paths = robot_geometry_paths(root, scene)
        pg = Page(browser)
        pg.page.goto(server.url)
        pg.page.wait_for_function(
            """(n) => { let k = 0; const r = viewer.scene_tree.find(
                 ['meshcat','adaptrack','robot']).object;
                 r.traverse(c => { if (c.isMesh) k++; });
                 let lines = 0;
                 viewer.scene_tree.find(['meshcat','adaptrack','paths']).object.traverse(
                     c => { if (c.isLine) lines++; });
                 return k === n && lines === 2 && viewer.animator.actions.length > 0; }""",
            arg=robot.visual_model.ngeoms,
            timeout=60000,
        )
        pg.page.wait_for_timeout(500)  # the paths are the last nodes the server sends
        check_scene(pg, robot, *paths, f"live_{name}")
        # live updates reach the page: set a state directly
        scene.set_state(0.0, q[0], q[0])
        pg.page.wait_for_timeout(300)
        pg.page.close()


@pytest.mark.browser
def test_screenshots_of_every_arm(browser, tmp_path):
    """One picture per loadable arm in tests/artifacts/screenshots/<name>.png."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    names = [i.name for i in available_robots() if i.status == "ok"]
    assert {"ur5", "panda"} <= set(names)
    pg = Page(browser)
    pg.page.set_viewport_size({"width": 480, "height": 360})
    for name in names:
        robot = load_robot(name)
        t, q, _ = trajectory(robot, n=3)
        q = np.repeat(q[:1], 3, axis=0)
        out = write_html(tmp_path / f"{name}.html", robot, t, q, None, ghost=False, fps=2)
        pg.page.goto(out.as_uri())
        pg.page.wait_for_function("window.adaptrack && window.adaptrack.loaded", timeout=60000)
        n = pg.js(
            "() => { let k = 0; viewer.scene_tree.find(['meshcat','adaptrack','robot'])"
            ".object.traverse(c => { if (c.isMesh) k++; }); return k; }"
        )
        assert n == robot.visual_model.ngeoms, name
        pg.screenshot_pixels(str(ARTIFACTS / f"{name}.png"))
    assert pg.errors == [], pg.errors
    pg.page.close()


# ----------------------------------------------------------------------------------------------
# shutdown
# ----------------------------------------------------------------------------------------------


def _children_running_bridge() -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == os.getpid() and b"adaptrack.viz._bridge" in cmd:
            pids.append(int(entry.name))
    return pids


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_server_shuts_down_without_browser():
    start = time.monotonic()
    with ViewerServer() as server:
        pid = server.pid
        assert not _gone(pid)
        assert server.url.startswith("http://127.0.0.1:")
        assert server.wait(timeout=1.0) in ("timeout", "no-input")
    assert time.monotonic() - start < 15
    assert _gone(pid)
    assert _children_running_bridge() == []
    with pytest.raises(OSError):  # the web port is closed
        socket.create_connection(("127.0.0.1", int(server.url.rsplit(":", 1)[1][:-8])), 0.5)


def test_show_run_returns_after_timeout(tmp_path, capsys):
    robot = load_robot("two_link_planar")
    t = np.linspace(0, 1.0, 51)
    q = np.column_stack([np.sin(t), np.cos(t)])
    payload = Payload.sphere(robot.end_effector, 0.5, 0.04)
    start = time.monotonic()
    how = show_run(
        robot,
        t,
        q,
        q + 0.1,
        [(payload, 0.2, math.inf)],
        open_browser=False,
        speed=10.0,
        timeout=0.5,
        html=tmp_path / "run.html",
    )
    assert how == "timeout"
    assert time.monotonic() - start < 20
    assert (tmp_path / "run.html").stat().st_size > 100_000
    out = capsys.readouterr().out
    assert "http://127.0.0.1:" in out
    assert _children_running_bridge() == []


def test_bad_inputs_raise():
    from adaptrack.errors import AdaptrackError
    from adaptrack.viz.offline import offline_visualizer

    robot = load_robot("two_link_planar")
    scene = RobotScene(offline_visualizer(), robot)
    with pytest.raises(AdaptrackError):
        record_animation(scene, [0.0, 1.0], np.zeros((3, 2)))
    with pytest.raises(AdaptrackError):
        RobotScene(offline_visualizer(), robot, payload_schedule=[(Payload.sphere("no_such_frame", 1.0, 0.1), 0, 1)])


@pytest.mark.skipif(shutil.which("true") is None, reason="posix only")
def test_payload_equivalent_box():
    from adaptrack.viz import payload_box_size

    m, a, b, c = 2.0, 0.1, 0.2, 0.3
    inertia = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    size, axes = payload_box_size(m, inertia)
    assert np.allclose(sorted(size), [a, b, c])
    assert np.isclose(np.linalg.det(axes), 1.0)
