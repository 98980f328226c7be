r"""The error figure: :math:`e_j = q_j - q_{d,j}` per joint and :math:`\|e\|` on a log scale."""

from __future__ import annotations

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, positive
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["error_figure"]


def error_figure(context: FigureContext) -> FigureSpec:
    """Tracking error of every controller per joint, then its Euclidean norm (log)."""
    joints = context.joints
    panels = [
        PanelSpec(f"e {joint} [{context.joint_unit(j)}]", context.controller_traces("e", j))
        for j, joint in enumerate(joints)
    ]
    units = {context.joint_unit(j) for j in range(len(joints))}
    unit = context.joint_unit(0) if len(units) == 1 else "SI"
    panels.append(
        PanelSpec(
            f"||e|| [{unit}]",
            context.controller_traces("e", transform=lambda e: positive(np.linalg.norm(e, axis=1))),
            log=True,
        )
    )
    return FigureSpec(
        "error",
        f"{context.name}: tracking error e = q - q_d",
        panels,
        context.events,
        caption="per joint, then its Euclidean norm on a log scale",
    )


register_figure(FigureEntry("error", error_figure, order=20, description="tracking error e per joint and ||e||"))
