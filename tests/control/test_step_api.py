"""The step() API: a plain Python loop of ``ctrl.step(t, q, dq)`` is the sampled simulation.

The loop below is what a robot driver writes: read the state, call ``step``, hold the torque
for one control period while the plant moves. Its plant is the sampled simulation's (RK4 on
Pinocchio's ABA with the URDF damping, ``dt`` substeps), so every logged array must be equal
bit for bit — the estimates included.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adaptrack.control.step import StepController
from adaptrack.errors import InvalidParameter
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _prepared(name: str, rate: float, integrator: str = "euler", extra=(), duration=1.5):
    overrides = [
        "simulation.mode=sampled",
        f"simulation.control_rate={rate}",
        f"simulation.adaptation_integrator={integrator}",
        f"simulation.duration={duration}",
        *extra,
    ]
    return prepare(load_scenario(SCENARIOS / f"{name}.yaml", overrides))


def _plain_loop(sim, ctrl: StepController):
    """A robot loop on the simulation's own plant: returns q, dq, tau, estimates per dt sample."""
    plant, dt, m, nv = sim.plant, sim.dt, sim.control_steps, sim.robot.nv
    n = sim.n_samples
    x = np.concatenate([sim.q0, sim.dq0])
    qs, dqs, taus, estimates = (np.empty((n, nv)), np.empty((n, nv)), np.empty((n, nv)), np.empty((n, ctrl.state.size)))
    qs[0], dqs[0], estimates[0] = x[:nv], x[nv:], ctrl.state
    held = ctrl.state.copy()
    phase_steps = plant.phase_steps[1:] + [n + 1]
    phase = 0
    half = 0.5 * dt
    ps = np.empty(2 * nv)
    s1, s2, s3, s4 = (np.empty(2 * nv) for _ in range(4))

    def rhs(state, tau, out):
        out[:nv] = state[nv:]
        plant.dynamics[phase].forward_dynamics(state[:nv], state[nv:], tau, out=out[nv:])

    tau = None
    for k in range(n - 1):
        while k >= phase_steps[phase]:
            phase += 1
        if k % m == 0:
            tau = ctrl.step(k * dt, x[:nv], x[nv:])
        taus[k] = tau
        rhs(x, tau, s1)
        np.add(x, s1 * half, out=ps)
        rhs(ps, tau, s2)
        np.add(x, s2 * half, out=ps)
        rhs(ps, tau, s3)
        np.add(x, s3 * dt, out=ps)
        rhs(ps, tau, s4)
        x += (dt / 6.0) * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
        if (k + 1) % m == 0:
            held = ctrl.state.copy()  # the new estimates take effect at the next sample
        qs[k + 1], dqs[k + 1], estimates[k + 1] = x[:nv], x[nv:], held
    last = n - 1
    taus[last] = ctrl.step(last * dt, x[:nv], x[nv:]) if last % m == 0 else tau
    return qs, dqs, taus, estimates


#: Long enough to cross the payload events of the swap scenario.
DURATION = {"panda_payload_swap": 14.5}

CASES = [
    ("two_link_sampled", 500.0, "euler"),
    ("two_link", 1000.0, "rk4"),
    ("panda_payload", 1000.0, "euler"),
    ("panda_payload_swap", 500.0, "euler"),
    ("two_link_composite", 1000.0, "euler"),
]


@pytest.mark.parametrize(("scenario", "rate", "integrator"), CASES)
def test_plain_loop_of_step_equals_the_sampled_simulation_bit_for_bit(scenario, rate, integrator):
    prepared = _prepared(scenario, rate, integrator, duration=DURATION.get(scenario, 1.5))
    for sim in prepared.simulations:
        controller = sim.controller
        # The reference engine: its sampled loop calls StepController.update, as step() does
        # (the compiled engines agree with it to rounding, tests/engines/test_compiled.py).
        sim.engine = "reference"
        reference = sim.run()
        assert reference.completed
        ctrl = controller.stepper(prepared.trajectory, rate, adaptation_integrator=integrator)
        q, dq, tau, estimates = _plain_loop(sim, ctrl)
        assert np.isfinite(q).all() and np.isfinite(tau).all()
        assert np.array_equal(q, reference.q), (controller.name, np.max(np.abs(q - reference.q)))
        assert np.array_equal(dq, reference.dq)
        assert np.array_equal(tau, reference.tau)
        if reference.theta_hat is not None:
            p = reference.theta_hat.shape[1]
            assert np.array_equal(estimates[:, :p], reference.theta_hat)
            assert np.max(np.abs(reference.theta_hat[-1] - reference.theta_hat[0])) > 0  # it adapted
        assert ctrl.call_count == (sim.n_samples - 1) // sim.control_steps + 1
        assert 0 < ctrl.mean_call_time <= ctrl.worst_call_time


def test_reset_restarts_the_estimates_and_the_clock():
    prepared = _prepared("two_link_sampled", 500.0)
    controller = prepared.controllers[0]
    ctrl = controller.stepper(prepared.trajectory, 500.0)
    q, dq = prepared.simulations[0].q0 + 0.05, np.zeros(2)
    first = ctrl.step(0.0, q, dq)
    moved = ctrl.estimates
    assert not np.array_equal(moved, controller.initial_state()[: moved.size])
    ctrl.reset()
    assert np.array_equal(ctrl.estimates, controller.initial_state()[: moved.size])
    assert ctrl.call_count == 0 and ctrl.worst_call_time == 0.0
    assert np.array_equal(ctrl.step(0.0, q, dq), first)  # same state, same torque
    assert len(ctrl.parameter_names) == moved.size


def test_step_controller_rejects_bad_settings():
    prepared = _prepared("two_link_sampled", 500.0)
    controller = prepared.controllers[0]
    with pytest.raises(InvalidParameter, match="control_rate must be > 0 Hz, got 0"):
        controller.stepper(prepared.trajectory, 0.0)
    with pytest.raises(InvalidParameter, match="adaptation_integrator must be 'euler' or 'rk4', got 'heun'"):
        controller.stepper(prepared.trajectory, 500.0, adaptation_integrator="heun")
    ctrl = controller.stepper(prepared.trajectory, 500.0)
    with pytest.raises(InvalidParameter, match=r"state: expected shape \(\d+,\), got \(1,\)"):
        ctrl.reset(np.zeros(1))
