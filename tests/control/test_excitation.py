"""Fourier excitation trajectories: derivatives, limits, optimisation, and parameter convergence."""

from __future__ import annotations

import numpy as np
import pytest

from adaptrack.control.trajectories import Fourier, optimize_fourier, sines
from adaptrack.errors import InvalidParameter, ScenarioError
from adaptrack.model.identifiability import base_parameters
from adaptrack.model.regressor import Dynamics


def test_fourier_formula_and_derivatives():
    traj = Fourier(0.2, (0.1, -0.3), ((0.5, -0.2, 0.1), (0.3, 0.0, 0.2)), ((0.1, 0.2, -0.1), (-0.4, 0.1, 0.0)))
    assert traj.nv == 2 and traj.harmonics == 3 and traj.period == pytest.approx(5.0)
    t = np.linspace(0.0, 10.0, 2001)
    q, dq, ddq = traj.sample(t)
    wf = 2 * np.pi * 0.2
    j, expected = 0, 0.1
    for l, (a, b) in enumerate(zip(traj.a[j], traj.b[j]), start=1):  # noqa: E741 - l: the harmonic
        expected = expected + a / (wf * l) * np.sin(wf * l * t) - b / (wf * l) * np.cos(wf * l * t)
    assert np.allclose(q[:, 0], expected, atol=1e-14)
    h = t[1] - t[0]
    assert np.allclose(np.gradient(q, h, axis=0)[1:-1], dq[1:-1], atol=1e-3)
    assert np.allclose(np.gradient(dq, h, axis=0)[1:-1], ddq[1:-1], atol=1e-3)
    assert np.allclose(q[0], q[-1 if t[-1] % 5.0 == 0 else 0], atol=1e-12)  # periodic
    with pytest.raises(InvalidParameter, match="shape"):
        Fourier(0.2, (0.0,), ((0.1, 0.2),), ((0.1,),))
    with pytest.raises(InvalidParameter, match="base_frequency"):
        Fourier(0.0, (0.0,), ((0.1,),), ((0.1,),))
    with pytest.raises(InvalidParameter, match="velocity limit"):
        traj.check_limits([-3, -3], [3, 3], [0.5, 10.0], ["a", "b"])
    with pytest.raises(InvalidParameter, match="joint 'b' moves over"):
        traj.check_limits([-3, -0.31], [3, 3], [10.0, 10.0], ["a", "b"])


def _cond(robot, traj, period):
    base = base_parameters(robot)
    dyn = Dynamics(robot.model)
    t = np.linspace(0.0, period, 64, endpoint=False)
    q, dq, ddq = traj.sample(t)
    W = np.vstack([dyn.standard_regressor(q[k], dq[k], ddq[k])[:, base.independent] for k in range(len(t))])
    return np.linalg.cond(W)


@pytest.mark.parametrize("name", ["lesson_link", "two_link_planar"])
def test_optimised_trajectory_is_well_conditioned_and_within_limits(name, get_robot):
    robot = get_robot(name)
    traj, info = optimize_fourier(robot, harmonics=4, base_frequency=0.1, seed=0, iterations=200)
    again, _ = optimize_fourier(robot, harmonics=4, base_frequency=0.1, seed=0, iterations=200)
    assert traj == again  # seeded: deterministic
    model = robot.model
    traj.check_limits(model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit)
    ext = traj.extremes()
    assert np.all(ext["dq_max"] <= 0.9 * model.velocityLimit + 1e-9)
    assert info["evaluations"] <= 200 and info["stopped"] in ("iterations", "converged")
    reference = sines([0.0] * robot.nv, [[(0.6, 0.5 + 0.1 * j, 0.0), (0.2, 1.2, 0.3 * j)] for j in range(robot.nv)])
    cond_opt, cond_ref = _cond(robot, traj, traj.period), _cond(robot, reference, 4 * np.pi / 0.5)
    print(
        f"\n{name}: cond(W_b) optimised {cond_opt:.3g} (reported {info['cond']:.3g}), lesson-like sines {cond_ref:.3g}"
    )
    assert cond_opt == pytest.approx(info["cond"], rel=1e-6)
    assert cond_opt < 0.2 * cond_ref


def test_scenario_validation_of_fourier(tmp_path):
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    text = (
        "robot: {name: lesson_link}\n"
        "controller: {gains: {Lambda: 3.0, K_D: 8.0}}\n"
        "trajectory: {type: fourier, base_frequency: 0.1, offsets: [0.0], a: [[12.0]], b: [[0.0]]}\n"
        "simulation: {duration: 1.0}\n"
    )
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"trajectory: fourier: joint 'joint' moves over .* outside its limits"):
        prepare(load_scenario(path))
    with pytest.raises(ScenarioError, match="either both 'a' and 'b', or 'optimize'"):
        load_scenario(path, ["trajectory.optimize={harmonics: 2}"])
    ok = prepare(load_scenario(path, ["trajectory.a=[[1.0]]"]))
    assert isinstance(ok.trajectory, Fourier)


def test_lesson_excitation_converges_to_the_truth(tmp_path):
    """The lesson's plant and gains with an optimised excitation: [J, b, h] within 1 % of [2.5, 0.8, 5]."""
    import json

    from adaptrack.outputs.run_outputs import write_outputs
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    prepared = prepare(load_scenario("scenarios/lesson_excitation.yaml"), tmp_path / "out")
    outcome = prepared.execute()
    result = outcome.main
    assert result.completed
    final = result.theta_hat[-1]
    truth = np.array([2.5, 0.8, 5.0])
    error = np.abs(final - truth) / truth
    print(f"\nlesson excitation: final [J, b, h] = {final}, relative errors {error}, RMSE {result.metrics().rmse:.6f}")
    assert np.all(error < 0.01)
    # The lesson's sines leave them > 40 % off: excitation is what made the difference.
    diag = result.diagnostics
    assert diag is not None and np.min(diag.excitation_min_eig[diag.time >= 10.0]) > 0.05
    assert diag.identifiable_error[-1] < 0.02 * diag.identifiable_error[0]
    write_outputs(outcome, plots=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["trajectory_optimization"]["base_rank"] == 4
    assert summary["diagnostics"]["identifiable_error"]["ratio"] < 0.02
    assert (tmp_path / "out" / "diagnostics.csv").is_file()
