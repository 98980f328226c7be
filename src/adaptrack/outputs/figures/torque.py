r"""The torque figure: :math:`\tau_j` per joint, scaled to the data, against the URDF effort limits.

An effort limit :math:`\pm\tau_{\max,j}` is drawn on a side where a torque comes near it
(:data:`LIMIT_NEAR`); the panel's note gives the share otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, TraceSpec
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["LIMIT_NEAR", "torque_figure", "torque_panel"]

#: An effort limit is drawn when a torque reaches this share of it (else the panel would be a
#: flat line between two far limits); the panel's note gives the share otherwise.
LIMIT_NEAR = 0.5


def torque_panel(
    joint: str, unit: str, traces: list[TraceSpec], limit: float, t_end: float, with_robot: bool
) -> PanelSpec:
    """One joint's torques, scaled to the data, with the effort limit where the data come near it.

    Args:
        joint: Joint name.
        unit: Effort unit (``"N m"``, ``"N"``).
        traces: The controllers' torque traces (decimated min/max: their extremes are the data's).
        limit: The URDF effort limit [unit] (NaN, 0 or huge: none).
        t_end: Duration [s] (the limit lines span it).
        with_robot: The robot is known (else the note says limits need it).
    """
    panel = PanelSpec(f"tau {joint} [{unit}]", traces)
    finite = [tr.y[np.isfinite(tr.y)] for tr in traces]
    finite = [v for v in finite if v.size]
    lo = min((float(v.min()) for v in finite), default=0.0)
    hi = max((float(v.max()) for v in finite), default=0.0)
    peak = max(abs(lo), abs(hi))
    if not (math.isfinite(limit) and 0 < limit < 1e9):
        panel.note = "no effort limit in the URDF" if with_robot else "effort limits need the robot"
    else:
        share = f"peak {100 * peak / limit:.0f} %"
        drawn = [sign for sign in (1.0, -1.0) if sign * (hi if sign > 0 else lo) >= LIMIT_NEAR * limit]
        for k, sign in enumerate(drawn):
            panel.traces.append(
                TraceSpec(
                    f"effort limit +-{limit:g} {unit} ({share})" if k == 0 else "",
                    np.array([0.0, t_end]),
                    np.array([sign * limit, sign * limit]),
                    "#000000",
                    dash=True,
                    width=1.0,
                    role="limit",
                )
            )
            lo, hi = (min(lo, -limit), hi) if sign < 0 else (lo, max(hi, limit))
        if not drawn:
            panel.note = (
                f"effort limit +-{limit:g} {unit} not drawn: the peak |tau| is {100 * peak / limit:.0f} % of it"
            )
    if hi > lo:
        margin = 0.06 * (hi - lo)
        panel.y_range = (lo - margin, hi + margin)
    return panel


def torque_figure(context: FigureContext) -> FigureSpec:
    """Applied torques of every controller per joint, with the URDF effort limits (:func:`torque_panel`)."""
    model = context.model
    limits = np.asarray(model.effortLimit, float) if model is not None else None
    panels = [
        torque_panel(
            joint,
            context.joint_unit(j, 2),
            context.controller_traces("tau", j),
            float(limits[j]) if limits is not None and j < limits.size else math.nan,
            context.t_end,
            context.robot is not None,
        )
        for j, joint in enumerate(context.joints)
    ]
    return FigureSpec(
        "torque",
        f"{context.name}: applied joint torques",
        panels,
        context.events,
        caption="scaled to the torques; dashed: the URDF effort limit, drawn on a side where a"
        f" torque reaches {100 * LIMIT_NEAR:.0f} % of it (peak: largest |tau| of any controller,"
        " % of the limit)",
    )


register_figure(FigureEntry("torque", torque_figure, order=40, description="applied torques against the effort limits"))
