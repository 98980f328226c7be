"""meshcat visualization of adaptive-control runs (imports sim's results, model and the floor).

Public API::

    from adaptrack.viz import (RobotScene, ViewerServer, play, record_animation,
                               write_html, export_html, notebook_viewer, show_run)

* :class:`RobotScene` — robot (every visual geometry, Collada meshes complete and coloured),
  translucent ghost of the desired motion, payloads shown while attached, end-effector paths.
* :class:`ViewerServer` — meshcat server on 127.0.0.1 (or a given host) as a context manager.
* :func:`play` — live playback at real time x speed; :func:`record_animation` — a meshcat
  animation with play/scrub controls that stays loaded.
* :func:`write_html` / :func:`export_html` — self-contained offline HTML (no network).
* :func:`notebook_viewer` — inline viewer for Jupyter.
* :func:`show_run` — the whole ``adaptrack run --viz`` flow.

meshcat is imported only when these are used.
"""

from __future__ import annotations

import math
import signal
import time

from adaptrack.viz.offline import export_html, notebook_viewer, scene_html, write_html
from adaptrack.viz.playback import play, record_animation
from adaptrack.viz.scene import PayloadEntry, RobotScene, VizError, payload_box_size
from adaptrack.viz.server import ViewerServer, wait_for_user

__all__ = [
    "PayloadEntry",
    "RobotScene",
    "ViewerServer",
    "VizError",
    "export_html",
    "notebook_viewer",
    "payload_box_size",
    "play",
    "record_animation",
    "scene_html",
    "show_run",
    "wait_for_user",
    "write_html",
]


def show_run(
    robot,
    times,
    q,
    q_d=None,
    payload_schedule=(),
    *,
    host: str = "127.0.0.1",
    port: int | None = None,
    open_browser: bool = True,
    speed: float = 1.0,
    timeout: float | None = None,
    html=None,
    fps: float = 30.0,
    ghost: bool = True,
    out=print,
) -> str:
    """Show a run in a live meshcat viewer, then keep it up until Enter / Ctrl-C / timeout.

    Steps: optionally write the offline HTML (``html``); start a :class:`ViewerServer` on
    ``host``; build the scene with paths; print the URL (and open a browser unless
    ``open_browser`` is False); play the trajectory live at real time x ``speed``; load the
    recorded animation (play / scrub controls, also for browsers that connect later); wait;
    shut the server down.

    Args:
        robot: A :class:`adaptrack.model.robots.Robot`.
        times: Sample times (N,), seconds.
        q: Actual joint positions (N, nv).
        q_d: Desired joint positions (N, nv), or ``None``.
        payload_schedule: ``(payload, t_on, t_off)`` tuples, seconds.
        host: Interface to serve the viewer on (127.0.0.1 keeps it local).
        port: Web port (first free from 7000 if ``None``).
        open_browser: Open the page in the default browser.
        speed: Live playback rate (> 0).
        timeout: Seconds to keep the viewer up after playback; ``None`` waits for Enter
            (returns at once when standard input is not interactive).
        html: Also write the offline HTML to this path.
        fps: Frame rate of live playback and of the animation.
        ghost: Draw the ghost of the desired motion.
        out: Where messages go (``print``-like).

    Returns:
        Why the wait ended: ``"enter"``, ``"interrupt"``, ``"timeout"`` or ``"no-input"``.
    """
    from adaptrack.viz.offline import frame_samples
    from adaptrack.viz.playback import check_trajectory

    times, q, q_d = check_trajectory(times, q, q_d, robot.model.nv)
    if html is not None:
        path = write_html(html, robot, times, q, q_d, payload_schedule, fps=fps, ghost=ghost)
        out(f"wrote {path}")
    with ViewerServer(host=host, port=port) as server:
        out(f"meshcat viewer: {server.url}")
        scene = RobotScene(
            server.vis, robot, ghost=ghost, payload_schedule=payload_schedule, frame_q=frame_samples(q, q_d)
        )
        scene.set_paths(q, q_d)
        if open_browser and server.open_browser():
            time.sleep(1.5)  # let the page connect before live playback
        try:
            play(scene, times, q, q_d, speed=speed, fps=fps)
        except KeyboardInterrupt as exc:
            if getattr(exc, "signum", signal.SIGINT) != signal.SIGINT:
                raise  # SIGTERM / SIGHUP turned into an exception by the CLI: the run must end
            return "interrupt"
        record_animation(scene, times, q, q_d, fps=fps, play=True)
        how = (
            "Enter or Ctrl-C"
            if timeout is None
            else (f"Enter, Ctrl-C or {timeout:g} s" if math.isfinite(timeout) else "Enter or Ctrl-C")
        )
        return server.wait(timeout, prompt=f"animation loaded; press {how} to stop the viewer")
