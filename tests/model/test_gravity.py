"""``simulation.gravity``: one vector for the plant, every controller's model and the regressor."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.errors import ScenarioError
from adaptrack.model.regressor import Dynamics
from adaptrack.outputs.run_outputs import summary
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _gravity_by_potential(model, q, gamma, h=1e-6):
    r""":math:`g(q) = \partial U/\partial q`, :math:`U = -\sum_i m_i\gamma^T p_{c_i}(q)`, by central differences."""
    data = model.createData()

    def potential(q):
        pin.forwardKinematics(model, data, q)
        return -sum(
            model.inertias[j].mass * gamma @ data.oMi[j].act(model.inertias[j].lever) for j in range(1, model.njoints)
        )

    return np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(model.nv)])


@pytest.mark.parametrize("gravity", [[0.0, 0.0, 0.0], [0.0, 0.0, -1.62], [3.0, -2.0, -9.81]])
def test_gravity_reaches_plant_controllers_and_regressor(gravity):
    prep = prepare(
        load_scenario(
            SCENARIOS / "two_link.yaml",
            [
                f"simulation.gravity={gravity}",
                "simulation.duration=0.1",
                "compare=[fixed_model, computed_torque, pd_gravity]",
            ],
        )
    )
    gamma = np.array(gravity)
    q = np.array([0.4, -1.1])
    expected = _gravity_by_potential(prep.robot.model, q, gamma)
    for sim in prep.simulations:
        for dyn in sim.plant.dynamics:
            assert np.allclose(dyn.gravity(q), _gravity_by_potential(dyn.model, q, gamma), rtol=0, atol=1e-7)
        controller = sim.controller
        assert np.allclose(controller.dynamics.gravity(q), expected, rtol=0, atol=1e-7), controller.name
    # The regressor: Y(q, 0, 0, 0) theta = g(q) under the scenario's gravity.
    main = prep.controllers[0]
    space = main.parameterization.space
    theta = space.theta_of(prep.robot.model)
    regressor = Dynamics.for_space(main.dynamics.model, space).slotine_li_regressor(
        q, np.zeros(2), np.zeros(2), np.zeros(2)
    )
    assert np.allclose(regressor @ theta, expected, rtol=0, atol=1e-7)
    assert summary(prep.execute())["simulation"]["gravity"] == gravity


def test_zero_gravity_lets_plain_pd_regulate_exactly():
    # A vertical-plane arm: plain PD holds a set point with an offset under gravity, none without it.
    base = [
        "trajectory.type=setpoint",
        "trajectory.position=[0.3, 0.5]",
        "trajectory.sines=null",
        "trajectory.offsets=null",
        "robot.initial_q=[0.3, 0.5]",
        "simulation.duration=3.0",
        "controller.type=pd",
        "compare=[]",
    ]
    offsets = {}
    for g in ("[0, 0, 0]", "[0, 0, -9.81]"):
        prep = prepare(load_scenario(SCENARIOS / "two_link.yaml", [*base, f"simulation.gravity={g}"]))
        result = prep.execute().main
        offsets[g] = float(np.max(np.abs(result.e[-1])))
    assert offsets["[0, 0, 0]"] <= 1e-12
    assert offsets["[0, 0, -9.81]"] > 1e-2


def test_bad_gravity_is_refused():
    with pytest.raises(ScenarioError, match=r"simulation\.gravity: .*(at least 3|at most 3)"):
        load_scenario(SCENARIOS / "two_link.yaml", ["simulation.gravity=[0, -9.81]"])
