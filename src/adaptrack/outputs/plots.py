r"""The plots of a run, as a control engineer reads them.

One set of figures serves the PNG files of a run folder, :meth:`RunOutcome.plot
<adaptrack.scenario.runner.RunOutcome.plot>` in a notebook and the interactive report page
(:mod:`adaptrack.outputs.report`): :func:`figure_specs` computes backend-free :class:`FigureSpec`
objects (decimated series, labels with units, payload events, limit lines, notes) and
:func:`render_matplotlib` / :func:`render_plots` draw them with matplotlib (Agg). Every time
figure shares its x axis [s]; every controller is drawn on the same axes; every panel has its
own legend; payload events are labelled vertical lines on every panel.

The figures (file stems):

``tracking``
    :math:`q_j(t)` per joint, the desired :math:`q_{d,j}` drawn wide and light underneath, so
    that a controller tracking it well stays visible on top.
``error``
    :math:`e_j = q_j - q_{d,j}` per joint and :math:`\|e\|` on a log scale.
``lyapunov``
    :math:`\|s\|` (log) and, where it is defined, :math:`V(t)` (log).
``torque``
    :math:`\tau_j` per joint against the URDF effort limits :math:`\pm\tau_{\max,j}`.
``cartesian``
    End-effector position error :math:`p(q) - p(q_d)` [mm] per axis and its norm (log).
``estimates``
    Estimates (solid) against the truth (dashed), grouped by kind with units (mass, first
    moments, inertias, friction, ...), each marked by what the run's data determine.
``identification``
    Parameter-error norms in the identifiable subspace and in what the run excited (log), and
    the excitation :math:`\lambda_{\min}` of the windowed :math:`\int Y^TY\,dt` (log).

matplotlib is imported by the renderer only, so the rest of the toolkit does not need it.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from adaptrack.outputs.figure_spec import (
    MAX_POINTS,
    Event,
    FigureSpec,
    PanelSpec,
    TraceSpec,
    controller_colors,
    decimate,
    decimate_columns,
    payload_events,
    positive,
    signal_rows,
)
from adaptrack.outputs.plot_cartesian import cartesian_figure
from adaptrack.outputs.plot_identification import identification_figure
from adaptrack.outputs.plot_torque import LIMIT_NEAR, torque_panel
from adaptrack.outputs.render import png_bytes, render_matplotlib

__all__ = [
    "ALL_PLOTS",
    "Event",
    "FigureSpec",
    "PanelSpec",
    "TraceSpec",
    "figure_specs",
    "plot_result",
    "render_matplotlib",
    "render_plots",
]

#: Figure stems in drawing order (``outputs.plots`` accepts these names).
ALL_PLOTS = ("tracking", "error", "lyapunov", "torque", "cartesian", "estimates", "identification")

_LINES_PER_PANEL = 7
_PARAM_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
_G = 9.81


def _joint_unit(model, j: int, derivative: int = 0) -> str:
    """Unit of joint ``j``'s position (derivative 0), velocity (1) or effort (2)."""
    prismatic = False
    if model is not None:
        for joint in model.joints[1:]:
            if joint.idx_v <= j < joint.idx_v + joint.nv:
                prismatic = "P" in joint.shortname().replace("Planar", "")
                break
    if derivative == 2:
        return "N" if prismatic else "N m"
    base = "m" if prismatic else "rad"
    return base if derivative == 0 else f"{base}/s"


# ----------------------------------------------------------------------------------------------
# parameter groups and units
# ----------------------------------------------------------------------------------------------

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


# ----------------------------------------------------------------------------------------------
# the figures
# ----------------------------------------------------------------------------------------------


def figure_specs(
    results,
    *,
    robot=None,
    payloads=(),
    parameterization=None,
    name: str = "run",
    which=ALL_PLOTS,
    max_points: int = MAX_POINTS,
    gamma=None,
) -> list[FigureSpec]:
    """The figures of a run, computed once for every renderer.

    Args:
        results: Controller name -> :class:`~adaptrack.sim.results.Result`; the first one is the
            controller under test (its estimates and diagnostics are drawn).
        robot: The nominal :class:`~adaptrack.model.robots.Robot` (effort limits, end-effector
            kinematics, units); without it the torque limits and the Cartesian figure are left
            out with a note.
        payloads: The plant's payload schedule (labels of the events); without it events are
            labelled "payload change".
        parameterization: The adapted :class:`~adaptrack.model.parameters.Parameterization` of the
            controller under test (groups, units, what the truth includes).
        name: Scenario name, in the titles.
        which: Figure stems to compute (see :data:`ALL_PLOTS`).
        max_points: Points per series at most (min/max decimation).
        gamma: Adaptation gain of the controller under test, shape (p, p) (which estimates
            converge slowly, :func:`adaptation_time_constants`), or ``None``.

    Returns:
        The figures, in :data:`ALL_PLOTS` order; a figure that does not apply (no estimates, no
        diagnostics) is absent.
    """
    results = dict(results)
    if not results:
        return []
    main = next(iter(results.values()))
    t_end = float(main.time[-1]) if main.time.size else 0.0
    if payloads:
        events = payload_events(payloads, t_end)
    else:
        events = [Event(float(t), "payload change") for t in main.event_times]
    colors = controller_colors(results)
    model = robot.model if robot is not None else None
    joints = main.joint_names
    out: list[FigureSpec] = []
    dec = lambda x, y: decimate(x, y, max_points)  # noqa: E731
    decimated: dict = {}

    def joint_series(result, signal, j):
        """Column ``j`` of a signal, decimated; every column of it read once for all panels."""
        key = (id(result), signal)
        if key not in decimated:
            decimated[key] = decimate_columns(result.time, signal_rows(result, signal), max_points)
        return decimated[key][j]

    def controller_traces(signal, j=None, transform=None):
        traces = []
        for label, result in results.items():
            if getattr(result, signal) is None:
                continue
            if j is not None and transform is None:
                x, yd = joint_series(result, signal, j)
            else:
                x, yd = dec(result.time, signal_rows(result, signal, j, transform))
            traces.append(TraceSpec(label, x, yd, colors[label], group=label))
        return traces

    if "tracking" in which:
        panels = []
        for j, joint in enumerate(joints):
            x, y = joint_series(main, "q_d", j)
            desired = TraceSpec("desired q_d", x, y, "#b0b0b0", width=4.0, role="desired")
            panels.append(PanelSpec(f"{joint} [{_joint_unit(model, j)}]", [desired, *controller_traces("q", j)]))
        out.append(
            FigureSpec(
                "tracking",
                f"{name}: joint positions q against the desired q_d",
                panels,
                events,
                caption="grey band: desired q_d; lines: actual q of each controller",
            )
        )
    if "error" in which:
        panels = [
            PanelSpec(f"e {joint} [{_joint_unit(model, j)}]", controller_traces("e", j))
            for j, joint in enumerate(joints)
        ]
        unit = _joint_unit(model, 0) if len({_joint_unit(model, j) for j in range(len(joints))}) == 1 else "SI"
        panels.append(
            PanelSpec(
                f"||e|| [{unit}]",
                controller_traces("e", transform=lambda e: positive(np.linalg.norm(e, axis=1))),
                log=True,
            )
        )
        out.append(
            FigureSpec(
                "error",
                f"{name}: tracking error e = q - q_d",
                panels,
                events,
                caption="per joint, then its Euclidean norm on a log scale",
            )
        )
    if "lyapunov" in which:
        unit = _joint_unit(model, 0, 1) if len({_joint_unit(model, j) for j in range(len(joints))}) == 1 else "SI"
        s_panel = PanelSpec(
            f"||s|| [{unit}]", controller_traces("s", transform=lambda s: positive(np.linalg.norm(s, axis=1))), log=True
        )
        v_panel = PanelSpec("V [J]", controller_traces("V", transform=positive), log=True)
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
        out.append(
            FigureSpec(
                "lyapunov",
                f"{name}: sliding variable s = de + Lambda e and Lyapunov function V",
                [s_panel, v_panel],
                events,
                caption=f"V = 1/2 s^T M s + 1/2 {symbol}^T Gamma^-1 {symbol}, {tilde}",
            )
        )
    if "torque" in which:
        limits = np.asarray(model.effortLimit, float) if model is not None else None
        panels = [
            torque_panel(
                joint,
                _joint_unit(model, j, 2),
                controller_traces("tau", j),
                float(limits[j]) if limits is not None and j < limits.size else math.nan,
                t_end,
                robot is not None,
            )
            for j, joint in enumerate(joints)
        ]
        out.append(
            FigureSpec(
                "torque",
                f"{name}: applied joint torques",
                panels,
                events,
                caption="scaled to the torques; dashed: the URDF effort limit, drawn on a side where a"
                f" torque reaches {100 * LIMIT_NEAR:.0f} % of it (peak: largest |tau| of any controller,"
                " % of the limit)",
            )
        )
    if "cartesian" in which:
        spec = cartesian_figure(results, robot, colors, name, events, max_points)
        if spec is not None:
            out.append(spec)
    if "estimates" in which and main.theta_hat is not None and main.theta_hat.size:
        out.append(_estimates(main, parameterization, robot, name, events, max_points, gamma))
    if "identification" in which and main.diagnostics is not None:
        out.append(identification_figure(main, name, events, max_points, parameterization, robot))
    return out


def _seconds(t: float) -> str:
    if not math.isfinite(t):
        return "inf"
    return f"{t:.0f} s" if t >= 10 else f"{t:.2g} s"


def _estimates(main, parameterization, robot, name, events, max_points, gamma=None) -> FigureSpec:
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


#: Figures drawn from the controller under test alone (its estimates, its diagnostics).
MAIN_ONLY_PLOTS = ("estimates", "identification")


def outcome_specs(outcome, which=ALL_PLOTS, max_points: int = MAX_POINTS, *, reuse: bool = False) -> list[FigureSpec]:
    """:func:`figure_specs` of a :class:`~adaptrack.scenario.runner.RunOutcome` (``reuse``: see `prepared_specs`)."""
    return prepared_specs(outcome.prepared, outcome.results, which, max_points, reuse=reuse)


#: Figures already computed, per controller under test's result (by id, with a weak reference
#: that removes the entry when the result is gone): the PNGs and the report's charts are drawn
#: from the same figures, computed once per run.
_COMPUTED: dict[int, tuple[weakref.ref, dict]] = {}


def _figure_cache(main) -> dict:
    """The computed figures of the run whose controller under test's result is ``main``."""
    entry = _COMPUTED.get(id(main))
    if entry is not None and entry[0]() is main:
        return entry[1]
    key = id(main)
    cache: dict = {}

    def forget(_ref: weakref.ref) -> None:
        _COMPUTED.pop(key, None)

    _COMPUTED[key] = (weakref.ref(main, forget), cache)
    return cache


def prepared_specs(
    prep, results, which=ALL_PLOTS, max_points: int = MAX_POINTS, *, reuse: bool = False
) -> list[FigureSpec]:
    """:func:`figure_specs` of the results of a :class:`~adaptrack.scenario.runner.PreparedRun`.

    Given only the controller under test's result, the figures of :data:`MAIN_ONLY_PLOTS` are
    the same as given every controller's (so they can be drawn while the others still run).
    Every figure computed is kept while the results live; with ``reuse``, a figure asked for
    again with the same results (the same objects) and ``max_points`` is the one computed
    before (the report's charts after the PNGs: computed once per run), read-only.
    """
    results = dict(results)
    if not results:
        return []
    main = next(iter(results.values()))
    try:
        cache = _figure_cache(main)
    except TypeError:  # not weak-referenceable: computed every time
        cache = {}
    everyone = tuple(results.values())
    wanted = [key for key in ALL_PLOTS if key in which]

    def shown(key: str) -> tuple:
        return (main,) if key in MAIN_ONLY_PLOTS else everyone

    def cached(key: str):
        hit = cache.get((key, max_points))  # (weak references to the results shown, figure)
        if hit is not None and len(hit[0]) == len(shown(key)) and all(a() is b for a, b in zip(hit[0], shown(key))):
            return hit
        return None

    missing = [key for key in wanted if not reuse or cached(key) is None]
    if missing:
        controller = prep.controllers[0]
        law = getattr(controller, "law", None)
        computed = {
            spec.key: spec
            for spec in figure_specs(
                results,
                robot=prep.robot,
                payloads=prep.payloads,
                parameterization=getattr(controller, "parameterization", None),
                name=prep.file.name,
                which=missing,
                max_points=max_points,
                gamma=getattr(law, "gamma", None),
            )
        }
        for key in missing:  # None: the figure does not apply to this run
            cache[key, max_points] = (tuple(weakref.ref(r) for r in shown(key)), computed.get(key))
    return [hit[1] for key in wanted for hit in [cached(key)] if hit is not None and hit[1] is not None]


def render_plots(outcome, which=ALL_PLOTS) -> dict[str, bytes]:
    """Render the requested figures of a run; returns ``{file name: PNG bytes}``.

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        which: Subset of :data:`ALL_PLOTS`.
    """
    return {spec.filename: png_bytes(render_matplotlib(spec)) for spec in outcome_specs(outcome, which)}


def plot_result(
    result,
    which=None,
    *,
    robot=None,
    payloads=(),
    parameterization=None,
    name: str | None = None,
    max_points: int | None = None,
) -> dict:
    """One run's figures as matplotlib figures, e.g. in a notebook.

    :meth:`RunOutcome.plot <adaptrack.scenario.runner.RunOutcome.plot>` draws every controller of a
    scenario on the same axes; this draws one :class:`~adaptrack.sim.results.Result` alone.

    Args:
        result: The run (:class:`~adaptrack.sim.results.Result`).
        which: Figure stems (default: every one of :data:`ALL_PLOTS` that applies).
        robot: The nominal :class:`~adaptrack.model.robots.Robot`: effort limits and the
            Cartesian error need it (absent without it, with a note).
        payloads: The payload schedule (:class:`~adaptrack.sim.simulation.ScheduledPayload`),
            for the event labels.
        parameterization: The controller's parameterization (groups and units of the estimates).
        name: Title prefix (default: robot and controller).
        max_points: Points per series at most (default :data:`MAX_POINTS`).

    Returns:
        ``{stem: matplotlib.figure.Figure}`` in drawing order.
    """
    specs = figure_specs(
        {result.controller: result},
        robot=robot,
        payloads=payloads,
        parameterization=parameterization,
        name=name or f"{result.robot} / {result.controller}",
        which=which or ALL_PLOTS,
        max_points=max_points or MAX_POINTS,
    )
    return {spec.key: render_matplotlib(spec) for spec in specs}
