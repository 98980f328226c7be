"""The native stepper (the controller's sample in C++) against the Python step API, on MuJoCo and on replayed states.

:class:`~adaptrack.engines.native_step.NativeStepper` is the MuJoCo loop's controller when the
plain native loops hold the controller: it must give :class:`~adaptrack.control.step.StepController`'s
torques and estimates to rounding (1e-12 relative over whole runs), keep the step API's input
contract, and leave everything else (composite, robust laws; ``ADAPTRACK_NATIVE=off``) to the
Python step API, the plan's note saying why.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from adaptrack.engines import native  # noqa: E402
from adaptrack.engines.native_step import NativeStepper, refusal  # noqa: E402
from adaptrack.engines.registry import choose  # noqa: E402
from adaptrack.engines.stepped import run_stepped  # noqa: E402
from adaptrack.errors import InvalidParameter  # noqa: E402
from adaptrack.scenario.files import load_scenario  # noqa: E402
from adaptrack.scenario.runner import prepare  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def bridge():
    loaded = native.bridge()
    if loaded is None:
        pytest.skip(f"native bridge unavailable: {native.unavailable()}")
    return loaded


def _prepared(name: str, *overrides: str):
    return prepare(load_scenario(SCENARIOS / f"{name}.yaml", ["plant.engine=mujoco", *overrides]))


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape and np.isfinite(a).all() and np.isfinite(b).all()
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a)))


CASES = {
    "panda_payload_rk4": ("panda_payload", "simulation.duration=1.5", "plant.integrator=rk4", "plant.timestep=0.001"),
    "panda_payload_swap": (
        "panda_payload_swap",
        "simulation.duration=1.5",
        "payloads.0.attach=0.3",
        "payloads.0.detach=0.8",
        "payloads.1.attach=0.8",
        "simulation.mode=sampled",
        "simulation.control_rate=500",
    ),
    "two_link": ("two_link", "simulation.duration=2.0"),
    "two_link_sampled_500Hz": ("two_link_sampled", "simulation.duration=2.0", "simulation.control_rate=500"),
    "ur5_payload": ("ur5_payload", "simulation.duration=2.0"),
    "ur5_realistic_noise_clipping": ("ur5_realistic", "simulation.duration=1.5"),
    "lesson": ("lesson", "simulation.duration=2.0"),
    "panda_base_parameters": ("panda_base_parameters", "simulation.duration=1.0"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_native_stepper_equals_the_step_api_on_mujoco_runs(case, bridge):
    name, *overrides = CASES[case]
    prepared = _prepared(name, *overrides)
    compared = 0
    for sim in prepared.simulations:
        problem = sim.problem()
        if refusal(problem.controller, problem.adaptation_integrator) is not None:
            continue  # (a baseline the native sample does not hold: the Python step API, tested below)
        python = run_stepped(problem)
        problem = sim.problem()
        ours = run_stepped(problem, None, bridge)
        assert python.divergence is None and ours.divergence is None
        nv = problem.nv
        worst = {
            "q, dq": _relative(ours.states[:, : 2 * nv], python.states[:, : 2 * nv]),
            "applied": _relative(ours.torques, python.torques),
            "commanded": _relative(ours.commands, python.commands),
        }
        if problem.controller.n_states:
            worst["estimates"] = _relative(ours.states[:, 2 * nv :], python.states[:, 2 * nv :])
        print(f"\n{case} {sim.controller.declaration.form}: max relative differences {worst}")
        assert max(worst.values()) <= TOLERANCE, worst
        assert ours.info["step_timing"]["calls"] == python.info["step_timing"]["calls"]
        compared += 1
    assert compared >= 1


def test_panda_payload_compares_the_adaptive_controller_and_the_fixed_model(bridge):
    prepared = _prepared("panda_payload", "simulation.duration=0.1")
    forms = [sim.controller.declaration.form for sim in prepared.simulations]
    assert forms == ["slotine_li", "fixed_model"]
    for sim in prepared.simulations:
        engine, plan = choose(sim.problem(), sim.engine)
        assert (engine.name, plan.name) == ("mujoco", "native_step"), plan
        assert "C++" in plan.note


@pytest.mark.parametrize("name", ["panda_payload", "ur5_payload", "lesson"])
def test_native_stepper_on_replayed_states_step_for_step(name, bridge):
    """Both step APIs fed the same measured states (a logged run, perturbed): torques and estimates each call."""
    prepared = _prepared(name, "simulation.duration=1.0")
    rng = np.random.default_rng(3)
    for sim in prepared.simulations:
        result = sim.run()
        controller, trajectory = sim.controller, sim.trajectory
        if refusal(controller) is not None:
            continue
        python = controller.stepper(trajectory, 1000.0)
        ours = NativeStepper(controller, trajectory, 1000.0, bridge)
        grid = NativeStepper(controller, trajectory, 1000.0, bridge)
        for stepper in (python, ours, grid):
            stepper.reset(controller.initial_state_at(result.q[0], result.dq[0]))
        worst_tau = worst_state = 0.0
        for k in range(len(result.time)):
            q = result.q[k] + 1e-3 * rng.standard_normal(result.q.shape[1])
            dq = result.dq[k] + 1e-2 * rng.standard_normal(result.q.shape[1])
            t = k * sim.dt
            expected = python.step(t, q, dq)
            got, got_grid = ours.step(t, q, dq), grid.step_at(k, sim.dt, 1, q, dq)
            assert np.array_equal(got, got_grid)  # (the chunked desired motion: the same doubles)
            worst_tau = max(worst_tau, _relative(got, expected))
            if python.state.size:
                worst_state = max(worst_state, _relative(ours.state, python.state))
                assert np.array_equal(ours.state, grid.state)
        print(
            f"\n{name} {controller.declaration.form}: replayed, max relative tau {worst_tau:.2e}, "
            f"state {worst_state:.2e}"
        )
        assert worst_tau <= TOLERANCE and worst_state <= TOLERANCE
        assert ours.call_count == len(result.time) and 0 < ours.mean_call_time <= ours.worst_call_time
        np.testing.assert_array_equal(ours.estimates, ours.state[: len(ours.parameter_names)])


def test_native_stepper_keeps_the_input_contract(bridge):
    prepared = _prepared("panda_payload", "simulation.duration=0.1")
    sim = prepared.simulations[0]
    stepper = NativeStepper(sim.controller, sim.trajectory, 1000.0, bridge)
    q0, dq0 = np.asarray(sim.q0, float), np.zeros(7)
    stepper.step(0.0, q0, dq0)
    before = stepper.state.copy()
    bad = q0.copy()
    bad[3] = np.nan
    with pytest.raises(InvalidParameter, match=r"step: q must be finite, got \[3\] = nan"):
        stepper.step(0.001, bad, dq0)
    with pytest.raises(InvalidParameter, match=r"step: dq: expected shape \(7,\)"):
        stepper.step(0.001, q0, np.zeros(6))
    with pytest.raises(InvalidParameter, match="t must be a finite number"):
        stepper.step(float("inf"), q0, dq0)
    with pytest.raises(InvalidParameter, match="the torque is not finite"):
        stepper.step(0.001, q0, np.full(7, 1e308))
    np.testing.assert_array_equal(stepper.state, before)  # nothing was changed
    assert stepper.call_count == 1


@pytest.mark.parametrize(
    ("name", "reason"),
    [("two_link_composite", "law 'composite'"), ("two_link_robust", "not in the compiled kernels")],
)
def test_composite_and_robust_laws_keep_the_python_step_api(name, reason, bridge):
    prepared = _prepared(name, "simulation.duration=0.2")
    sim = prepared.simulations[0]
    problem = sim.problem()
    engine, plan = choose(problem, sim.engine)
    assert (engine.name, plan.name) == ("mujoco", "step_api")
    assert reason in plan.note, plan.note
    result = sim.run()
    assert result.completed and sim.step_timing["calls"] > 0


def test_adaptrack_native_off_keeps_the_python_step_api(monkeypatch):
    monkeypatch.setenv("ADAPTRACK_NATIVE", "off")
    prepared = _prepared("panda_payload", "simulation.duration=0.05")
    for sim in prepared.simulations:
        engine, plan = choose(sim.problem(), sim.engine)
        assert (engine.name, plan.name) == ("mujoco", "step_api")
        assert "ADAPTRACK_NATIVE=off" in plan.note
        assert sim.run().completed


class _PythonSteppedPlant:
    """The MuJoCo plant without ``native_io``: the Python loop with the native sample."""

    def __init__(self, plant):
        self._plant = plant

    def __getattr__(self, name):
        if name == "native_io":
            raise AttributeError(name)
        return getattr(self._plant, name)


def test_the_python_loop_with_the_native_sample_equals_the_loop_in_cpp(bridge):
    prepared = _prepared("ur5_realistic", "simulation.duration=1.0")
    sim = prepared.simulations[0]
    ours = run_stepped(sim.problem(), None, bridge)
    problem = sim.problem()
    problem.external_plant = _PythonSteppedPlant(problem.external_plant)
    mixed = run_stepped(problem, None, bridge)
    worst = max(_relative(ours.states, mixed.states), _relative(ours.commands, mixed.commands))
    assert worst <= TOLERANCE
    assert mixed.info["step_timing"]["calls"] == ours.info["step_timing"]["calls"] == 1001


@pytest.mark.parametrize("fraction", [0.9, 0.99])
def test_the_divergence_bound_stops_every_loop_at_the_same_step(fraction, bridge):
    """A bound the command crosses (a fraction of its peak): the same step, the same logs up to it."""
    prepared = _prepared("panda_payload", "simulation.duration=1.0")
    sim = prepared.simulations[0]
    bound = fraction * float(np.max(np.abs(run_stepped(sim.problem()).commands)))
    outcomes = []
    for use, wrap in ((None, False), (bridge, False), (bridge, True)):
        problem = sim.problem()
        problem.bound = bound
        if wrap:
            problem.external_plant = _PythonSteppedPlant(problem.external_plant)
        outcomes.append(run_stepped(problem, None, use))
    steps = {o.divergence.k for o in outcomes if o.divergence is not None}
    assert len(steps) == 1 and all(o.divergence is not None for o in outcomes), steps
    (k,) = steps
    print(f"\nbound {bound}: every loop stops at step {k}")
    python = outcomes[0]
    assert k > 0
    for other in outcomes[1:]:
        assert _relative(other.divergence.tau, python.divergence.tau) <= TOLERANCE
        assert _relative(other.states[: k + 1], python.states[: k + 1]) <= TOLERANCE
        assert _relative(other.commands[: k + 1], python.commands[: k + 1]) <= TOLERANCE


def test_chunks_of_the_cpp_loop_do_not_change_a_bit(bridge):
    """With progress (about 50 chunks) or without (chunks of 4000 steps): the same arrays, bit for bit."""
    prepared = _prepared(
        "panda_payload_swap", "simulation.duration=6.0", "payloads.0.detach=5.0", "payloads.1.attach=5.0"
    )
    sim = prepared.simulations[0]
    reports = []
    chunked = run_stepped(sim.problem(), lambda done, total: reports.append(done), bridge)
    whole = run_stepped(sim.problem(), None, bridge)
    assert 45 <= len(reports) <= 60 and reports[-1] == len(whole.states) - 1
    for a, b in ((chunked.states, whole.states), (chunked.torques, whole.torques), (chunked.commands, whole.commands)):
        np.testing.assert_array_equal(a, b)
