"""The estimates figure: the controller under test's estimates (solid) against the truth (dashed).

Grouped by kind with units (mass, first moments, inertias, friction, ...), each marked by what
the run's data determine (the adaptation's time constants, :func:`adaptation_time_constants`).
"""

from __future__ import annotations

import math

import numpy as np

from adaptrack.outputs.figure_spec import FigureSpec, PanelSpec, TraceSpec, decimate, signal_rows
from adaptrack.outputs.figures.registry import FigureContext, FigureEntry, register_figure

__all__ = ["adaptation_time_constants", "estimates_figure", "lumped_definition", "parameter_group"]

_LINES_PER_PANEL = 7
_PARAM_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_G = 9.81

_KINDS = {  # suffix -> (group, unit)
    "m": ("mass", "kg"),
    "mc_x": ("first moments m c", "kg m"),
    "mc_y": ("first moments m c", "kg m"),
    "mc_z": ("first moments m c", "kg m"),
    "I_xx": ("inertias", "kg m^2"),
    "I_xy": ("inertias", "kg m^2"),
    "I_yy": ("inertias", "kg m^2"),
    "I_xz": ("inertias", "kg m^2"),
    "I_yz": ("inertias", "kg m^2"),
    "I_zz": ("inertias", "kg m^2"),
    "viscous": ("viscous friction", "N m s/rad"),
    "coulomb": ("Coulomb friction", "N m"),
    "armature": ("armature", "kg m^2"),
}


def parameter_group(parameterization, k: int) -> tuple[str, str | None]:
    """Group and unit of adapted parameter ``k`` (unit ``None``: a combination of mixed units).

    Named parameters carry the unit of their kind. A lumped combination's coefficients may carry
    units that their numbers do not show (the textbook's a3 = l1 (m c) with l1 = 1 m), so its
    unit is its terms' unit "x coeff" (the coefficients' own unit), except first moments
    scaled by g, a gravity torque in N m (the lesson's h = m g l). A base parameter that is one
    parameter of the full vector carries its unit; a regrouped one is a combination.
    """
    names = parameterization.names
    kind = parameterization.kind
    if kind not in ("lumped", "base"):
        return _KINDS.get(names[k].rsplit(".", 1)[-1], ("other", None))
    row = parameterization.reading[k]
    full = parameterization.space.names
    terms = [(full[i].rsplit(".", 1)[-1], float(row[i])) for i in np.flatnonzero(row)]
    kinds = {_KINDS.get(s, ("other", None)) for s, _ in terms}
    if kind == "base":
        if len(terms) == 1 and abs(abs(terms[0][1]) - 1.0) < 1e-12:
            return _KINDS.get(terms[0][0], ("other", None))
        return "base parameters (regrouped)", None
    if len(kinds) == 1:
        group, unit = next(iter(kinds))
        if unit == "kg m" and all(abs(abs(c) - _G) < 0.02 for _, c in terms):
            return "gravity torque g m c", "N m"
        if unit is not None:
            return f"lumped {group}", f"{unit} x coeff"
    return "lumped combinations", None


def lumped_definition(parameterization, k: int, width: int = 28) -> str:
    """``"J = 1 link.I_yy"``: what lumped parameter ``k`` combines (shortened to ``width``)."""
    row = parameterization.reading[k]
    full = parameterization.space.names
    text = " + ".join(f"{row[i]:g} {full[i]}" for i in np.flatnonzero(row)).replace("+ -", "- ")
    text = f"{parameterization.names[k]} = {text}"
    return text if len(text) <= width else text[: width - 3] + "..."


def _fixed_links(robot, body: str) -> list[str]:
    """Links rigidly attached to ``body`` (merged into its inertia by the URDF parser)."""
    import pinocchio as pin

    model = robot.model
    joint = next((f.parentJoint for f in model.frames if f.name == body and f.type == pin.FrameType.BODY), None)
    if joint is None:
        return []
    return [f.name for f in model.frames if f.parentJoint == joint and f.type == pin.FrameType.BODY and f.name != body]


def adaptation_time_constants(
    information: np.ndarray | None, gamma: np.ndarray | None, duration: float, share: float = 0.25
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    r"""Time constants of the adaptation, per mode and per estimate.

    With the closed loop settled, :math:`s \approx K_D^{-1} YP\tilde\phi`, and the gradient law
    :math:`\dot{\hat\phi} = -\Gamma (YP)^T s` gives :math:`\dot{\tilde\phi} \approx -\Gamma
    (YP)^T K_D^{-1} (YP)\tilde\phi`. Averaged over the run (duration :math:`T`) its modes are
    the eigenvectors :math:`w_k` of :math:`\Gamma^{1/2} F \Gamma^{1/2} / T`, with :math:`F =`
    :attr:`Diagnostics.information_matrix <adaptrack.sim.results.Diagnostics.information_matrix>`,
    and their time constants the inverse eigenvalues :math:`1/r_k`. An estimate belongs to the
    excited modes that hold at least ``share`` of its (:math:`\Gamma^{-1/2}`-scaled) direction;
    its time constant is the slowest of them.

    Args:
        information: :math:`F`, shape (p, p), or ``None``.
        gamma: The adaptation gain :math:`\Gamma`, shape (p, p), or ``None`` (laws without one).
        duration: :math:`T` [s].
        share: Share of a direction that makes a mode count for an estimate.

    Returns:
        ``(per_estimate, modes, unexcited)``: time constants [s] per estimate over the modes
        the run excites, shape (p,) (``inf``: none); of the modes in increasing order, shape
        (p,) (``inf``: not excited); and the share of each estimate's direction that the run
        does not excite at all, shape (p,) (> 0: the estimate is determined only in
        combination with others, if at all); ``None`` without the data.
    """
    if information is None or gamma is None or not duration > 0:
        return None
    gamma = np.asarray(gamma, float)
    if gamma.shape != information.shape or not (np.all(np.isfinite(information)) and np.all(np.isfinite(gamma))):
        return None
    mu_g, v_g = np.linalg.eigh(0.5 * (gamma + gamma.T))
    root = v_g @ np.diag(np.sqrt(np.clip(mu_g, 0.0, None))) @ v_g.T
    rates, w = np.linalg.eigh(root @ (0.5 * (information + information.T)) @ root / duration)
    top = float(rates[-1]) if rates.size and rates[-1] > 0 else 1.0
    with np.errstate(divide="ignore"):
        tau = np.where(rates > 1e-12 * top, 1.0 / np.maximum(rates, 1e-300), np.inf)
    directions = np.linalg.solve(root, np.eye(len(rates)))  # column i: Gamma^-1/2 e_i
    directions /= np.linalg.norm(directions, axis=0, keepdims=True)
    shares = (w.T @ directions) ** 2  # (mode, estimate)
    excited = np.isfinite(tau)
    unexcited_share = np.sum(shares[~excited], axis=0)
    per_estimate = np.empty(len(tau))
    for i in range(len(tau)):
        counted = excited & (shares[:, i] >= share)
        if counted.any():
            per_estimate[i] = np.max(tau[counted])
        elif excited.any() and unexcited_share[i] < 0.999:
            per_estimate[i] = tau[excited][np.argmax(shares[excited, i])]
        else:
            per_estimate[i] = np.inf
    return per_estimate, np.sort(tau), unexcited_share


def _seconds(t: float) -> str:
    if not math.isfinite(t):
        return "inf"
    return f"{t:.0f} s" if t >= 10 else f"{t:.2g} s"


def estimates_figure(context: FigureContext) -> FigureSpec | str:
    """The estimates of the controller under test against the truth, by kind with units.

    Each estimate is marked by what the run's data determine (:func:`adaptation_time_constants`);
    the reason it does not apply when the controller under test adapts nothing.
    """
    main, parameterization, robot = context.main, context.parameterization, context.robot
    name, events, max_points, gamma = context.name, context.events, context.max_points, context.gamma
    if main.theta_hat is None or not main.theta_hat.size:
        return "the controller under test has no estimates (it does not adapt)"
    p = main.theta_hat.shape[1]
    names = list(main.parameter_names)
    groups: dict[str, list[int]] = {}
    units: dict[str, str | None] = {}
    for k in range(p):
        if parameterization is not None and parameterization.size == p:
            group, unit = parameter_group(parameterization, k)
        else:
            group, unit = _KINDS.get(names[k].rsplit(".", 1)[-1], ("estimates", None))
        groups.setdefault(group, []).append(k)
        units[group] = unit
    diagnostics = main.diagnostics
    duration = float(main.time[-1] - main.time[0]) if main.time.size else 0.0
    constants = (
        adaptation_time_constants(getattr(diagnostics, "information_matrix", None), gamma, duration)
        if diagnostics is not None
        else None
    )
    bounds = [0.0, *[t for t in main.event_times if 0 < t < duration], duration]
    longest_phase = max(b - a for a, b in zip(bounds[:-1], bounds[1:])) if duration > 0 else 0.0
    marks = None
    if constants is not None:
        marks = [
            "not excited"
            if u > 0.999 or not math.isfinite(t)
            else "not determined alone"
            if u >= 0.25
            else f"slow: tau {_seconds(t)}"
            if t > longest_phase / 3
            else ""
            for t, u in zip(constants[0], constants[2])
        ]
    bodies = {n.split(".", 1)[0] for n in names if "." in n}
    short = len(bodies) == 1 and all("." in n for n in names)
    panels = []
    for group, members in groups.items():
        for start in range(0, len(members), _LINES_PER_PANEL):
            chunk = members[start : start + _LINES_PER_PANEL]
            unit = units[group]
            panel = PanelSpec(f"{group} [{unit}]" if unit else f"{group} [mixed units]")
            for c, k in enumerate(chunk):
                color = _PARAM_COLORS[c % len(_PARAM_COLORS)]
                label = names[k].split(".", 1)[1] if short else names[k]
                if parameterization is not None and parameterization.kind == "lumped" and parameterization.size == p:
                    label = lumped_definition(parameterization, k)
                mark = f" ({marks[k]})" if marks is not None and marks[k] else ""
                x, y = decimate(main.time, signal_rows(main, "theta_hat", k), max_points)
                panel.traces.append(TraceSpec(f"{label}{mark}", x, y, color, width=1.4, role="estimate"))
                if main.theta_true is not None:
                    x, y = decimate(main.time, signal_rows(main, "theta_true", k), max_points)
                    panel.traces.append(
                        TraceSpec(f"{label} true", x, y, color, dash=True, width=1.0, role="truth", legend=False)
                    )
            if main.theta_true is not None:
                panel.traces.append(
                    TraceSpec(
                        "true values (dashed)", np.zeros(0), np.zeros(0), "#555555", dash=True, width=1.0, role="key"
                    )
                )
            panels.append(panel)
    caption = ["solid: estimate, dashed: true value; inertias about the joint frame origin"]
    if constants is not None:
        caption.append(
            f"adaptation time constants {_seconds(constants[1][0])} to {_seconds(constants[1][-1])}"
            f" (Gamma and int (YP)^T K_D^-1 (YP) dt); marked: estimates the run does not excite, or only"
            f" in combination with others (a quarter or more of them unexcited), or in a mode slower than 1/3 of"
            + (
                f" the longest payload phase ({longest_phase:.3g} s)"
                if len(bounds) > 2
                else f" the run ({longest_phase:.3g} s)"
            )
        )
    if (
        short
        and robot is not None
        and parameterization is not None
        and parameterization.kind in ("payload_only", "subset", "full")
    ):
        body = next(iter(bodies))
        fixed = [f for f in _fixed_links(robot, body) if f != body]
        if fixed:
            caption.append(
                f"true: {body} with the links fixed to it ({', '.join(fixed)}) and the payload while attached"
            )
    title = f"{name}: estimates of {next(iter(bodies))}" if short else f"{name}: parameter estimates"
    return FigureSpec("estimates", title, panels, events, caption="; ".join(caption))


register_figure(
    FigureEntry(
        "estimates",
        estimates_figure,
        order=60,
        description="estimates against the truth, by kind with units",
        main_only=True,
    )
)
