"""Every controller's arm in the report's 3-D view: node poses from each controller's q.

meshcat's recorded animation moves the arm of the controller under test; the page applies these
poses after it, for whichever controller is chosen, from forward kinematics of the kinematic
model alone (no second set of meshes).
"""

from __future__ import annotations

import base64
import math

import numpy as np

__all__ = ["arm_poses", "rotation_quaternions", "series_b64"]


def series_b64(values: np.ndarray) -> str:
    """Values as little-endian float32, base64 (NaN: a gap); the page decodes them with ``Float32Array``.

    Seven significant digits (the charts' hover shows five); no per-value formatting in Python.
    """
    return base64.b64encode(np.asarray(values, dtype="<f4").tobytes()).decode("ascii")


def rotation_quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` of rotation matrices, shape (..., 3, 3) -> (..., 4).

    Shepperd's method: from the largest of the trace and the diagonal terms, so that no
    division is by a small number.
    """
    R = np.asarray(R, float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    candidates = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    which = np.argmax(candidates, axis=-1)
    root = np.sqrt(np.maximum(np.take_along_axis(candidates, which[..., None], -1)[..., 0], 1e-300))
    half = 0.5 / root
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s21, s02, s10 = R[..., 2, 1] + R[..., 1, 2], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 0] + R[..., 0, 1]
    options = np.stack(
        [
            np.stack([d21 * half, d02 * half, d10 * half, 0.5 * root], -1),  # from the trace: w largest
            np.stack([0.5 * root, s10 * half, s02 * half, d21 * half], -1),  # x largest
            np.stack([s10 * half, 0.5 * root, s21 * half, d02 * half], -1),  # y largest
            np.stack([s02 * half, s21 * half, 0.5 * root, d10 * half], -1),  # z largest
        ],
        -2,
    )
    quat = np.take_along_axis(options, which[..., None, None], -2)[..., 0, :]
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)


def arm_poses(outcome, layout: dict, fps: float) -> dict:
    """Every controller's arm in the report's 3-D view: node poses at the animation's frames.

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        layout: :meth:`RobotScene.arm_layout <adaptrack.viz.scene.RobotScene.arm_layout>` of the
            scene (its ``meta["arm"]``).
        fps: Frames per second (the animation's).

    Returns:
        ``{"times": frame times [s] (float32, base64), "nodes": paths, "poses": {controller:
        (frames, nodes, 7) position [m] and quaternion (x, y, z, w), float32, base64},
        "held": {controller: last finite time [s]}}``; a controller that diverged holds its
        last finite pose.
    """
    import pinocchio as pin

    model = outcome.prepared.robot.model
    data = model.createData()
    main = outcome.main
    start = float(main.time[0])
    # to the end of the longest run: a controller under test that diverged early leaves the others to watch
    end = max(float(r.time[-1]) for r in outcome.results.values() if r.time.size)
    duration = end - start
    times = start + np.append(np.arange(int(math.floor(duration * fps + 1e-9)) + 1) / fps, duration)
    times = np.unique(np.minimum(times, end))
    joints = [int(node[1]) for node in layout["nodes"]]
    placements = np.array([np.asarray(node[2], float).reshape(4, 4) for node in layout["nodes"]]).reshape(-1, 4, 4)
    poses: dict[str, str] = {}
    held: dict[str, float] = {}
    for name, result in outcome.results.items():
        q = np.asarray(result.q, float)
        finite = np.flatnonzero(np.all(np.isfinite(q), axis=1)) if q.size else np.zeros(0, int)
        if finite.size == 0:
            continue
        last = int(finite[-1])
        t_own, q_own = result.time[: last + 1], q[: last + 1]
        if name in outcome.diverged or t_own[-1] < times[-1] - 1e-9:
            held[name] = float(t_own[-1])
        q_frames = np.column_stack([np.interp(times, t_own, q_own[:, j]) for j in range(q_own.shape[1])])
        joint_frames = np.empty((times.size, len(joints), 4, 4))
        for f, q_t in enumerate(q_frames):
            pin.forwardKinematics(model, data, q_t)
            joint_frames[f] = [data.oMi[joint].homogeneous for joint in joints]
        nodes = joint_frames @ placements  # (frames, nodes, 4, 4)
        frames = np.concatenate([nodes[..., :3, 3], rotation_quaternions(nodes[..., :3, :3])], axis=-1)
        poses[name] = series_b64(frames.ravel())
    return {
        "times": series_b64(times - start),
        "nodes": [node[0] for node in layout["nodes"]],
        "poses": poses,
        "held": held,
    }
