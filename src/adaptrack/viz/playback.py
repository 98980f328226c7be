"""Playback of a trajectory in a :class:`~adaptrack.viz.scene.RobotScene`: live and recorded."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from adaptrack.viz.scene import RobotScene, VizError

__all__ = ["check_trajectory", "play", "record_animation", "resample"]


def check_trajectory(times, q, q_d=None, nv: int | None = None):
    """Validate and convert a trajectory.

    Args:
        times: Sample times (N,), seconds, non-decreasing.
        q: Actual joint positions (N, nv).
        q_d: Desired joint positions (N, nv) or ``None``.
        nv: Expected number of joints.

    Returns:
        ``(times, q, q_d)`` as float arrays (``q_d`` may be ``None``).

    Raises:
        VizError: On inconsistent shapes, NaNs or decreasing times.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q.reshape(-1, 1)
    if q.shape[0] != times.shape[0] or times.shape[0] == 0:
        raise VizError(f"times has {times.shape[0]} samples but q has shape {q.shape}")
    if nv is not None and q.shape[1] != nv:
        raise VizError(f"q has {q.shape[1]} columns, the robot has nv={nv}")
    if q_d is not None:
        q_d = np.asarray(q_d, dtype=float)
        if q_d.ndim == 1:
            q_d = q_d.reshape(-1, 1)
        if q_d.shape != q.shape:
            raise VizError(f"q_d has shape {q_d.shape}, q has shape {q.shape}")
    if np.any(np.diff(times) < 0):
        raise VizError("times must be non-decreasing")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))):
        raise VizError("times and q must be finite")
    return times, q, q_d


def resample(times, values, t_new) -> np.ndarray:
    """Linear interpolation of ``values`` (N, n) sampled at ``times`` (N,) at ``t_new`` (M,)."""
    values = np.asarray(values, dtype=float)
    return np.column_stack([np.interp(t_new, times, values[:, j]) for j in range(values.shape[1])])


def record_animation(
    scene: RobotScene,
    times,
    q,
    q_d=None,
    *,
    fps: float = 30.0,
    play: bool = True,
    repetitions: int = 1,
    send: bool = True,
):
    """Record a meshcat ``Animation`` of the trajectory and (optionally) load it in the viewer.

    The animation time is ``times - times[0]`` (seconds). Robot and ghost nodes get position
    and quaternion tracks, payload nodes also a boolean ``visible`` track (discrete keys), so
    a payload shows only while attached, when playing and when scrubbing alike. The viewer's
    "Animations" panel has play / pause / reset and a time scrubber.

    Args:
        scene: The scene to animate.
        times: Sample times (N,), seconds.
        q: Actual joint positions (N, nv).
        q_d: Desired joint positions (N, nv) for the ghost; ``q`` if ``None``.
        fps: Frame rate of the recording (frames are linearly interpolated), 1 to 120.
        play: Start playing as soon as the viewer loads the animation.
        repetitions: How many times the viewer plays it.
        send: Send it to ``scene.vis`` (``set_animation``).

    Returns:
        The ``meshcat.animation.Animation``.
    """
    from meshcat.animation import Animation

    times, q, q_d = check_trajectory(times, q, q_d, scene.model.nv)
    fps = float(min(max(fps, 1.0), 120.0))
    duration = float(times[-1] - times[0])
    n_frames = int(math.floor(duration * fps + 1e-9)) + 1
    t_rel = np.arange(n_frames) / fps
    if t_rel[-1] < duration - 1e-9:  # keep the very last sample
        t_rel = np.append(t_rel, duration)
    t_abs = times[0] + t_rel
    q_f = resample(times, q, t_abs)
    qd_f = resample(times, q_d, t_abs) if q_d is not None else q_f

    anim = Animation(default_framerate=fps)
    for k, t in enumerate(t_abs):
        frame_index = float(t_rel[k] * fps)  # meshcat keys are in frames of the clip's fps
        with anim.at_frame(scene.root, frame_index) as frame:
            for node, m in scene.transforms(q_f[k], qd_f[k]).items():
                frame[node].set_transform(m)
            for node, visible in scene.visibility(float(t)).items():
                frame[node].set_property("visible", "boolean", bool(visible))
    if send:
        scene.reset_live_visibility()
        scene.vis.set_animation(anim, play=play, repetitions=repetitions)
    return anim


def play(
    scene: RobotScene,
    times,
    q,
    q_d=None,
    *,
    speed: float = 1.0,
    fps: float = 30.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    should_stop: Callable[[], bool] | None = None,
) -> int:
    """Play the trajectory live at real time x ``speed`` by sending node transforms.

    Frames are dropped when sending falls behind, so the wall-clock duration is about
    ``(times[-1] - times[0]) / speed``.

    Args:
        scene: The scene.
        times: Sample times (N,), seconds.
        q: Actual joint positions (N, nv).
        q_d: Desired joint positions (N, nv), or ``None``.
        speed: Playback rate (> 0); 2.0 plays twice as fast as real time.
        fps: Maximum number of updates per wall-clock second.
        clock: Monotonic clock (s), for tests.
        sleep: Sleep function, for tests.
        should_stop: Polled every frame; playback ends when it returns True.

    Returns:
        Number of frames sent.
    """
    if not speed > 0:
        raise VizError(f"speed must be > 0, got {speed}")
    times, q, q_d = check_trajectory(times, q, q_d, scene.model.nv)
    t0, t_end = float(times[0]), float(times[-1])
    period = 1.0 / max(fps, 1.0)
    start = clock()
    sent = 0
    while True:
        t = min(t0 + (clock() - start) * speed, t_end)
        qk = resample(times, q, [t])[0]
        qdk = resample(times, q_d, [t])[0] if q_d is not None else None
        scene.set_state(t, qk, qdk)
        sent += 1
        if t >= t_end or (should_stop is not None and should_stop()):
            return sent
        next_wall = start + (sent * period)
        delay = next_wall - clock()
        if delay > 0:
            sleep(min(delay, period))
