r"""The Lyapunov figure: :math:`\|s\|` (log) and, where it is defined, :math:`V(t)` (log)."""

from __future__ import annotations

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, positive
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["lyapunov_figure"]


def lyapunov_figure(context: FigureContext) -> FigureSpec:
    """The sliding variable's norm and the Lyapunov function of every controller (why not, where absent)."""
    results, joints, parameterization = context.results, context.joints, context.parameterization
    units = {context.joint_unit(j) for j in range(len(joints))}
    unit = context.joint_unit(0, 1) if len(units) == 1 else "SI"
    s_panel = PanelSpec(
        f"||s|| [{unit}]",
        context.controller_traces("s", transform=lambda s: positive(np.linalg.norm(s, axis=1))),
        log=True,
    )
    v_panel = PanelSpec("V [J]", context.controller_traces("V", transform=positive), log=True)
    fixed = [label for label, r in results.items() if r.V is None and r.theta_hat is None]
    outside = [label for label, r in results.items() if r.V is None and r.theta_hat is not None]
    reasons = []
    if fixed:
        reasons.append("V not defined for " + ", ".join(fixed) + ": not adaptive (no parameter error term)")
    if outside:
        reasons += [
            f"V not computed for {label}: "
            + (getattr(results[label], "V_note", None) or "the plant's parameters lie outside its parameterization")
            for label in outside
        ]
    v_panel.note = "; ".join(reasons)
    # the law's state is the adapted vector phi (theta itself only for the full parameterization)
    full = parameterization is None or parameterization.kind == "full"
    tilde = "θ̃ = θ̂ − θ" if full else "φ̃ = φ̂ − φ, the error of the adapted parameters φ"
    symbol = tilde.split(" ", 1)[0]
    return FigureSpec(
        "lyapunov",
        f"{context.name}: sliding variable s = de + Lambda e and Lyapunov function V",
        [s_panel, v_panel],
        context.events,
        caption=f"V = 1/2 s^T M s + 1/2 {symbol}^T Gamma^-1 {symbol}, {tilde}",
    )


register_figure(FigureEntry("lyapunov", lyapunov_figure, order=30, description="||s|| and the Lyapunov function V"))
