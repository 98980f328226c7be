"""The RK4 step check on the closed loop actually simulated (plant per payload phase, plant damping, the controller)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack.control import PD, PDGains
from adaptrack.control.gains import Gains, StiffnessWarning, check_step
from adaptrack.control.trajectories import Setpoint
from adaptrack.errors import ScenarioError, SimulationDiverged, StiffnessError
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Payload
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.simulation import Plant, ScheduledPayload, Simulation
from adaptrack.sim.step_check import _ratio, check_closed_loop_step, closed_loop_modes, rk4_amplification

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_rk4_stability_boundary():
    assert rk4_amplification(-2.785) == pytest.approx(1.0, abs=2e-3)
    assert rk4_amplification(-2.7) < 1.0 < rk4_amplification(-2.9)


def test_modes_are_the_plants_with_payload_and_damping(get_robot):
    # One joint under PD: J q'' + b q' + gravity = -k_p e - k_v e', linearized at the hanging rest:
    # J l^2 + (k_v + b) l + (k_p + dg/dq) = 0, with J and b of the plant (payload included).
    robot = get_robot("lesson_link")
    payload = Payload.sphere("link", 3.0, 0.05, com=(0.0, 0.0, -0.8), name="ball")
    plant = Plant(robot, [ScheduledPayload(payload, 0.0)], 1e-3)
    pd = PD(robot.model, Gains.from_values(1, 1.0, 1.0), PDGains([[40.0]], [[6.0]]))
    dyn = plant.dynamics[0]
    q = np.zeros(1)
    modes = closed_loop_modes(pd, dyn, q, np.zeros(1), q, np.zeros(1), np.zeros(1))
    J = float(dyn.mass_matrix(q)[0, 0])
    b = float(dyn.model.damping[0])
    h = 1e-6
    stiffness = float((dyn.gravity(np.array([h])) - dyn.gravity(np.array([-h])))[0] / (2 * h))
    expected = np.roots([J, 6.0 + b, 40.0 + stiffness])
    assert J > float(Dynamics(robot.model).mass_matrix(q)[0, 0]) + 1.0  # the payload counts
    assert np.allclose(np.sort_complex(modes), np.sort_complex(expected), rtol=1e-6)


def test_undamped_plant_damping_is_seen_and_the_run_that_old_check_passed_is_refused():
    # PD + gravity on the xArm7 does not compensate the URDF's joint damping: with the light wrist link the
    # plant's damping makes a mode near -2000 1/s. The old check (nominal M^-1 K_D and Lambda) saw
    # 0.0225 at dt = 1.5 ms and let it run into a divergence; the closed-loop check refuses it.
    overrides = ["simulation.dt=0.0015", "simulation.duration=0.3", "controller.type=pd_gravity", "compare=[]"]
    with pytest.raises(ScenarioError) as info:
        prepare(load_scenario(SCENARIOS / "xarm7_payload.yaml", overrides))
    message = str(info.value)
    assert "controller.gains.K_D: pd_gravity: fastest closed-loop mode lambda = -20" in message, message
    assert "RK4 is unstable at dt = 0.0015 s" in message and "use dt <= 0.0005 s" in message, message
    # The old check, and what happens when the run goes ahead anyway.
    ok = load_scenario(SCENARIOS / "xarm7_payload.yaml", [*overrides[1:], "simulation.dt=0.001"])
    prep = prepare(ok)
    sim = prep.simulations[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", StiffnessWarning)
        old = check_step(0.0015, Dynamics(prep.robot.model).mass_matrix(sim.q0), sim.controller.gains)
    assert old < 0.5
    fast = Simulation(
        prep.robot,
        sim.controller,
        prep.trajectory,
        dt=0.0015,
        duration=0.3,
        payloads=prep.payloads,
        q0=sim.q0,
        check_stiffness=False,
    )
    with pytest.raises(SimulationDiverged):
        fast.run()
    # At dt = 1 ms it is stable and stiff: the run's accuracy estimate judges it (no warning before the run);
    # without one (outputs.diagnostics: false) a warning names the mode and the step that fixes it.
    assert not prep.warnings, prep.warnings
    blind = prepare(
        load_scenario(
            SCENARIOS / "xarm7_payload.yaml", [*overrides[1:], "simulation.dt=0.001", "outputs.diagnostics=false"]
        )
    )
    assert any(
        "dt * |lambda| = 2.0" in w and "no accuracy estimate follows" in w and "use dt <= 0.000246 s" in w
        for w in blind.warnings
    ), blind.warnings


def test_payload_phase_with_the_fastest_mode_is_named(get_robot):
    # The fastest mode of a PD loop on a light arm is the empty phase; a heavy payload slows it.
    robot = get_robot("two_link_planar")
    payload = Payload.box("tool", 8.0, (0.1, 0.1, 0.1), name="heavy")
    plant = Plant(robot, [ScheduledPayload(payload, 0.5)], 1e-3)
    pd = PD(robot.model, Gains.from_values(2, 1.0, 1.0), PDGains(np.diag([4000.0, 4000.0]), np.diag([300.0, 300.0])))
    setpoint = Setpoint((0.2, 0.3))
    report = check_closed_loop_step(2e-5, pd, plant, setpoint, np.array([0.2, 0.3]), np.zeros(2))
    assert report.phase == 0 and report.stable
    with pytest.raises(StiffnessError, match=r"fastest closed-loop mode lambda = .* RK4 is unstable at dt = 0.01 s"):
        check_closed_loop_step(1e-2, pd, plant, setpoint, np.array([0.2, 0.3]), np.zeros(2))


def test_ratio_never_prints_as_its_limit():
    assert _ratio(0.5004, 0.5) == "0.5004"
    assert _ratio(0.508, 0.5) == "0.508"
    assert float(_ratio(0.50000001, 0.5)) != 0.5
    assert math.isclose(float(_ratio(1.99431, 0.5)), 1.99, rel_tol=1e-9)
