r"""The tracking figure: :math:`q_j(t)` per joint over the desired :math:`q_{d,j}`.

The desired motion is drawn wide and light underneath, so that a controller tracking it well
stays visible on top.
"""

from __future__ import annotations

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, TraceSpec
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["tracking_figure"]


def tracking_figure(context: FigureContext) -> FigureSpec:
    """Joint positions of every controller against the desired ones, one panel per joint."""
    panels = []
    for j, joint in enumerate(context.joints):
        x, y = context.joint_series(context.main, "q_d", j)
        desired = TraceSpec("desired q_d", x, y, "#b0b0b0", width=4.0, role="desired")
        panels.append(PanelSpec(f"{joint} [{context.joint_unit(j)}]", [desired, *context.controller_traces("q", j)]))
    return FigureSpec(
        "tracking",
        f"{context.name}: joint positions q against the desired q_d",
        panels,
        context.events,
        caption="grey band: desired q_d; lines: actual q of each controller",
    )


register_figure(FigureEntry("tracking", tracking_figure, order=10, description="joint positions q against q_d"))
