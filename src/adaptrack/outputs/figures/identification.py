r"""The identification figure: the parameter error where the data can see it, and the excitation.

Parameter-error norms in the identifiable subspace and in what the run excited (log), and the
excitation :math:`\lambda_{\min}` of the windowed :math:`\int Y^TY\,dt` (log), of the
controller under test alone.

Its ranks are those of the adapted parameterization (:func:`adapted_ranks`), which the report's
notes on the estimates use too.
"""

from __future__ import annotations

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, TraceSpec, decimate, positive
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["adapted_ranks", "identification_figure"]


def adapted_ranks(
    parameterization, robot, information: np.ndarray | None, *, seed: int = 0
) -> tuple[int | None, int | None]:
    r"""Ranks of the adapted parameterization: identifiable at all, and excited by this run.

    The identification figure's errors :math:`\|K\tilde\theta\|` and :math:`\|\Pi\tilde\theta\|`
    are computed in the robot's full parameter vector, where the adapted error is
    :math:`\tilde\theta = P\tilde\phi` (:math:`P`: the parameterization's basis). Their ranks are
    those of :math:`YP` over every state (the combinations of the adapted parameters that any
    motion shows in the torques) and over this run (of :math:`F = \int (YP)^T K_D^{-1} (YP)\,dt`,
    :attr:`Diagnostics.information_matrix <adaptrack.sim.results.Diagnostics.information_matrix>`),
    never more than the number of adapted parameters.

    Args:
        parameterization: The adapted :class:`~adaptrack.model.parameters.Parameterization`, or ``None``.
        robot: The nominal :class:`~adaptrack.model.robots.Robot`, or ``None``.
        information: :math:`F`, shape (p, p), or ``None``.
        seed: Seed of the random states of the identifiable rank (it does not depend on it).

    Returns:
        ``(identifiable, excited)``; ``None`` where the inputs are missing.
    """
    identifiable = excited = None
    if information is not None and information.size and np.all(np.isfinite(information)):
        eig = np.linalg.eigvalsh(0.5 * (information + information.T))
        top = float(eig[-1]) if eig[-1] > 0 else 0.0
        excited = int(np.count_nonzero(eig > 1e-12 * top)) if top > 0 else 0
    if parameterization is not None:
        if parameterization.kind == "base":
            identifiable = int(parameterization.size)  # base parameters are identifiable by construction
        elif robot is not None:
            from adaptrack.model.regressor import Dynamics

            model = robot.model
            dyn = Dynamics.for_space(model, parameterization.space)
            rng = np.random.default_rng(seed)
            count = max(8, int(np.ceil(3 * parameterization.size / max(model.nv, 1))) + 4)
            lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
            upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
            rows = []
            for _ in range(count):
                q = rng.uniform(lower, upper)
                dq, dq_r, ddq_r = rng.standard_normal((3, model.nv))
                rows.append(parameterization.adapted_regressor(dyn.slotine_li_regressor(q, dq, dq_r, ddq_r)))
            stack = np.vstack(rows)
            scale = np.linalg.norm(stack, axis=0)
            stack = stack / np.where(scale > 0, scale, 1.0)
            s = np.linalg.svd(stack, compute_uv=False)
            identifiable = int(np.count_nonzero(s > 1e-9 * s[0])) if s.size and s[0] > 0 else 0
    return identifiable, excited


def identification_figure(context: FigureContext) -> FigureSpec | str:
    """Parameter error (identifiable, excited) and excitation of the controller under test's run.

    The ranks in the legend are those of the context's parameterization and robot
    (:func:`adapted_ranks`); the reason it does not apply when the run has no diagnostics.
    """
    main, max_points, parameterization = context.main, context.max_points, context.parameterization
    d = main.diagnostics
    if d is None:
        return "no diagnostics (outputs.diagnostics is off)"
    p = main.theta_hat.shape[1] if main.theta_hat is not None else None
    identifiable, excited = adapted_ranks(parameterization, context.robot, d.information_matrix)
    of = f" of {p}" if p is not None else ""
    err = PanelSpec("parameter error [SI, mixed]", log=True)
    for label, y, color in (
        (
            "‖K θ̃‖ identifiable" + (f" (rank {identifiable}{of})" if identifiable is not None else ""),
            d.identifiable_error,
            "#1f77b4",
        ),
        (
            "‖Π θ̃‖ excited by this run" + (f" (rank {excited}{of})" if excited is not None else ""),
            d.excited_error,
            "#ff7f0e",
        ),
    ):
        x, yd = decimate(d.time, positive(y), max_points)
        err.traces.append(TraceSpec(label, x, yd, color, width=1.3, role="estimate"))
    exc = PanelSpec("lambda_min(int (YP)^T(YP) dt) [SI]", log=True)
    x, y = decimate(d.time, positive(d.excitation_min_eig), max_points)
    exc.traces.append(TraceSpec(f"lambda_min, {d.window:g} s window", x, y, "#2ca02c", width=1.3, role="estimate"))
    if d.time.size and d.time[-1] > d.window:
        exc.note = f"the first {d.window:g} s fill the window"
    return FigureSpec(
        "identification",
        f"{context.name}: parameter error and excitation",
        [err, exc],
        context.events,
        caption="θ̃ = θ̂ − θ: the error of the estimates in the robot's full parameter vector;"
        " K: the robot's base-parameter map (what any motion shows in the torques);"
        " Π: projector on the row space of this run's regressor (what this run shows);"
        + (f" ranks: of the {p} adapted parameters' regressor YP" if p is not None else ""),
    )


register_figure(
    FigureEntry(
        "identification",
        identification_figure,
        order=70,
        description="parameter error where the data see it, and the excitation",
        main_only=True,
    )
)
