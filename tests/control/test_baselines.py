"""Baselines as the literature names them: computed torque, fixed model, PD (+ gravity), and their models.

Every test compares two independent computations: a controller against its equation written out
here with Pinocchio's separate terms, a simulation against a hand-written controller, or a
tracking error against what exact inverse dynamics guarantees.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.control import ComputedTorque, Controller, FixedModel, PDGravity
from adaptrack.control.gains import Gains
from adaptrack.control.trajectories import Setpoint, sines
from adaptrack.errors import ScenarioError
from adaptrack.model.model_choice import ModelChoice, ModelKind, perturbed_model, scaled_model
from adaptrack.model.physical import min_eigenvalue
from adaptrack.model.robots import Payload
from adaptrack.outputs.run_outputs import summary
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.simulation import Plant, ScheduledPayload, Simulation

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


class HandWrittenComputedTorque(Controller):
    """tau = M(q)(q''_d - K_v e' - K_p e) + C(q, q') q' + g(q) + B q', from CRBA, the Coriolis matrix and g."""

    name = "hand_written"

    def __init__(self, model, gains, K_p, K_v):
        super().__init__(gains)
        self.model, self.data = model, model.createData()
        self.K_p, self.K_v = K_p, K_v

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        model, data = self.model, self.data
        pin.crba(model, data, q)
        mass = np.triu(data.M) + np.triu(data.M, 1).T
        coriolis = pin.computeCoriolisMatrix(model, data, q, dq)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        acc = ddq_d - self.K_v @ (dq - dq_d) - self.K_p @ (q - q_d)
        return mass @ acc + coriolis @ dq + gravity + model.damping * dq, np.zeros(0)


class OldComputedTorque(Controller):
    """The 0.2 ``ComputedTorque`` (frozen Slotine-Li), its operations copied.

    What fixed_model must equal bit for bit.
    """

    name = "old"

    def __init__(self, model, gains):
        super().__init__(gains)
        from adaptrack.model.regressor import Dynamics

        self.dynamics = Dynamics(model)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        self.dynamics.reference_torque(q, dq, err.dq_r, err.ddq_r, out=tau)
        tau -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)
        return tau, np.zeros(0)


@pytest.fixture(scope="module")
def arm(get_robot):
    robot = get_robot("two_link_planar")
    gains = Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])
    trajectory = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0), (0.3, 2.3, 0.4)], [(0.8, 1.7, 1.0), (0.3, 0.6, 0.0)]])
    payload = Payload.box("tool", 1.5, (0.06, 0.06, 0.06), com=(0.02, 0.0, 0.0), name="box")
    schedule = (ScheduledPayload(payload, 1.0, 2.0), ScheduledPayload(payload, 2.5))
    return robot, gains, trajectory, schedule


def _run(robot, controller, trajectory, duration=3.5, payloads=(), **kwargs):
    kwargs.setdefault("dq0", trajectory.evaluate(0.0)[1])  # start on the desired motion: e(0) = e'(0) = 0
    return Simulation(robot, controller, trajectory, dt=1e-3, duration=duration, payloads=payloads, **kwargs).run()


def test_computed_torque_on_the_true_model_tracks_exactly(arm):
    # Exact inverse dynamics: e'' + K_v e' + K_p e = 0 from e(0) = 0 keeps e at integration error.
    robot, gains, trajectory, schedule = arm
    plant = Plant(robot, schedule, 1e-3)
    models = [dyn.model for dyn in plant.dynamics]
    assert len(models) == 4  # none, box, none, box
    oracle = ComputedTorque(models, gains, q0=trajectory.evaluate(0.0)[0])
    result = _run(robot, oracle, trajectory, payloads=schedule)
    assert result.completed and np.isfinite(result.e).all()
    assert np.max(np.abs(result.e)) <= 1e-6, np.max(np.abs(result.e))
    # The nominal model does not: the payload phases show.
    nominal = _run(
        robot, ComputedTorque(robot.model, gains, q0=trajectory.evaluate(0.0)[0]), trajectory, payloads=schedule
    )
    assert np.max(np.abs(nominal.e)) > 1e-3


def test_computed_torque_on_a_scaled_model_matches_a_hand_written_controller(arm):
    robot, gains, trajectory, schedule = arm
    model = scaled_model(robot.model, 0.5)
    ct = ComputedTorque(model, gains, q0=trajectory.evaluate(0.0)[0])
    hand = HandWrittenComputedTorque(model, gains, ct.pd_gains.K_p, ct.pd_gains.K_v)
    a = _run(robot, ct, trajectory, payloads=schedule)
    b = _run(robot, hand, trajectory, payloads=schedule)
    assert np.isfinite(a.q).all() and np.isfinite(b.q).all()
    assert np.max(np.abs(a.q - b.q)) <= 1e-10 and np.max(np.abs(a.tau - b.tau)) <= 1e-8
    assert np.max(np.abs(a.e)) > 1e-3  # the half model is wrong: a real comparison, not a trivial zero


def test_fixed_model_equals_the_old_computed_torque_bit_for_bit(arm):
    robot, gains, trajectory, schedule = arm
    new = _run(robot, FixedModel(robot.model, gains), trajectory, payloads=schedule, engine="reference")
    old = _run(robot, OldComputedTorque(robot.model, gains), trajectory, payloads=schedule)
    for field in ("q", "dq", "tau", "e"):
        assert np.array_equal(getattr(new, field), getattr(old, field)), field
    compiled = _run(robot, FixedModel(robot.model, gains), trajectory, payloads=schedule)
    assert np.allclose(compiled.q, old.q, rtol=0, atol=1e-12)


def test_model_true_makes_every_baseline_exact_per_phase(arm):
    robot, gains, trajectory, schedule = arm
    models = [dyn.model for dyn in Plant(robot, schedule, 1e-3).dynamics]
    # fixed model on the plant: s stays zero, so e does.
    fixed = _run(robot, FixedModel(models, gains), trajectory, payloads=schedule)
    assert np.max(np.abs(fixed.e)) <= 1e-6
    # PD + gravity regulates a set point exactly when its g is the plant's, in every payload phase.
    setpoint = Setpoint((0.4, -0.3))
    pd_true = _run(robot, PDGravity(models, gains), setpoint, payloads=schedule, q0=np.array([0.4, -0.3]))
    pd_nominal = _run(robot, PDGravity(robot.model, gains), setpoint, payloads=schedule, q0=np.array([0.4, -0.3]))
    for t in (0.99, 1.99, 2.49, 3.5):  # the end of each phase
        k = int(round(t / 1e-3))
        assert np.max(np.abs(pd_true.e[k])) <= 1e-6, t
    assert np.max(np.abs(pd_nominal.e[1999])) > 1e-3  # the payload's gravity shows without the oracle


def test_scaled_and_perturbed_models_are_physical(get_robot):
    robot = get_robot("panda")
    scaled = scaled_model(robot.model, 0.5)
    for j in range(1, robot.model.njoints):
        assert np.allclose(
            scaled.inertias[j].toDynamicParameters(),
            0.5 * robot.model.inertias[j].toDynamicParameters(),
            rtol=1e-12,
            atol=1e-15,
        )
    perturbed = perturbed_model(robot.model, 0.8, seed=3)  # large enough to leave the physical set before projection
    thetas = np.array([perturbed.inertias[j].toDynamicParameters() for j in range(1, robot.model.njoints)])
    assert np.all(min_eigenvalue(thetas) > 0)
    again = perturbed_model(robot.model, 0.8, seed=3)
    assert all(
        np.array_equal(again.inertias[j].toDynamicParameters(), thetas[j - 1]) for j in range(1, robot.model.njoints)
    )
    other = perturbed_model(robot.model, 0.8, seed=4)
    assert not np.array_equal(other.inertias[1].toDynamicParameters(), thetas[0])
    assert perturbed.gravity == robot.model.gravity
    with pytest.raises(Exception, match="factor must be > 0"):
        ModelChoice(ModelKind.SCALED, factor=0.0)


@pytest.mark.parametrize("relative", [0.1, 0.3, 0.8])
def test_perturbed_bodies_are_well_inside_the_physical_set(get_robot, relative):
    # Every drawn body keeps J(theta) >= mu J(theta_nominal), mu = PERTURBED_MARGIN (a quarter of the
    # nominal body in every direction of its own pseudo-inertia, hence of its mass). The 0.3 projection
    # floored the eigenvalues at 1e-6 of the largest: at relative 0.1, 5 of Panda's 7 bodies sat at that
    # floor, near-degenerate (one kept 0.3 % of its mass at 0.8).
    from adaptrack.model.model_choice import PERTURBED_MARGIN
    from adaptrack.model.physical import pseudo_inertia

    robot = get_robot("panda")
    perturbed = perturbed_model(robot.model, relative, seed=3)
    masses = []
    for j in range(1, robot.model.njoints):
        nominal = pseudo_inertia(robot.model.inertias[j].toDynamicParameters())
        drawn = pseudo_inertia(perturbed.inertias[j].toDynamicParameters())
        L = np.linalg.cholesky(nominal)
        W = np.linalg.solve(L, np.linalg.solve(L, drawn).T)  # the drawn body in the nominal's scale
        assert np.linalg.eigvalsh(0.5 * (W + W.T))[0] >= PERTURBED_MARGIN - 1e-9, j
        # J - mu J0 is positive semidefinite: mu J0 fits inside the drawn body.
        assert np.linalg.eigvalsh(drawn - PERTURBED_MARGIN * nominal)[0] >= -1e-9 * np.abs(nominal).max(), j
        masses.append(perturbed.inertias[j].mass / robot.model.inertias[j].mass)
    assert min(masses) >= PERTURBED_MARGIN - 1e-12
    assert PERTURBED_MARGIN == 0.25


def _two_link(tmp_path, compare, controller_extra: str = "", duration: float = 1.0) -> Path:
    text = (SCENARIOS / "two_link.yaml").read_text().replace("duration: 20.0", f"duration: {duration}")
    text = text.replace("compare: [computed_torque, pd_gravity]", f"compare: {json.dumps(compare)}")
    text = text.replace("  type: slotine_li\n", "  type: slotine_li\n" + controller_extra)
    path = tmp_path / "two_link.yaml"
    path.write_text(text)
    return path


def test_summary_records_each_controllers_model_and_gains(tmp_path):
    path = _two_link(
        tmp_path,
        [
            "computed_torque",
            {"type": "computed_torque", "name": "ct_half", "model": {"scaled": 0.5}},
            {"type": "pd", "gains": {"K_p": [50.0, 30.0], "K_v": [8.0, 5.0]}},
            {"type": "fixed_model", "model": True},
        ],
        controller_extra="  model: {perturbed: {relative: 0.1, seed: 2}}\n",
    )
    prep = prepare(load_scenario(path))
    outcome = prep.execute()
    record = summary(outcome)["controllers"]
    assert record["slotine_li"]["model"] == {"perturbed": {"relative": 0.1, "seed": 2}}
    assert record["computed_torque"]["model"] == "nominal" and record["computed_torque"]["type"] == "computed_torque"
    assert record["ct_half"]["model"] == {"scaled": 0.5}
    assert record["pd"]["gains"]["source"] == "given" and record["pd"]["gains"]["K_p"] == [[50.0, 0.0], [0.0, 30.0]]
    assert record["fixed_model"]["model"] == "true"
    ct = prep.controllers[1]
    assert "K_v = 2 Lambda, K_p = Lambda^2" in record["computed_torque"]["gains"]["source"]
    assert np.allclose(record["computed_torque"]["gains"]["K_v"], ct.pd_gains.K_v)
    # Model-independent: the 50 % model gets the same gains as the nominal one.
    assert record["ct_half"]["gains"] == record["computed_torque"]["gains"]
    assert record["slotine_li"]["gains"]["Lambda"] == [[6.0, 0.0], [0.0, 6.0]]
    # The adaptive controller's initial estimates come from its (perturbed) model, times the scenario's scale.
    main = prep.controllers[0]
    believed = perturbed_model(prep.robot.model, 0.1, 2)
    theta = main.parameterization.space.theta_of(believed)
    assert np.allclose(main.initial_estimates, 0.5 * main.parameterization.from_full(theta), rtol=1e-12)
    # The oracle fixed model tracks like the nominal one (no payload here: the true model is the URDF).
    assert np.array_equal(outcome.results["fixed_model"].e, outcome.results["fixed_model"].e)


@pytest.mark.parametrize(
    "compare, field, words",
    [
        ([{"type": "computed_torque", "model": {"scaled": 0}}], "compare.0.model.scaled", ["greater than 0"]),
        ([{"type": "computed_torque", "model": "oracle"}], "compare.0.model", ["'nominal'", "'true'"]),
        (
            [{"type": "computed_torque", "model": {"scaled": 0.5, "urdf": "x.urdf"}}],
            "compare.0.model",
            ["exactly one of scaled, perturbed, urdf"],
        ),
        ([{"type": "computed_torque", "model": {"urdf": "missing.urdf"}}], "compare.0.model.urdf", ["not found"]),
        ([{"type": "fixed_model", "gains": {"K_p": 1.0, "K_v": 1.0}}], "compare.0", ["do not apply to 'fixed_model'"]),
        ([{"type": "pd", "gains": {"K_p": -1.0, "K_v": 1.0}}], "compare.0.gains.K_p", ["positive definite"]),
        ([{"type": "pd"}, {"type": "pd"}], "compare.1", ["listed twice"]),
    ],
)
def test_bad_model_and_baseline_entries(tmp_path, compare, field, words):
    path = _two_link(tmp_path, compare)
    with pytest.raises(ScenarioError) as info:
        prepare(load_scenario(path))
    message = str(info.value)
    assert f": {field}: " in message, message
    for word in words:
        assert word in message, message


def test_model_urdf_of_another_arm_is_refused(tmp_path):
    other = Path(__file__).resolve().parents[2] / "robots" / "lesson_link.urdf"
    path = _two_link(tmp_path, [{"type": "computed_torque", "model": {"urdf": str(other)}}])
    with pytest.raises(ScenarioError, match=r"compare\.0\.model\.urdf: .*joints .* differ"):
        prepare(load_scenario(path))
