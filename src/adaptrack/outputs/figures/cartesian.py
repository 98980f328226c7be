"""The Cartesian figure: the end-effector position error p(q) - p(q_d) of every controller.

Every sample's error, computed by blocks and decimated min/max per bucket like the other
figures (a short excursion is drawn, not skipped); the forward kinematics run in one C++ call
per block when the native bridge is built (:meth:`adaptrack.engines.native_bridge.Bridge.frame_positions`,
bit-identical to Pinocchio's Python calls), else from Python.
"""

from __future__ import annotations

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, TraceSpec, decimate_columns, positive
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["cartesian_figure"]


def cartesian_figure(context: FigureContext) -> FigureSpec | str:
    """End-effector position error [mm] of each controller's run, from forward kinematics of q and q_d.

    The reason it does not apply without a robot, or for joints whose configuration is not
    their velocity's size.
    """
    robot, results, colors, max_points = context.robot, context.results, context.colors, context.max_points
    if robot is None:
        return "the end-effector kinematics need the robot"
    import pinocchio as pin

    model = robot.model
    if model.nq != model.nv:  # joints with nq != nv (continuous, free) would need their own embedding
        return "joints whose configuration is not their velocity's size (nq != nv)"
    data = model.createData()
    frame = model.getFrameId(robot.end_effector)

    from adaptrack.engines.native import bridge

    native = bridge()  # the native bridge when built: ~20x faster than a Python loop over the samples
    fk, place = pin.forwardKinematics, pin.updateFramePlacement

    def positions(q):
        if native is not None:
            return native.frame_positions(model, data, q, frame)
        out = np.empty((len(q), 3))
        for k, qk in enumerate(q):
            fk(model, data, qk)
            out[k] = place(model, data, frame).translation
        return out

    # p(q_d) by block, kept for the next controller (every one tracks the same q_d): 24 bytes per
    # sample while this figure is computed
    desired: dict[tuple[int, int], np.ndarray] = {}

    def error_rows(result):  # rows a:b of [x, y, z, |p - p_d|] [mm], by blocks (no full-length error array)
        def rows(a, b):
            if (a, b) not in desired:
                desired[a, b] = positions(np.asarray(result.q_d[a:b]))
            error_mm = 1e3 * (positions(result.q[a:b]) - desired[a, b])
            return np.column_stack([error_mm, np.linalg.norm(error_mm, axis=1)])

        return rows

    axes = ["x", "y", "z"]
    panels = [PanelSpec(f"{a} error [mm]") for a in axes] + [PanelSpec("|p - p_d| [mm]", log=True)]
    for label, result in results.items():
        if not len(result.time):
            continue
        # min/max per bucket, as the other figures: a short excursion is drawn, not skipped
        series = decimate_columns(result.time, error_rows(result), max_points)
        for a in range(3):
            t, y = series[a]
            panels[a].traces.append(TraceSpec(label, t, y, colors[label], group=label))
        t, y = series[3]
        panels[3].traces.append(TraceSpec(label, t, positive(y), colors[label], group=label))
    return FigureSpec(
        "cartesian",
        f"{context.name}: end-effector position error p(q) - p(q_d) at {robot.end_effector}",
        panels,
        context.events,
        caption="world frame, millimetres; forward kinematics of the nominal model",
    )


register_figure(
    FigureEntry("cartesian", cartesian_figure, order=50, description="end-effector position error p(q) - p(q_d)")
)
