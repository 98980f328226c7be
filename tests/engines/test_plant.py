"""Realistic plants and digital control: sampled ZOH, saturation, noise, Coulomb, armature, diagnostics."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from adaptrack.control import PDGravity, SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient
from adaptrack.control.trajectories import sines
from adaptrack.errors import InvalidParameter, SimulationDiverged
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.sim.simulation import Simulation

TRAJ = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0), (0.3, 2.3, 0.4)], [(0.8, 1.7, 1.0), (0.3, 0.6, 0.0)]])


def _two_link_controller(robot, **space_options):
    space = ParameterSpace.for_robot(robot, **space_options)
    theta = space.theta_of(robot.model)
    gamma = np.where(np.arange(space.size) < space.n_inertial, 0.5, 0.1)
    return SlotineLi(
        robot.model,
        Parameterization.full(space),
        Gradient(gamma, space.size),
        Gains.from_values(2, [6.0, 6.0], [12.0, 4.0]),
        theta * 0.5,
    )


@pytest.fixture(scope="module")
def continuous_two_link():
    from adaptrack.model.robots import load_robot

    robot = load_robot("two_link_planar")
    return robot, Simulation(robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=8.0).run()


def test_sampled_1khz_matches_continuous(continuous_two_link):
    robot, cont = continuous_two_link
    for integrator in ("euler", "rk4"):
        sampled = Simulation(
            robot,
            _two_link_controller(robot),
            TRAJ,
            dt=1e-3,
            duration=8.0,
            mode="sampled",
            control_rate=1000.0,
            adaptation_integrator=integrator,
        ).run()
        a, b = cont.metrics().rmse, sampled.metrics().rmse
        print(f"\ncontinuous RMSE {a:.6g} rad, sampled 1 kHz ({integrator}) {b:.6g} rad: {100 * (b / a - 1):+.2f} %")
        assert sampled.completed and abs(b / a - 1.0) < 0.05
        assert sampled.tau_command is not None and np.array_equal(sampled.tau, sampled.tau_command)
        assert sampled.V is not None


def test_sampled_zero_order_hold(get_robot):
    robot = get_robot("two_link_planar")
    result = Simulation(
        robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=0.2, mode="sampled", control_rate=100.0
    ).run()
    # Torque and estimates change only at the 10 ms sample instants.
    changes = np.flatnonzero(np.any(np.diff(result.tau, axis=0) != 0, axis=1)) + 1
    assert set(changes.tolist()) <= set(range(0, 201, 10))
    est = np.flatnonzero(np.any(np.diff(result.theta_hat, axis=0) != 0, axis=1)) + 1
    assert set(est.tolist()) <= set(range(0, 201, 10)) and len(est) > 5
    with pytest.raises(InvalidParameter, match="whole number of steps"):
        Simulation(robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=0.2, mode="sampled", control_rate=300.0)
    with pytest.raises(InvalidParameter, match="control_rate"):
        Simulation(robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=0.2, mode="sampled")


def test_low_control_rate_diverges_and_cli_exits_3(get_robot, tmp_path):
    robot = get_robot("two_link_planar")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(SimulationDiverged) as info:
            Simulation(
                robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=8.0, mode="sampled", control_rate=50.0
            ).run()
    assert info.value.result is not None and not info.value.result.completed
    assert "exceeds" in str(info.value) or "not finite" in str(info.value)
    from adaptrack.cli.main import main

    code = main(
        [
            "run",
            "scenarios/two_link_sampled.yaml",
            "--set",
            "simulation.control_rate=50",
            "--set",
            "simulation.duration=5",
            "--out",
            str(tmp_path / "out"),
            "--no-plots",
            "--quiet",
        ]
    )
    assert code == 3
    import json

    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["complete"] is False and "diverged" in summary["controllers"]["slotine_li"]


def test_saturation_clips_the_applied_torque(get_robot):
    robot = get_robot("two_link_planar")
    gains = Gains.from_values(2, 20.0, [200.0, 80.0])
    step = sines([0.0, 0.0], [[(1.5, 2.0, 0.0)], [(1.5, 2.5, 0.0)]])
    result = Simulation(
        robot,
        PDGravity(robot.model, gains),
        step,
        dt=1e-3,
        duration=1.0,
        saturation=True,
        q0=np.array([1.0, -1.0]),
        check_stiffness=False,
    ).run()
    limits = robot.model.effortLimit
    assert np.all(np.abs(result.tau) <= limits + 1e-12)
    assert np.any(np.abs(result.tau_command) > limits)  # the command did exceed them
    clipped = np.abs(result.tau_command) > limits
    assert np.allclose(np.abs(result.tau[clipped]), np.broadcast_to(limits, result.tau.shape)[clipped])


def test_noise_is_seeded_and_reproducible(get_robot, tmp_path):
    robot = get_robot("two_link_planar")

    def run(seed):
        return Simulation(
            robot,
            _two_link_controller(robot),
            TRAJ,
            dt=1e-3,
            duration=1.0,
            seed=seed,
            sensor_noise=(1e-3, 1e-2),
            torque_noise=0.05,
        ).run()

    a, b, c = run(3), run(3), run(4)
    a.to_csv(tmp_path / "a.csv")
    b.to_csv(tmp_path / "b.csv")
    c.to_csv(tmp_path / "c.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert (tmp_path / "a.csv").read_bytes() != (tmp_path / "c.csv").read_bytes()
    assert "tau_cmd_shoulder" in (tmp_path / "a.csv").read_text().splitlines()[0]
    ratio = a.tau / a.tau_command
    spread = np.std(ratio[np.abs(a.tau_command) > 1e-3])
    assert 0.03 < spread < 0.07  # 5 % relative torque noise
    ideal = Simulation(robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=1.0).run()
    assert not np.array_equal(ideal.q, a.q) and np.max(np.abs(ideal.q - a.q)) < 0.05


def test_coulomb_and_armature_in_the_plant(get_robot):
    robot = get_robot("two_link_planar")
    coulomb, armature = np.array([2.0, 1.0]), np.array([0.3, 0.1])
    sim = Simulation(
        robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=2.0, coulomb=coulomb, armature=armature
    )
    plant = sim.plant.dynamics[0]
    assert np.array_equal(plant.model.friction, coulomb) and np.array_equal(plant.model.armature, armature)
    assert not np.any(robot.model.friction) and not np.any(robot.model.armature)  # nominal untouched
    q, dq, tau = np.array([0.3, -0.4]), np.array([0.5, -0.2]), np.array([1.0, 2.0])
    nominal = Dynamics(robot.model)
    expected_mass = nominal.mass_matrix(q) + np.diag(armature)
    assert np.allclose(plant.mass_matrix(q), expected_mass)  # CRBA includes the armature
    friction = coulomb * np.tanh(dq / 0.02)
    bias = nominal.reference_torque(q, dq, dq, np.zeros(2))  # C(q, dq) dq + g + B dq
    expected = np.linalg.solve(expected_mass, tau - friction - bias)
    assert np.allclose(plant.forward_dynamics(q, dq, tau), expected, atol=1e-10)
    unmodeled = sim.run()
    ideal = Simulation(robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=2.0).run()
    assert unmodeled.metrics().rmse > 1.1 * ideal.metrics().rmse  # unmodeled friction and inertia cost tracking
    assert unmodeled.V is not None  # truth (inertial + viscous) representable; V is still logged


def test_modeled_coulomb_and_armature_adapt_exactly(get_robot):
    """With Coulomb and armature columns in the controller, the model structure is exact again."""
    robot = get_robot("two_link_planar")
    coulomb, armature = np.array([2.0, 1.0]), np.array([0.3, 0.1])
    ctrl = _two_link_controller(robot, coulomb=True, armature=True)
    assert ctrl.parameterization.size == 26
    sim = Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=4.0, coulomb=coulomb, armature=armature)
    result = sim.run()
    truth = result.theta_true[-1]
    names = result.parameter_names
    assert truth[names.index("shoulder.coulomb")] == 2.0 and truth[names.index("elbow.armature")] == 0.1
    assert result.V is not None and np.max(np.diff(result.V)) <= 1e-7 * result.V[0]


def test_diagnostics_from_logged_arrays(get_robot):
    robot = get_robot("two_link_planar")
    result = Simulation(
        robot, _two_link_controller(robot), TRAJ, dt=1e-3, duration=6.0, diagnostics=True, diagnostics_window=2.0
    ).run()
    diag = result.diagnostics
    assert diag is not None and diag.time[0] == 0.0 and len(diag.time) == 601
    assert diag.base_rank == 8 and diag.excited_rank == 8
    # Full parameterization: 22 adapted, only 8 combinations identifiable -> singular Gram.
    assert np.all(diag.excitation_min_eig < 1e-8 * np.max(diag.excitation_min_eig + 1))
    assert np.all(np.isinf(diag.excitation_cond[10:]) | (diag.excitation_cond[10:] > 1e6))
    assert diag.identifiable_error[-1] < diag.identifiable_error[0]
    assert diag.bodies == ("upper_arm", "forearm") and diag.pseudo_inertia_min_eig.shape == (601, 2)
    summary = diag.summary()
    assert summary["identifiable_error"]["base_rank"] == 8 and "physical" in summary
    header, data = diag.columns()
    assert header[:3] == ["time", "excitation_min_eig", "excitation_cond"] and data.shape[0] == 601


def test_lesson_diagnostics_show_poor_excitation():
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    outcome = prepare(load_scenario("scenarios/lesson.yaml", ["simulation.duration=10"])).execute()
    diag = outcome.main.diagnostics
    assert diag is not None  # on by default (outputs.diagnostics)
    assert np.all(diag.excitation_min_eig[200:] > 0) and np.all(np.isfinite(diag.excitation_cond[200:]))
    # J, b, h are combinations, not a body's ten parameters: no physical-consistency verdict, and why.
    assert diag.pseudo_inertia_min_eig is None and diag.bodies == ()
    assert "no body has all ten inertial parameters estimated" in diag.summary()["physical"]["absent"]


def test_urdf_friction_only_on_request(get_robot):
    from adaptrack.sim.simulation import Plant

    robot = get_robot("xarm7")  # its URDF has <dynamics friction="1">
    assert np.all(robot.model.friction > 0)
    q, dq, tau = np.zeros(7), np.full(7, 0.5), np.zeros(7)
    default = Plant(robot).dynamics[0]
    urdf = Plant(robot, coulomb="urdf", coulomb_epsilon=0.02).dynamics[0]
    assert np.allclose(urdf.model.friction, robot.model.friction)
    mass = urdf.mass_matrix(q)
    delta = default.forward_dynamics(q, dq, tau) - urdf.forward_dynamics(q, dq, tau)
    assert np.allclose(mass @ delta, robot.model.friction * np.tanh(0.5 / 0.02), atol=1e-9)
    with pytest.raises(InvalidParameter, match="'urdf'"):
        Plant(robot, coulomb="yes")
