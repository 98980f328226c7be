"""The figures of a run (adaptrack.outputs.plots): what they show, checked on real runs and real math."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.outputs.figure_spec import Event, FigureSpec, decimate, payload_events
from adaptrack.outputs.figures.estimates import adaptation_time_constants
from adaptrack.outputs.figures.registry import figure_names
from adaptrack.outputs.plots import outcome_specs
from adaptrack.outputs.render import render_matplotlib
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="module")
def swap():
    """panda_payload_swap cut at 15 s: both payload events (4 s and 14 s), two controllers."""
    outcome = prepare(load_scenario(SCENARIOS / "panda_payload_swap.yaml", ["simulation.duration=15"])).execute()
    return outcome, {s.key: s for s in outcome_specs(outcome)}


@pytest.fixture(scope="module")
def lesson():
    outcome = prepare(load_scenario(SCENARIOS / "lesson.yaml", ["simulation.duration=4"])).execute()
    return outcome, {s.key: s for s in outcome_specs(outcome)}


def _legend_texts(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_every_figure_of_the_swap_is_there(swap):
    _, specs = swap
    assert list(specs) == list(figure_names())


@pytest.mark.parametrize("key", ["tracking", "error", "lyapunov", "torque", "cartesian"])
def test_every_panel_has_a_legend_with_every_controller_and_a_unit(swap, key):
    outcome, specs = swap
    fig = render_matplotlib(specs[key])
    axes = fig.axes
    assert len(axes) == len(specs[key].panels)
    for ax, panel in zip(axes, specs[key].panels):
        texts = _legend_texts(ax)
        drawn = {t.label for t in panel.traces if t.role == "controller"}
        # V is absent for computed torque; the panel says so instead of drawing nothing silently
        if key == "lyapunov" and panel.ylabel.startswith("V"):
            assert drawn == {"slotine_li"}
            baseline = outcome.prepared.controllers[1].name
            assert panel.note == f"V not defined for {baseline}: not adaptive (no parameter error term)"
        else:
            assert drawn == set(outcome.results), (key, panel.ylabel)
        assert drawn <= set(texts), (key, panel.ylabel, texts)
        label = ax.get_ylabel()
        assert "[" in label and label.endswith("]"), label
    assert axes[-1].get_xlabel() == "time [s]"


def test_units_in_the_labels(swap):
    _, specs = swap
    assert specs["tracking"].panels[0].ylabel == "panda_joint1 [rad]"
    assert specs["error"].panels[-1].ylabel == "||e|| [rad]" and specs["error"].panels[-1].log
    assert specs["lyapunov"].panels[0].ylabel == "||s|| [rad/s]"
    assert specs["lyapunov"].panels[1].ylabel == "V [J]"
    assert specs["torque"].panels[0].ylabel == "tau panda_joint1 [N m]"
    assert [p.ylabel for p in specs["cartesian"].panels] == [
        "x error [mm]",
        "y error [mm]",
        "z error [mm]",
        "|p - p_d| [mm]",
    ]
    assert [p.ylabel for p in specs["estimates"].panels] == [
        "mass [kg]",
        "first moments m c [kg m]",
        "inertias [kg m^2]",
    ]


@pytest.mark.parametrize("key", figure_names())
def test_payload_events_are_labelled_lines_on_every_panel(swap, key):
    _, specs = swap
    spec = specs[key]
    assert [(e.time, e.label) for e in spec.events] == [
        (4.0, "box_1kg attached"),
        (14.0, "box_1kg detached, cylinder_3kg attached"),
    ]
    fig = render_matplotlib(spec)
    for ax in fig.axes:
        vertical = {
            ln.get_xdata()[0]
            for ln in ax.get_lines()
            if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1] and ln.get_linestyle() == ":"
        }
        assert vertical == {4.0, 14.0}, (key, ax.get_ylabel())
    top = [t.get_text() for t in fig.axes[0].texts]
    assert "box_1kg attached" in top and "box_1kg detached, cylinder_3kg attached" in top
    # an event at t = 0 stays visible: the axis starts before it
    assert fig.axes[0].get_xlim()[0] < 0


def test_torque_panels_are_scaled_to_the_data_with_the_limits_drawn_where_near(swap):
    """Each joint's axis spans its torques (not the far effort limits, which made Panda's joints
    5-7 flat lines); a limit is drawn when a torque comes within LIMIT_NEAR of it, else named."""
    outcome, specs = swap
    limits = outcome.prepared.robot.model.effortLimit
    fig = render_matplotlib(specs["torque"])
    missing_somewhere = False
    for j, ax in enumerate(fig.axes):
        tau = np.concatenate([r.tau[:, j] for r in outcome.results.values()])
        lo_data, hi_data = float(tau.min()), float(tau.max())
        peak = max(abs(lo_data), abs(hi_data))
        lo, hi = ax.get_ylim()
        # the axis holds every torque and is no more than about twice the largest of them
        assert lo <= lo_data and hi >= hi_data, (j, lo, hi, lo_data, hi_data)
        assert max(abs(lo), abs(hi)) <= 2.2 * peak, (j, lo, hi, peak, limits[j])
        from adaptrack.outputs.figures.torque import LIMIT_NEAR

        dashed = sorted(
            float(ln.get_ydata()[0])
            for ln in ax.get_lines()
            if ln.get_linestyle() == "--" and np.ptp(ln.get_ydata()) == 0
        )
        expected = sorted(
            [s * limits[j] for s, v in ((1.0, hi_data), (-1.0, lo_data)) if s * v >= LIMIT_NEAR * limits[j]]
        )
        assert dashed == pytest.approx(expected, rel=0, abs=0), j
        entry = [t for t in _legend_texts(ax) if t.startswith("effort limit")]
        note = " ".join(t.get_text() for t in ax.texts)
        if expected:
            assert entry == [f"effort limit +-{limits[j]:g} N m (peak {100 * peak / limits[j]:.0f} %)"]
        else:
            missing_somewhere = True
            assert entry == [] and f"effort limit +-{limits[j]:g} N m not drawn" in note
            assert f"{100 * peak / limits[j]:.0f} % of it" in note
    assert missing_somewhere  # Panda's wrist joints use a small share of their limits


def test_every_panel_labels_its_time_axis(swap):
    """Middle panels have their own time tick labels (sharex hid them), in every figure."""
    _, specs = swap
    for key, spec in specs.items():
        fig = render_matplotlib(spec)
        fig.canvas.draw()
        for ax in fig.axes:
            labels = [t.get_text() for t in ax.get_xticklabels() if t.get_visible() and t.get_text()]
            assert len(labels) >= 3, (key, ax.get_ylabel(), labels)


def test_estimates_against_the_truth_with_groups_marks_and_what_the_truth_is(swap):
    outcome, specs = swap
    spec = specs["estimates"]
    fig = render_matplotlib(spec)
    mass = _legend_texts(fig.axes[0])
    assert mass == ["m", "true values (dashed)"]
    inertia_labels = _legend_texts(fig.axes[2])
    assert [t.split(" ")[0] for t in inertia_labels] == ["I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz", "true"]
    truths = [t for p in spec.panels for t in p.traces if t.role == "truth"]
    assert len(truths) == 10 and all(t.dash and not t.legend for t in truths)
    # the truth is link 7 with the hand (fixed links merged by the URDF parser) and the payload
    assert "true: panda_link7 with the links fixed to it (panda_link8, panda_hand" in spec.caption
    assert "adaptation time constants" in spec.caption
    # the true mass is the nominal link-7 mass, then + 1 kg box, then + 3 kg cylinder
    main = outcome.main
    m_true = main.theta_true[:, 0]
    nominal = m_true[0]
    assert m_true[main.time < 4.0] == pytest.approx(nominal)
    assert m_true[(main.time >= 4.0) & (main.time < 14.0)] == pytest.approx(nominal + 1.0)
    assert m_true[main.time >= 14.0] == pytest.approx(nominal + 3.0)


def test_lesson_estimates_have_the_lessons_units(lesson):
    _, specs = lesson
    labels = [p.ylabel for p in specs["estimates"].panels]
    # a coefficient may carry a unit its number does not show: "x coeff", except g (a torque)
    assert labels == [
        "lumped inertias [kg m^2 x coeff]",
        "lumped viscous friction [N m s/rad x coeff]",
        "gravity torque g m c [N m]",
    ]
    estimates = [t.label for p in specs["estimates"].panels for t in p.traces if t.role == "estimate"]
    assert [label.split(" (")[0] for label in estimates] == [
        "J = 1 link.I_yy",
        "b = 1 joint.viscous",
        "h = -9.81 link.mc_z",
    ]
    # in 4 s the lesson's estimates do not converge (its point about excitation): marked slow
    assert all("(slow: tau" in label for label in estimates), estimates
    # the lesson link's limit is far from its torques: named in the panel, not drawn
    panel = specs["torque"].panels[0]
    assert not any(t.role == "limit" for t in panel.traces) and "not drawn" in panel.note
    # one controller only: no Cartesian figure is missing (1-DOF arm, its tool frame exists)
    assert "cartesian" in specs


def _ee_error_mm(robot, q, q_d) -> np.ndarray:
    """p(q) - p(q_d) [mm] at every row, by forward kinematics (an independent loop)."""
    model, data = robot.model, robot.model.createData()
    frame = model.getFrameId(robot.end_effector)
    out = np.empty((len(q), 3))
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, q[k])
        p = data.oMf[frame].translation.copy()
        pin.framesForwardKinematics(model, data, q_d[k])
        out[k] = 1e3 * (p - data.oMf[frame].translation)
    return out


def test_cartesian_error_matches_the_jacobian_to_first_order(swap):
    """p(q) - p(q_d) against J(q_d) e, an independent first-order computation, at each panel's own samples."""
    outcome, specs = swap
    robot = outcome.prepared.robot
    model, data = robot.model, robot.model.createData()
    frame = model.getFrameId(robot.end_effector)
    main = outcome.main
    panels = specs["cartesian"].panels
    checked = 0
    for axis, panel in enumerate(panels):
        trace = next(t for t in panel.traces if t.label == main.controller)
        for k in np.linspace(0, len(trace.x) - 1, 12).astype(int):
            i = int(np.searchsorted(main.time, trace.x[k]))
            assert main.time[i] == trace.x[k]  # every point is a sample of the run
            q_d, e = main.q_d[i], main.e[i]
            exact = _ee_error_mm(robot, main.q[i : i + 1], np.asarray([q_d]))[0]
            if axis == 3:  # |p - p_d| (a log axis leaves zero out: t = 0, e = 0)
                assert (np.isnan(trace.y[k]) and not exact.any()) or trace.y[k] == pytest.approx(
                    np.linalg.norm(exact), rel=1e-12
                )
                continue
            J = pin.computeFrameJacobian(model, data, q_d, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
            bound = 1e3 * 5.0 * np.linalg.norm(e) ** 2 + 1e-9  # second-order remainder [mm]
            assert abs(trace.y[k] - 1e3 * (J @ e)[axis]) <= bound, (axis, k)
            assert trace.y[k] == pytest.approx(exact[axis], rel=1e-12, abs=1e-12)
            checked += 1
    assert checked == 36


def test_cartesian_error_is_the_same_without_the_native_bridge(swap, monkeypatch):
    """Its forward kinematics in Python (no native build) give the same figure data, bit for bit."""
    import adaptrack.engines.native

    outcome, specs = swap
    monkeypatch.setattr(adaptrack.engines.native, "bridge", lambda *a, **k: None)
    python = outcome_specs(outcome, ["cartesian"])[0]
    for mine, theirs in zip(specs["cartesian"].panels, python.panels):
        for a, b in zip(mine.traces, theirs.traces):
            assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y, equal_nan=True)


def test_cartesian_error_keeps_the_extremes_of_every_sample(swap):
    """Min/max decimation: each axis' largest and smallest error over all samples is drawn (a stride skipped them)."""
    outcome, specs = swap
    panels = specs["cartesian"].panels
    for label, result in outcome.results.items():
        full = _ee_error_mm(outcome.prepared.robot, result.q, np.asarray(result.q_d[:]))
        for axis in range(3):
            trace = next(t for t in panels[axis].traces if t.label == label)
            assert len(trace.x) < len(result.time) / 2  # decimated
            assert trace.y.max() == pytest.approx(full[:, axis].max(), rel=1e-12)
            assert trace.y.min() == pytest.approx(full[:, axis].min(), rel=1e-12)


def test_decimation_keeps_every_extreme_and_the_ends(rng):
    x = np.linspace(0.0, 10.0, 50_001)
    y = np.cumsum(rng.standard_normal(x.size))
    y[12345] = 1e3  # a spike a stride would miss
    xd, yd = decimate(x, y, 1000)
    assert len(xd) <= 1002 and np.all(np.diff(xd) > 0)
    assert yd.max() == 1e3 and yd.min() == y.min()
    assert xd[0] == x[0] and xd[-1] == x[-1]
    # every kept sample is an original sample
    index = np.searchsorted(x, xd)
    assert np.array_equal(y[index], yd)
    short_x, short_y = decimate(x[:10], y[:10], 1000)
    assert np.array_equal(short_y, y[:10])


def test_decimation_by_chunks_keeps_every_bucket_extreme_and_reads_no_full_length_series(rng):
    """A derived series (a norm per row) read chunk by chunk: the same points as the whole array,
    every bucket's own min and max among them (a spike on a chunk boundary too), never a block
    longer than a chunk."""
    n, max_points, chunk = 200_001, 1400, 10_000
    x = np.linspace(0.0, 20.0, n)
    e = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 1e-3
    size = -(-n // (max_points // 2))
    boundary = size * -(-chunk // size)  # first row of the second chunk
    e[boundary] = [50.0, 0.0, 0.0]  # a one-sample spike right on it
    e[boundary - 1] = [0.0, 0.0, 0.0]  # and the series' minimum just before it
    e[777] = np.nan  # a gap
    requested = []

    def norm_rows(start, stop):
        requested.append(stop - start)
        return np.linalg.norm(e[start:stop], axis=1)

    xd, yd = decimate(x, norm_rows, max_points, chunk=chunk)
    whole = np.linalg.norm(e, axis=1)
    xw, yw = decimate(x, whole, max_points)
    assert np.array_equal(xd, xw) and np.array_equal(yd, yw, equal_nan=True)
    assert max(requested) <= -(-chunk // size) * size < n
    assert yd[np.nanargmax(yd)] == 50.0 and np.nanmin(yd) == 0.0 and np.isnan(yd).sum() == 1
    index = np.searchsorted(x, xd)
    assert np.array_equal(whole[index], yd, equal_nan=True)
    kept = set(index.tolist())
    for start in range(0, n, size):  # every bucket's extremes, found independently
        block = whole[start : start + size]
        finite = np.flatnonzero(np.isfinite(block))
        lo = start + finite[np.argmin(block[finite])]
        hi = start + finite[np.argmax(block[finite])]
        assert lo in kept and hi in kept, start
    assert len(xd) <= max_points + 3


def test_every_column_decimated_at_once_is_each_column_decimated_alone(rng):
    from adaptrack.outputs.figure_spec import decimate_columns

    n = 50_001
    x = np.linspace(0.0, 5.0, n)
    table = np.cumsum(rng.standard_normal((n, 4)), axis=0)
    table[rng.integers(0, n, 25), rng.integers(0, 4, 25)] = np.nan
    table[4321, 2] = 1e4
    calls = []

    def rows(a, b):
        calls.append((a, b))
        return table[a:b]

    together = decimate_columns(x, rows, 1000, chunk=7000)
    assert calls[0][0] == 0 and calls[-1][1] == n  # the table read once, in order, chunk by chunk
    assert all(b == c for (_, b), (c, _) in zip(calls[:-1], calls[1:])) and len(calls) > 1
    for j in range(4):
        alone = decimate(x, table[:, j], 1000)
        assert np.array_equal(together[j][0], alone[0]) and np.array_equal(together[j][1], alone[1], equal_nan=True)
    assert np.nanmax(together[2][1]) == 1e4


def test_log_axis_powers_are_drawn_without_mathtext():
    from adaptrack.outputs.render import unicode_power

    assert unicode_power(r"$\mathdefault{10^{-4}}$") == "10\u207b\u2074"
    assert unicode_power(r"$\mathdefault{10^{0}}$") == "10\u2070"
    assert unicode_power(r"$\mathdefault{2\times10^{13}}$") == "2\u00d710\u00b9\u00b3"
    assert unicode_power("0.5") == "0.5"
    spec = outcome_specs(
        prepare(load_scenario(SCENARIOS / "lesson.yaml", ["simulation.duration=2"])).execute(), which=("error",)
    )[0]
    fig = render_matplotlib(spec)
    fig.canvas.draw()
    log_ax = fig.axes[-1]
    assert log_ax.get_yscale() == "log"
    labels = [t.get_text() for t in log_ax.get_yticklabels() if t.get_text()]
    assert labels and all("$" not in t and t.startswith("10") for t in labels), labels


def test_adaptation_time_constants_are_those_of_the_linear_error_dynamics(rng):
    """Modes of  d/dt phi~ = -Gamma F / T phi~  by a non-symmetric eigen-solver, independently."""
    p, T = 5, 7.0
    A = rng.standard_normal((p, p))
    F = A @ A.T + 0.1 * np.eye(p)
    gamma = np.diag(rng.uniform(0.1, 5.0, p))
    per_estimate, modes, unexcited = adaptation_time_constants(F, gamma, T)
    rates = np.sort(np.linalg.eigvals(gamma @ F / T).real)[::-1]
    assert modes == pytest.approx(1.0 / rates, rel=1e-10)
    assert np.all(np.isin(per_estimate, modes)) and np.all(unexcited < 1e-12)
    # a decoupled, unexcited direction has an infinite time constant
    F[:, 0] = F[0, :] = 0.0
    per_estimate, modes, unexcited = adaptation_time_constants(F, gamma, T)
    assert np.isinf(per_estimate[0]) and np.isfinite(per_estimate[1:]).all()
    assert unexcited[0] == pytest.approx(1.0) and np.all(unexcited[1:] < 1e-12)
    # only the sum of estimates 1 and 2 excited (Gamma = I): each half unexcited, determined in combination
    v = np.array([0.0, 1.0, 1.0, 0.0, 0.0])
    per_estimate, modes, unexcited = adaptation_time_constants(np.outer(v, v), np.eye(p), T)
    assert unexcited[1:3] == pytest.approx([0.5, 0.5]) and per_estimate[1] == pytest.approx(T / 2.0)
    assert adaptation_time_constants(F, None, T) is None
    assert adaptation_time_constants(F, np.ones(p), T) is None  # not a matrix gain: no claim


def test_payload_events_merge_simultaneous_changes():
    from adaptrack.model.robots import Payload
    from adaptrack.sim.simulation import ScheduledPayload

    box = ScheduledPayload(Payload.box("tool", 1.0, (0.1, 0.1, 0.1), name="box"), 0.0, 5.0)
    can = ScheduledPayload(Payload.box("tool", 2.0, (0.1, 0.1, 0.1), name="can"), 5.0)
    late = ScheduledPayload(Payload.box("tool", 2.0, (0.1, 0.1, 0.1), name="late"), 30.0)
    assert payload_events([box, can, late], 10.0) == [
        Event(0.0, "box attached"),
        Event(5.0, "box detached, can attached"),
    ]


def test_outcome_plot_returns_the_same_figures(lesson):
    outcome, specs = lesson
    figures = outcome.plot()
    assert list(figures) == list(specs)
    assert len(figures["error"].axes) == 2  # one joint and the norm
    assert list(outcome.plot(["torque"])) == ["torque"]


def test_result_plot_alone_says_what_it_lacks(lesson):
    outcome, _ = lesson
    from adaptrack.outputs.plots import plot_result

    figures = plot_result(outcome.main)
    assert "cartesian" not in figures  # needs the robot's kinematics
    torque = figures["torque"].axes[0]
    assert any("effort limits need the robot" in t.get_text() for t in torque.texts)
    with_robot = plot_result(outcome.main, ["torque", "cartesian"], robot=outcome.prepared.robot)
    assert list(with_robot) == ["torque", "cartesian"]
    axes = with_robot["torque"].axes[0]  # the limit is known now: drawn, or named where it is far
    assert any(t.startswith("effort limit") for t in _legend_texts(axes)) or any(
        "effort limit" in t.get_text() and "not drawn" in t.get_text() for t in axes.texts
    )


def test_log_axes_ignore_exact_zeros_and_fall_back_to_linear_within_a_decade():
    from adaptrack.outputs.figure_spec import PanelSpec, TraceSpec
    from adaptrack.outputs.render import log_axis

    t = np.arange(4.0)
    wide = PanelSpec("||s|| [rad/s]", [TraceSpec("a", t, np.array([0.0, 1e-15, 1e-3, 1.0]), "#000")], log=True)
    lo, hi = log_axis(wide)
    assert lo == pytest.approx(1e-15 / 1.6) and hi == pytest.approx(1.6)  # the exact 0 is no floor
    narrow = PanelSpec("V [J]", [TraceSpec("a", t, np.array([175.0, 180.0, 200.0, 210.0]), "#000")], log=True)
    assert log_axis(narrow) is None
    assert log_axis(PanelSpec("x", [TraceSpec("a", t, np.full(4, np.nan), "#000")], log=True)) is None
    assert log_axis(PanelSpec("x", [TraceSpec("a", t, t + 1.0, "#000")], log=False)) is None


def test_an_exact_models_tiny_error_stays_above_the_log_floor():
    """The floor is the data's own minimum: computed torque on the true model (~1e-12 rad) is
    drawn beside a controller eleven decades above it, in the PNG and in the report alike."""
    from adaptrack.outputs.figure_spec import PanelSpec, TraceSpec
    from adaptrack.outputs.render import log_axis

    t = np.linspace(0.0, 1.0, 50)
    oracle = 1e-12 * (1.0 + 0.5 * np.sin(7 * t))
    other = 0.1 * (1.0 + t)
    panel = PanelSpec(
        "||e|| [rad]", [TraceSpec("oracle", t, oracle, "#000"), TraceSpec("pd", t, other, "#f00")], log=True
    )
    lo, hi = log_axis(panel)
    assert lo <= oracle.min() and hi >= other.max()
    fig = render_matplotlib(FigureSpec("error", "e", [panel]))
    low, high = fig.axes[0].get_ylim()
    assert low <= oracle.min() and high >= other.max()


def test_identification_ranks_are_those_of_the_adapted_parameterization(lesson, swap):
    """'rank r of p' with r <= p adapted (the figure said rank 50 for 10 adapted), checked against
    an independent computation: the base parameters of the full vector restricted to the basis,
    and the stacked adapted regressor along the run."""
    from adaptrack.model.identifiability import base_parameters
    from adaptrack.model.regressor import Dynamics

    for outcome, specs in (lesson, swap):
        controller = outcome.prepared.controllers[0]
        param = controller.parameterization
        p = param.size
        base = base_parameters(outcome.prepared.robot, param.space, seed=3)
        identifiable = np.linalg.matrix_rank(base.K @ param.basis, tol=1e-9 * np.linalg.norm(base.K @ param.basis, 2))
        main = outcome.main
        dyn = Dynamics.for_space(outcome.prepared.robot.model, param.space)
        lam = controller.gains.Lambda
        q_d, dq_d, ddq_d = outcome.prepared.trajectory.sample(main.time[::50])
        rows = []
        for k, i in enumerate(range(0, main.time.size, 50)):
            e, de = main.q[i] - q_d[k], main.dq[i] - dq_d[k]
            full = dyn.slotine_li_regressor(main.q[i], main.dq[i], dq_d[k] - lam @ e, ddq_d[k] - lam @ de)
            rows.append(param.adapted_regressor(full))
        stack = np.vstack(rows)
        stack = stack / np.linalg.norm(stack, axis=0)
        sv = np.linalg.svd(stack, compute_uv=False)
        excited = int(np.count_nonzero(sv > 1e-7 * sv[0]))
        labels = [t.label for t in specs["identification"].panels[0].traces]
        assert labels == [
            f"‖K θ̃‖ identifiable (rank {identifiable} of {p})",
            f"‖Π θ̃‖ excited by this run (rank {excited} of {p})",
        ], labels
        # the caption defines every symbol the legend uses
        caption = specs["identification"].caption
        assert all(symbol in caption for symbol in ("θ̃", "K:", "Π:")), caption


def test_lyapunov_caption_names_the_adapted_state(swap):
    """V's parameter term is in the law's state phi (payload-only: the body's ten parameters)."""
    outcome, specs = swap
    assert outcome.prepared.controllers[0].parameterization.kind != "full"
    caption = specs["lyapunov"].caption
    assert "φ̃^T Gamma^-1 φ̃" in caption and "θ" not in caption and "theta" not in caption, caption


def test_the_figures_are_computed_once_per_run(swap):
    """The PNGs and the report's charts share one computation: asking again returns the same
    figures (objects), and the report's charts are those figures decimated further."""
    from adaptrack.outputs.report import REPORT_POINTS, report_figures

    outcome, _ = swap
    specs = {s.key: s for s in outcome_specs(outcome)}  # as the run computes the PNGs' figures
    again = {s.key: s for s in outcome_specs(outcome, reuse=True)}
    assert all(again[k] is specs[k] for k in specs)
    fresh = {s.key: s for s in outcome_specs(outcome)}  # without reuse: computed anew, equal
    assert all(fresh[k] is not specs[k] and fresh[k].title == specs[k].title for k in specs)
    charts = report_figures(outcome)
    assert [c["key"] for c in charts] == list(specs)
    import base64

    for chart, spec in zip(charts, specs.values()):
        for panel_chart, panel in zip(chart["panels"], spec.panels):
            for tr_chart, tr in zip(panel_chart["traces"], panel.traces):
                y = np.frombuffer(base64.b64decode(tr_chart["y"]), dtype="<f4")
                assert y.size <= max(REPORT_POINTS + REPORT_POINTS // 10, tr.y.size)
                finite = np.isfinite(tr.y)
                if finite.any():  # min/max decimation keeps the extremes
                    assert np.nanmax(y) == pytest.approx(np.nanmax(tr.y), rel=1e-6)
                    assert np.nanmin(y) == pytest.approx(np.nanmin(tr.y), rel=1e-6)
