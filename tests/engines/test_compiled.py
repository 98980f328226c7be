"""The native engine (adaptrack.engines.compiled's workspace, the C++ loops) against the reference engine (NumPy loops).

Both compute the same formulas in a different order of floating-point operations (the
compiled one with plain loops, the reference with NumPy/BLAS), so agreement to ~1e-12 over
a closed-loop run is a comparison between two independent codings of the controller, the
RK4 bookkeeping and the plant's friction.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack.control import SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient
from adaptrack.control.trajectories import sines
from adaptrack.errors import SimulationDiverged
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.robots import Payload
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.simulation import ScheduledPayload, Simulation

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TWO_LINK_TRAJ = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0), (0.3, 2.3, 0.4)], [(0.8, 1.7, 1.0), (0.3, 0.6, 0.0)]])


#: The compiled side and the reference side of each comparison.
ENGINE = {True: "native", False: "reference"}


def _close(a, b, rel=1e-12):
    scale = max(1.0, float(np.max(np.abs(b))))
    return float(np.max(np.abs(a - b))) <= rel * scale


def _compare_runs(make_sim, fields=("q", "dq", "theta_hat", "tau", "V")):
    compiled_sim, reference_sim = make_sim(True), make_sim(False)
    assert compiled_sim.plan.engine == "native" and reference_sim.plan.engine == "reference"
    a, b = compiled_sim.run(), reference_sim.run()
    for field in fields:
        if getattr(b, field) is None:
            continue
        assert _close(getattr(a, field), getattr(b, field)), field
    return a, b


def _two_link(param_kind="full", gamma=None, space_kwargs=None, **sim_kwargs):
    from adaptrack.model.robots import load_robot

    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot, **(space_kwargs or {}))
    theta = space.theta_of(robot.model)
    if param_kind == "full":
        param = Parameterization.full(space)
    elif param_kind == "lumped":  # a general (non-selection) basis
        names = space.names
        param = Parameterization.lumped(
            space,
            {
                "m_sum": {names[0]: 1.0, names[10]: 1.0},
                "first": {names[1]: 1.0, names[11]: 2.0},
                "b0": {names[20]: 1.0},
            },
            theta,
        )
    else:
        raise ValueError(param_kind)
    gains = Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])
    gamma = 0.5 if gamma is None else gamma

    def make(jit):
        law = Gradient(gamma, param.size)
        ctrl = SlotineLi(robot.model, param, law, gains, param.from_full(theta) * 0.7)
        return Simulation(robot, ctrl, TWO_LINK_TRAJ, dt=1e-3, duration=1.5, engine=ENGINE[jit], **sim_kwargs)

    return make


@pytest.mark.parametrize(
    "name, plan",
    [
        ("panda_payload.yaml", "body"),
        ("ur5_payload.yaml", "body"),
        ("two_link.yaml", "columns"),
        ("panda_full.yaml", "columns"),
        ("xarm7_payload.yaml", "body"),
        ("panda_base_parameters.yaml", "columns"),
    ],
)
def test_bundled_scenarios_compiled_equals_reference(name, plan):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, ["compare=[]", "simulation.duration=1.0"]))
    sim = prep.simulations[0]
    sim.engine = "native"
    assert sim.plan.name == plan
    compiled = sim.run()
    sim.engine = "reference"  # the same controller object, on the reference engine
    reference = sim.run()
    for field in ("q", "dq", "theta_hat", "tau", "V"):
        assert _close(getattr(compiled, field), getattr(reference, field)), (name, field)


def test_general_basis_full_gamma_and_joint_columns():
    # A lumped (dense basis) parameterization, a full SPD Gamma, Coulomb + armature columns.
    assert _two_link("lumped")(True).plan.name == "basis"
    _compare_runs(_two_link("lumped"))
    rng = np.random.default_rng(4)
    a = rng.normal(size=(22, 22))
    gamma = 0.05 * (a @ a.T) / 22 + 0.1 * np.eye(22)
    _compare_runs(_two_link("full", gamma=gamma))
    _compare_runs(
        _two_link("full", space_kwargs={"coulomb": True, "armature": True}, coulomb=[0.3, 0.2], armature=[0.01, 0.02]),
        fields=("q", "dq", "theta_hat", "tau"),
    )


def test_plant_coulomb_friction_and_payload_schedule():
    payload = Payload.box("forearm", mass=0.8, size=(0.1, 0.1, 0.1), com=(0.2, 0.0, 0.0), name="box")
    schedule = [ScheduledPayload(payload, t_on=0.4, t_off=1.1)]
    a, _ = _compare_runs(
        _two_link("full", coulomb=[0.4, 0.1], payloads=schedule), fields=("q", "dq", "theta_hat", "tau")
    )
    assert list(np.unique(a.phase)) == [0, 1, 2]


def test_one_dof_compiled_path_full_gamma(get_robot):
    # A full (non-diagonal) Gamma keeps the 1-DOF arm off the scalar closed form: the n-DOF
    # compiled path runs on a 1 x k regressor (the binding returns those as 1-D arrays).
    robot = get_robot("lesson_link")
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    theta = space.theta_of(robot.model)
    gamma = np.eye(param.size) * 0.5 + 0.01
    traj = sines([0.0], [[(1.0, 1.0, 0.0)]])

    def make(jit):
        ctrl = SlotineLi(
            robot.model,
            param,
            Gradient(gamma, param.size),
            Gains.from_values(1, [5.0], [10.0]),
            param.from_full(theta) * 0.5,
        )
        return Simulation(robot, ctrl, traj, dt=1e-3, duration=1.0, engine=ENGINE[jit])

    sim = make(True)
    sim.run()
    assert sim.last_plan.name == "columns"  # not the scalar closed form
    _compare_runs(make)


def test_divergence_on_the_compiled_path_is_reported_like_the_reference():
    def make(jit):
        return _two_link("full", gamma=1e9)(jit)

    reports = []
    for jit in (True, False):
        with pytest.raises(SimulationDiverged) as info:
            make(jit).run()
        reports.append(info.value)
    a, b = reports
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    assert not a.result.completed and len(a.result.time) == len(b.result.time)
    assert np.all(np.isfinite(a.result.q)) and np.all(np.isfinite(a.result.tau))


def test_other_laws_stay_off_the_plain_loops():
    from adaptrack.control.laws import Composite
    from adaptrack.engines.compiled import refusal
    from adaptrack.errors import InvalidParameter
    from adaptrack.model.robots import load_robot

    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    gains = Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])
    phi0 = param.from_full(space.theta_of(robot.model))
    composite = SlotineLi(robot.model, param, Composite(robot.model, param, 0.5, filter_bandwidth=10.0), gains, phi0)
    # Not the plain loops' (refusal); the general loop holds it
    # (tests/engines/test_compiled_laws.py, test_native_laws.py).
    assert composite.declaration.law.form == "composite" and refusal(composite) is not None
    sim = Simulation(robot, composite, TWO_LINK_TRAJ, dt=1e-3, duration=0.01)
    assert sim.plan.engine == "native"
    assert "general loop" in sim.plan.note

    class Custom(SlotineLi):  # a subclass redefining the update must not be bypassed
        def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
            return super().evaluate(q, dq, q_d, dq_d, ddq_d, state)

    custom = Custom(robot.model, param, Gradient(0.5, param.size), gains, phi0)
    assert custom.declaration.form == "custom" and refusal(custom) is not None

    class TeachingGradient(Gradient):  # a law redefining its rate is not the gradient law any more
        def rate(self, regressor, s, phi_hat):
            return super().rate(regressor, s, phi_hat)

    teaching = SlotineLi(robot.model, param, TeachingGradient(0.5, param.size), gains, phi0)
    assert teaching.declaration.law.form == "custom" and refusal(teaching) is not None
    assert Simulation(robot, teaching, TWO_LINK_TRAJ, dt=1e-3, duration=0.01).plan.engine == "reference"
    with pytest.raises(InvalidParameter, match="engine .native. cannot run this simulation: law 'gradient' .custom."):
        Simulation(robot, teaching, TWO_LINK_TRAJ, dt=1e-3, duration=0.01, engine="native").run()


def _sampled(*overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / "two_link_sampled.yaml", ["compare=[]", *overrides]))
    return prep.simulations[0]


@pytest.mark.parametrize(
    "overrides",
    [
        ["simulation.duration=1.0"],
        ["simulation.duration=1.003", "simulation.control_rate=250"],  # ends between two samples
        [
            "simulation.duration=1.0",
            "plant.sensor_noise.q=1e-4",
            "plant.sensor_noise.dq=1e-3",
            "plant.torque_noise=0.05",
        ],
    ],
)
def test_sampled_loop_compiled_equals_reference(overrides):
    sim = _sampled(*overrides)
    sim.engine = "native"
    compiled = sim.run()
    assert sim.last_plan.engine == "native"
    sim.engine = "reference"
    reference = sim.run()
    for field in ("q", "dq", "theta_hat", "tau", "tau_command"):
        assert _close(getattr(compiled, field), getattr(reference, field)), field


def test_sampled_saturated_noisy_plant_compiled_equals_reference():
    # Started 1.2 rad off the desired shoulder position: the first 0.2 s saturate (limits 60, 25 N m).
    make = _two_link(
        "full",
        mode="sampled",
        control_rate=500.0,
        saturation=True,
        torque_noise=0.03,
        sensor_noise=(1e-4, 1e-3),
        seed=7,
        q0=np.array([0.6, 0.8]),
        coulomb=[0.3, 0.1],
    )
    compiled, reference = _compare_runs(make, fields=("q", "dq", "theta_hat", "tau", "tau_command"))
    limits = np.array([60.0, 25.0])
    clipped = np.abs(compiled.tau_command) > limits
    assert clipped.any() and np.allclose(np.abs(compiled.tau[clipped]), np.broadcast_to(limits, clipped.shape)[clipped])


def test_sampled_divergence_compiled_equals_reference():
    reports = []
    for jit in (True, False):
        sim = _sampled("simulation.control_rate=50", "simulation.duration=10.0")
        sim.engine = ENGINE[jit]
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    a, b = reports
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    assert len(a.result.time) == len(b.result.time)
    # An unstable loop amplifies rounding differences geometrically: compare its first second.
    assert _close(a.result.q[:1000], b.result.q[:1000], rel=1e-9)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("panda_payload.yaml", ["simulation.duration=2.0"]),
        ("two_link.yaml", ["simulation.duration=2.0", "compare=[fixed_model]"]),
        (
            "panda_payload_swap.yaml",
            ["simulation.duration=3.0", "payloads.0.attach=1.0", "payloads.0.detach=2.0", "payloads.1.attach=2.0"],
        ),
    ],
)
def test_fixed_model_compiled_equals_reference(name, overrides):
    # The baseline on the compiled path (plan "known": two polarized RNEAs of the fixed model).
    from adaptrack.control import FixedModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, overrides))
    sim = next(s for s in prep.simulations if isinstance(s.controller, FixedModel))
    sim.engine = "native"
    assert sim.plan.name == "known"
    compiled = sim.run()
    sim.engine = "reference"
    reference = sim.run()
    for field in ("q", "dq", "tau"):
        assert _close(getattr(compiled, field), getattr(reference, field)), (name, field)
    assert compiled.theta_hat is None or compiled.theta_hat.size == 0


def test_fixed_model_sampled_stays_on_the_reference_loop():
    from adaptrack.control import FixedModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(SCENARIOS / "two_link_sampled.yaml", ["simulation.duration=0.5", "compare=[fixed_model]"])
        )
    sim = next(s for s in prep.simulations if isinstance(s.controller, FixedModel))
    assert sim.plan.engine == "reference"  # auto: no compiled plan for a sampled baseline
    a = sim.run()
    sim.engine = "reference"
    b = sim.run()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
