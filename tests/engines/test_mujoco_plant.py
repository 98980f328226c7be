"""The MuJoCo plant: MuJoCo's own compile of the URDF, the same physics as the Pinocchio plant.

The main check drives both engines with the torques a closed-loop run logged, at the states it
logged, in every payload phase: MuJoCo's ``mj_forward`` accelerations must equal Pinocchio's
ABA (with the URDF damping) to 1e-6 relative. Two independent implementations (parsers,
inertia handling, dynamics algorithms) agreeing is the evidence that the model was built right.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adaptrack.engines.mujoco_plant import MujocoPlant, MujocoSettings, mujoco_urdf
from adaptrack.errors import InvalidParameter, ModelError
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Payload, load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.simulation import ScheduledPayload

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    assert np.isfinite(a).all() and np.isfinite(b).all()
    return float(np.max(np.abs(a - b)) / max(1e-12, np.max(np.abs(b))))


@pytest.mark.parametrize(
    ("scenario", "duration"),
    [("panda_payload_swap", 18.0), ("ur5_payload", 3.0), ("xarm7_payload", 3.0), ("two_link", 3.0), ("lesson", 3.0)],
)
def test_mujoco_reproduces_pinocchio_accelerations_on_logged_runs(scenario, duration):
    prepared = prepare(load_scenario(SCENARIOS / f"{scenario}.yaml", [f"simulation.duration={duration}"]))
    sim = prepared.simulations[0]
    result = sim.run()
    assert result.completed
    plant = sim.plant
    events = [step * sim.dt for step in plant.phase_steps]
    mujoco_plant = MujocoPlant(prepared.robot, prepared.payloads, MujocoSettings(ctrlrange=False), event_times=events)
    assert mujoco_plant.attached == plant.attached
    samples = np.unique(np.linspace(0, len(result.time) - 1, 120).astype(int))
    worst = {}
    for k in samples:
        phase = int(result.phase[k])
        q, dq, tau = result.q[k], result.dq[k], result.tau[k]
        expected = plant.dynamics[phase].forward_dynamics(q, dq, tau)
        got = mujoco_plant.acceleration(q, dq, tau, phase)
        worst[phase] = max(worst.get(phase, 0.0), _relative_error(got, expected))
    print(f"\n{scenario}: worst relative acceleration error per phase {worst}")
    assert set(worst) == set(range(len(plant.phase_steps)))  # every payload phase was checked
    assert max(worst.values()) <= 1e-6


def test_armature_damping_and_locked_joints_at_an_angle_match_pinocchio():
    robot = load_robot("panda", lock_positions={"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.01})
    armature, damping = np.linspace(0.05, 0.2, 7), np.linspace(0.5, 2.0, 7)
    payload = Payload.box("panda_joint7", 1.5, (0.08, 0.05, 0.1), com=(0.01, 0.02, 0.04), name="box")
    settings = MujocoSettings(armature=tuple(armature), damping=tuple(damping), ctrlrange=False)
    plant = MujocoPlant(robot, [ScheduledPayload(payload)], settings)
    model = robot.with_payloads([payload])
    model.armature[:] = armature
    model.damping[:] = damping
    dynamics = Dynamics(model)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, dq, tau = rng.uniform(-1.5, 1.5, 7), rng.normal(size=7), rng.normal(scale=5.0, size=7)
        assert _relative_error(plant.acceleration(q, dq, tau), dynamics.forward_dynamics(q, dq, tau)) <= 1e-9
    # Locking at a non-zero position moved the fingers (a different hand inertia than at 0).
    neutral = MujocoPlant(load_robot("panda"), [ScheduledPayload(payload)], settings)
    q, dq, tau = np.full(7, 0.3), np.zeros(7), np.zeros(7)
    assert _relative_error(neutral.acceleration(q, dq, tau), plant.acceleration(q, dq, tau)) > 1e-6


def test_ctrlrange_clips_at_the_effort_limits_and_contacts_and_limits_are_off():
    robot = load_robot("panda")
    assert np.all(np.isinf(MujocoPlant(robot).torque_limits))  # off unless asked for (as the Pinocchio plant)
    plant = MujocoPlant(robot, settings=MujocoSettings(ctrlrange=True))
    limits = np.asarray(robot.model.effortLimit, float)
    assert np.array_equal(plant.torque_limits, limits)
    q, dq = np.zeros(7), np.zeros(7)
    huge = 10.0 * limits
    dynamics = Dynamics(robot.model)
    assert _relative_error(plant.acceleration(q, dq, huge), dynamics.forward_dynamics(q, dq, limits)) <= 1e-9
    import mujoco

    flags = plant.model.opt.disableflags
    assert flags & mujoco.mjtDisableBit.mjDSBL_CONTACT and flags & mujoco.mjtDisableBit.mjDSBL_LIMIT
    assert plant.model.ngeom == 0  # no meshes reach MuJoCo
    assert "<visual" not in mujoco_urdf(robot) and "<collision" not in mujoco_urdf(robot)
    assert np.allclose(plant.model.opt.gravity, robot.model.gravity.linear)


def test_integrators_step_the_state_and_a_phase_switch_carries_it():
    robot = load_robot("two_link_planar")
    payload = ScheduledPayload(Payload.sphere("tool", 0.5, 0.03, name="ball"), 0.0, 0.05)
    finals = {}
    for integrator in ("implicitfast", "rk4", "euler"):
        plant = MujocoPlant(robot, [payload], MujocoSettings(integrator=integrator, timestep=1e-4))
        plant.reset(np.array([0.3, -0.2]), np.zeros(2))
        plant.set_torque(np.zeros(2))
        plant.step(500)
        plant.set_phase(1)
        assert plant.data.time == pytest.approx(0.05)
        plant.step(500)
        finals[integrator] = np.concatenate([plant.q, plant.dq])
    assert np.all(np.isfinite(list(finals.values())))
    # The same free swing by three integrators: close (first order in the step), not identical.
    assert np.max(np.abs(finals["rk4"] - finals["implicitfast"])) < 2e-2
    assert not np.array_equal(finals["rk4"], finals["euler"])


def test_bad_settings_are_rejected_with_the_allowed_values():
    with pytest.raises(InvalidParameter, match="integrator must be one of implicitfast, rk4, euler, got 'rk45'"):
        MujocoSettings(integrator="rk45")
    with pytest.raises(InvalidParameter, match="timestep must be a positive number of seconds, got -0.001"):
        MujocoSettings(timestep=-1e-3)
    with pytest.raises(InvalidParameter, match="frictionloss: values must be finite and >= 0"):
        MujocoSettings(frictionloss=(-1.0,))
    with pytest.raises(InvalidParameter, match=r"armature: expected 2 values \(joints shoulder, elbow\), got 3"):
        MujocoPlant(load_robot("two_link_planar"), settings=MujocoSettings(armature=(0.1, 0.1, 0.1)))
    robot = load_robot("panda")
    with pytest.raises(ModelError, match="neither a link nor a joint"):
        MujocoPlant(robot, [ScheduledPayload(Payload.sphere("universe", 1.0, 0.05))])


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["plant.integrator=rk4"], "plant: 'integrator' applies to engine 'mujoco' only (engine is 'pinocchio')"),
        (
            ["plant.engine=mujoco", "plant.timestep=0.0003"],
            "plant.timestep: 0.0003 s must divide simulation.dt = 0.001 s (choose dt / k, e.g. 0.0005)",
        ),
        (
            ["plant.engine=mujoco", "plant.integrator=rk45"],
            "plant.integrator: got 'rk45'; allowed values: 'implicitfast', 'rk4' or 'euler'",
        ),
        (["plant.engine=ode"], "plant.engine: got 'ode'; allowed values: 'pinocchio' or 'mujoco'"),
        (["plant.engine=mujoco", "plant.frictionloss=[0.1, 0.2]"], "plant.frictionloss: expected 1 values"),
    ],
)
def test_bad_plant_settings_in_a_scenario_are_one_line_errors(overrides, message, capsys):
    from adaptrack.cli.main import main

    args = ["check", str(SCENARIOS / "lesson.yaml")]
    for item in overrides:
        args += ["--set", item]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"adaptrack: error: {SCENARIOS / 'lesson.yaml'}")
    assert message in err, err
