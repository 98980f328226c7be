"""Offline (server-less) scenes: self-contained HTML files and notebook viewers.

meshcat's own ``Visualizer.static_html()`` asks a running server for the scene and replays
it with ``fetch("data:...")`` promises, whose completion order is not guaranteed. Here a
:class:`RecordingWindow` stands in for the server connection and keeps the scene tree with the
same replace/append rules as meshcat's server; :func:`scene_html` then inlines meshcat's
``main.min.js`` (which references no external URL) and decodes the commands synchronously, in
order, with the animation last. The result makes no network request.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

from adaptrack.viz.playback import check_trajectory, record_animation
from adaptrack.viz.scene import RobotScene

__all__ = ["RecordingWindow", "notebook_viewer", "scene_html", "write_html", "export_html", "offline_visualizer"]


class RecordingWindow:
    """A meshcat window that records commands instead of sending them to a server."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.web_url = "about:blank"

    def send(self, command) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        if kind == "set_animation":
            self.animation = packed
            return
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)

    def commands(self) -> list[bytes]:
        """The recorded scene as msgpack commands, parents first, the animation last."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out


def offline_visualizer():
    """A ``meshcat.Visualizer`` backed by a :class:`RecordingWindow` (no server, no network)."""
    import meshcat

    return meshcat.Visualizer(window=RecordingWindow())


def _main_js() -> str:
    import meshcat

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  html, body {{ margin: 0; height: 100%; overflow: hidden; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{mainjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.adaptrack = {meta};
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
  window.adaptrack.loaded = true;
}})();
</script>
</body>
</html>
"""


def _html_from_window(window: RecordingWindow, title: str, meta: dict) -> str:
    commands = [base64.b64encode(c).decode("ascii") for c in window.commands()]
    mainjs = _main_js().replace("</script", "<\\/script")
    return _TEMPLATE.format(
        title=title.replace("<", "&lt;"),
        mainjs=mainjs,
        meta=json.dumps(meta).replace("</", "<\\/"),
        commands=json.dumps(commands),
    )


def build_offline_scene(
    robot, times, q, q_d=None, payload_schedule=(), *, fps=30.0, ghost=True, paths=True, autoplay=True
):
    """Build the animated scene in a recording visualizer.

    Returns:
        ``(window, scene, meta)``: the :class:`RecordingWindow`, the :class:`RobotScene` and a
        JSON-able description (node paths, duration) also stored as ``window.adaptrack`` in
        the HTML page.
    """
    times, q, q_d = check_trajectory(times, q, q_d, robot.model.nv)
    vis = offline_visualizer()
    scene = RobotScene(vis, robot, ghost=ghost, payload_schedule=payload_schedule, frame_q=frame_samples(q, q_d))
    if paths:
        scene.set_paths(q, q_d)
    scene.set_state(float(times[0]), q[0], None if q_d is None else q_d[0])
    record_animation(scene, times, q, q_d, fps=fps, play=autoplay)
    meta = scene_meta(scene, times)
    return vis.window, scene, meta


def frame_samples(q, q_d):
    """Up to 12 evenly spaced configurations of ``q`` (and of ``q_d``), stacked: shape (k, nq)."""
    import numpy as np

    idx = np.unique(np.linspace(0, len(q) - 1, min(len(q), 12)).astype(int))
    samples = [q[idx]]
    if q_d is not None:
        samples.append(q_d[idx])
    return np.vstack(samples)


def scene_meta(scene: RobotScene, times) -> dict:
    """JSON-able description of a scene: meshcat paths of its nodes and the duration (s)."""
    base = "/".join(scene.root.path.entries)
    return {
        "robot": scene.robot.name,
        "root": "/" + base,
        "robot_nodes": ["/" + base + "/" + n for n in scene.robot_nodes],
        "ghost_nodes": ["/" + base + "/" + n for n in scene.ghost_nodes],
        "payload_nodes": ["/" + base + "/" + n for n in scene.payload_nodes],
        "payload_intervals": [
            [e.t_on - float(times[0]), None if math.isinf(e.t_off) else e.t_off - float(times[0])]
            for e in scene.schedule
        ],
        "triangles": scene.triangle_counts,
        "duration": float(times[-1] - times[0]),
    }


def scene_html(
    robot,
    times,
    q,
    q_d=None,
    payload_schedule=(),
    *,
    fps: float = 30.0,
    ghost: bool = True,
    title: str | None = None,
    autoplay: bool = True,
) -> str:
    """Self-contained HTML page of the animated run (see :func:`write_html`)."""
    window, _, meta = build_offline_scene(
        robot, times, q, q_d, payload_schedule, fps=fps, ghost=ghost, autoplay=autoplay
    )
    return _html_from_window(window, title or f"adaptrack - {robot.name}", meta)


def write_html(
    path,
    robot,
    times,
    q,
    q_d=None,
    payload_schedule=(),
    *,
    fps: float = 30.0,
    ghost: bool = True,
    title: str | None = None,
    autoplay: bool = True,
) -> Path:
    """Write a self-contained, offline HTML file of the animated run.

    The page inlines meshcat's viewer (three.js included) and the whole scene; it needs no
    server and makes no network request. It shows the robot, the ghost of the desired motion,
    the payloads while attached and the end-effector paths, with play / pause / scrub controls
    in the "Animations" panel. The file is written atomically (temporary file, then rename).

    Args:
        path: Output file.
        robot: A :class:`adaptrack.model.robots.Robot`.
        times: Sample times (N,), seconds.
        q: Actual joint positions (N, nv), rad or m.
        q_d: Desired joint positions (N, nv), or ``None`` (no separate ghost motion).
        payload_schedule: ``(payload, t_on, t_off)`` tuples, seconds (``t_off`` may be inf).
        fps: Animation frame rate.
        ghost: Draw the ghost robot.
        title: Page title.
        autoplay: Start playing when the page opens.

    Returns:
        The path written.
    """
    text = scene_html(robot, times, q, q_d, payload_schedule, fps=fps, ghost=ghost, title=title, autoplay=autoplay)
    from adaptrack.io.atomic import atomic_write_text

    path = Path(path)
    atomic_write_text(path, text)
    return path


#: Alias of :func:`write_html`, the CLI's ``--html FILE``.
export_html = write_html


def notebook_viewer(
    robot, times, q, q_d=None, payload_schedule=(), *, height: int = 480, fps: float = 30.0, ghost: bool = True
):
    """Inline, offline viewer for Jupyter: an ``<iframe srcdoc>`` of :func:`scene_html`.

    Make it the last expression of a cell (or pass it to ``IPython.display.display``).

    Args:
        height: Height of the viewer, pixels.
        (others): As :func:`write_html`.

    Returns:
        An ``IPython.display.HTML`` object.
    """
    from html import escape

    from IPython.display import HTML

    page = scene_html(robot, times, q, q_d, payload_schedule, fps=fps, ghost=ghost)
    return HTML(
        f'<div style="height:{int(height)}px;width:100%;resize:both;overflow:hidden">'
        f'<iframe srcdoc="{escape(page, quote=True)}" '
        'style="width:100%;height:100%;border:none"></iframe></div>'
    )
