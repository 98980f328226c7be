"""Correctness of the fast paths (not their timings): payload-only kernels, 1-DOF scalar loop, caches."""

import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack.model.identifiability import base_parameters, cached_base_parameters, row_space_projector
from adaptrack.model.regressor import BodyRegressor
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _prepared(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides]))


@pytest.mark.parametrize("name", ["panda_payload.yaml", "ur5_payload.yaml"])
def test_body_regressor_matches_full_regressor(name):
    prep = _prepared(name)
    controller = prep.controllers[0]
    param = controller.parameterization
    fast = BodyRegressor.for_parameterization(prep.robot.model, param)
    assert fast is not None and controller._bodies is not None
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, dq, dq_r, ddq_r = (rng.normal(size=prep.robot.nv) for _ in range(4))
        full = controller.dynamics.slotine_li_regressor(q, dq, dq_r, ddq_r).copy()
        adapted, known_tau = fast.evaluate(q, dq, dq_r, ddq_r)
        scale = max(1.0, np.abs(full).max())
        assert np.abs(adapted - full[:, param.columns]).max() <= 1e-12 * scale
        assert np.abs(known_tau - full @ param.known).max() <= 1e-12 * scale


def test_payload_fast_path_matches_standard_controller():
    prep = _prepared("panda_payload.yaml", "simulation.duration=0.3")
    sim = prep.simulations[0]
    sim.engine = "native"
    assert sim.plan.name == "body"  # compiled, payload-only plan
    fast = sim.run()
    sim.engine = "reference"
    numpy_bodies = sim.run()  # NumPy, payload-only kernels
    sim.controller._bodies = None
    slow = sim.run()  # NumPy, full regressor
    assert np.abs(fast.q - numpy_bodies.q).max() <= 1e-12
    assert np.abs(fast.q - slow.q).max() <= 1e-10
    assert np.abs(fast.theta_hat - slow.theta_hat).max() <= 1e-10
    assert np.abs(fast.tau - slow.tau).max() <= 1e-8


def test_scalar_lesson_path_matches_general_loop():
    prep = _prepared("lesson.yaml", "simulation.duration=3.0")
    sim = prep.simulations[0]
    fast = sim.run()
    assert sim.last_plan.engine == "native" and sim.last_plan.name == "scalar"
    again = sim.run()
    assert np.array_equal(again.q, fast.q) and np.array_equal(again.tau, fast.tau)  # reproducible
    sim.engine = "reference"
    slow = sim.run()
    for field in ("q", "dq", "theta_hat", "s", "V"):
        ref = getattr(slow, field)
        assert np.abs(getattr(fast, field) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), field
    assert np.abs(fast.tau - slow.tau).max() <= 1e-12 * max(1.0, np.abs(slow.tau).max())


def test_cached_base_parameters_and_projector(get_robot):
    robot = get_robot("two_link_planar")
    a, b = cached_base_parameters(robot), cached_base_parameters(robot)
    assert a is b and np.array_equal(a.K, base_parameters(robot).K)
    rng = np.random.default_rng(0)
    W = rng.normal(size=(200, 6)) @ np.diag([1, 1, 1, 1, 0, 0]) @ rng.normal(size=(6, 6))
    _, s, vt = np.linalg.svd(W, full_matrices=False)
    V = vt[s > 1e-9 * s[0]].T
    assert np.allclose(row_space_projector(W), V @ V.T, atol=1e-10)
