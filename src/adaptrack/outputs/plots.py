"""The plots of a run, as a control engineer reads them.

One set of figures serves the PNG files of a run folder, :meth:`RunOutcome.plot
<adaptrack.scenario.runner.RunOutcome.plot>` in a notebook and the interactive report page
(:mod:`adaptrack.outputs.report`): :func:`figure_specs` computes backend-free :class:`FigureSpec`
objects (decimated series, labels with units, payload events, limit lines, notes) and
:func:`render_matplotlib` / :func:`render_plots` draw them with matplotlib (Agg). Every time
figure shares its x axis [s]; every controller is drawn on the same axes; every panel has its
own legend; payload events are labelled vertical lines on every panel.

The figures are the entries of :mod:`adaptrack.outputs.figures.registry`, one module each in
:mod:`adaptrack.outputs.figures` (``tracking``, ``error``, ``lyapunov``, ``torque``,
``cartesian``, ``estimates``, ``identification``), drawn in their order
(:func:`~adaptrack.outputs.figures.registry.figure_names`).

matplotlib is imported by the renderer only, so the rest of the toolkit does not need it.
"""

from __future__ import annotations

import weakref

from adaptrack.outputs.figure_spec import MAX_POINTS, Event, FigureSpec, PanelSpec, TraceSpec
from adaptrack.outputs.figures.registry import FigureContext, figure_entries
from adaptrack.outputs.render import png_bytes, render_matplotlib

__all__ = [
    "Event",
    "FigureSpec",
    "PanelSpec",
    "TraceSpec",
    "figure_specs",
    "outcome_specs",
    "plot_result",
    "prepared_specs",
    "render_matplotlib",
    "render_plots",
]


def figure_specs(
    results,
    *,
    robot=None,
    payloads=(),
    parameterization=None,
    name: str = "run",
    which=None,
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
        which: Figure stems to compute (default every registered one,
            :func:`~adaptrack.outputs.figures.registry.figure_names`).
        max_points: Points per series at most (min/max decimation).
        gamma: Adaptation gain of the controller under test, shape (p, p) (which estimates
            converge slowly, :func:`~adaptrack.outputs.figures.estimates.adaptation_time_constants`),
            or ``None``.

    Returns:
        The figures, in the registry's order; a figure that does not apply (no estimates, no
        diagnostics: its builder gives the reason) is absent.
    """
    results = dict(results)
    if not results:
        return []
    context = FigureContext(
        results,
        robot=robot,
        payloads=payloads,
        parameterization=parameterization,
        name=name,
        max_points=max_points,
        gamma=gamma,
    )
    out: list[FigureSpec] = []
    for key, entry in figure_entries().items():
        if which is None or key in which:
            spec = entry.build(context)
            if isinstance(spec, FigureSpec):  # else the reason it does not apply
                out.append(spec)
    return out


def outcome_specs(outcome, which=None, max_points: int = MAX_POINTS, *, reuse: bool = False) -> list[FigureSpec]:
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


def prepared_specs(prep, results, which=None, max_points: int = MAX_POINTS, *, reuse: bool = False) -> list[FigureSpec]:
    """:func:`figure_specs` of the results of a :class:`~adaptrack.scenario.runner.PreparedRun`.

    Given only the controller under test's result, the figures of the entries that are ``main_only`` are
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
    entries = figure_entries()
    wanted = [key for key in entries if which is None or key in which]

    def shown(key: str) -> tuple:
        return (main,) if entries[key].main_only else everyone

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


def render_plots(outcome, which=None) -> dict[str, bytes]:
    """Render the requested figures of a run; returns ``{file name: PNG bytes}``.

    Args:
        outcome: A :class:`~adaptrack.scenario.runner.RunOutcome`.
        which: Figure stems (default every registered one).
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
        which: Figure stems (default: every registered one that applies).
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
        which=which or None,
        max_points=max_points or MAX_POINTS,
    )
    return {spec.key: render_matplotlib(spec) for spec in specs}
