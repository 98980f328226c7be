"""The native engine's general loop (adaptrack.engines.compiled_laws and its C++ loop) against the reference engine.

The modified laws (physically consistent, dead-zone, σ-modification, parameter bounds,
saturation awareness) and the continuous realistic plant (sensor and torque noise,
saturation) coded twice: the controller's NumPy equations on the reference loop, and plain
loops in C++ around Pinocchio's calls. Agreement over a few hundred steps to 1e-10
relative is a comparison between the two codings, not of one with itself.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack.control import SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient, PhysicallyConsistent, Robust
from adaptrack.control.trajectories import sines
from adaptrack.engines.registry import engine
from adaptrack.errors import InvalidParameter, SimulationDiverged
from adaptrack.model import physical
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.robots import load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.simulation import Simulation

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TRAJ = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0), (0.3, 2.3, 0.4)], [(0.8, 1.7, 1.0), (0.3, 0.6, 0.0)]])
FIELDS = ("q", "dq", "theta_hat", "tau", "tau_command", "V")


def _close(a, b, rel=1e-10):
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    scale = max(1.0, float(np.max(np.abs(b))))
    return float(np.max(np.abs(a - b))) <= rel * scale


def _both(sim, fields=FIELDS):
    """The same simulation on the native engine (its general loop) and on the reference engine."""
    sim.engine = "native"
    assert "general loop" in sim.plan.note, sim.plan
    compiled = sim.run()
    sim.engine = "reference"
    reference = sim.run()
    for field in fields:
        b = getattr(reference, field)
        if b is None:
            assert getattr(compiled, field) is None, field
            continue
        assert _close(getattr(compiled, field), b), field
    return compiled, reference


@pytest.mark.parametrize(
    "name, duration, plan",
    [("two_link_robust.yaml", 1.0, "columns"), ("panda_physically_consistent.yaml", 0.4, "body")],
)
def test_bundled_law_scenarios_compiled_equal_reference(name, duration, plan):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, ["compare=[]", f"simulation.duration={duration}"]))
    sim = prep.simulations[0]
    sim.engine = "native"
    assert sim.plan.name == plan
    compiled, _ = _both(sim)
    if name.startswith("panda"):  # the options are exercised: saturation reached, noise on the torque
        limits = prep.robot.model.effortLimit
        assert np.any(np.isclose(np.abs(compiled.tau), limits).any(axis=1))
        assert not np.allclose(compiled.tau, compiled.tau_command)


def _setup(kind="full", space_kwargs=None):
    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot, **(space_kwargs or {}))
    theta = space.theta_of(robot.model)
    if kind == "full":
        param = Parameterization.full(space)
    else:  # a general basis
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
    return robot, param, theta, Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])


def _sim(law_of, robust=None, saturation_aware=False, kind="full", scale=0.7, space_kwargs=None, **kwargs):
    robot, param, theta, gains = _setup(kind, space_kwargs)
    limits = np.array([60.0, 25.0])
    ctrl = SlotineLi(
        robot.model,
        param,
        law_of(param),
        gains,
        param.from_full(theta) * scale,
        robust=robust,
        torque_limits=limits if saturation_aware else None,
        saturation_aware=saturation_aware,
    )
    kwargs.setdefault("duration", 0.5)
    return Simulation(robot, ctrl, TRAJ, dt=1e-3, **kwargs)


def _gradient(gamma=0.5):
    return lambda param: Gradient(gamma, param.size)


@pytest.mark.parametrize(
    "case",
    [
        "sensor_noise",
        "torque_noise_saturation",
        "deadzone",
        "sigma_full_gamma",
        "bounds",
        "saturation_aware",
        "basis_noise",
        "coulomb_armature_noise",
    ],
)
def test_each_option_compiled_equals_reference(case):
    robot, param, theta, _ = _setup()
    phi0 = param.from_full(theta) * 0.7
    noisy = {"sensor_noise": (2e-3, 0.1), "seed": 3}
    if case == "sensor_noise":
        sim = _sim(_gradient(), **noisy)
    elif case == "torque_noise_saturation":  # 1.2 rad off: the shoulder saturates in the first instants
        sim = _sim(_gradient(), saturation=True, torque_noise=0.05, seed=5, q0=np.array([0.6, 0.8]))
    elif case == "deadzone":
        sim = _sim(_gradient(), robust=Robust(deadzone=0.05), **noisy)
    elif case == "sigma_full_gamma":
        rng = np.random.default_rng(4)
        a = rng.normal(size=(param.size, param.size))
        gamma = 0.05 * (a @ a.T) / param.size + 0.1 * np.eye(param.size)
        sim = _sim(_gradient(gamma), robust=Robust(sigma=0.5), **noisy)
    elif case == "bounds":  # tight bounds around the start: the projection is active
        lower, upper = phi0 - 0.02 * np.abs(phi0) - 1e-3, phi0 + 0.02 * np.abs(phi0) + 1e-3
        sim = _sim(_gradient(2.0), robust=Robust(lower=lower, upper=upper))
    elif case == "saturation_aware":
        sim = _sim(_gradient(), saturation_aware=True, saturation=True, q0=np.array([0.6, 0.8]))
    elif case == "basis_noise":
        sim = _sim(_gradient(), kind="lumped", robust=Robust(sigma=0.2), **noisy)
        sim.engine = "native"
        assert sim.plan.name == "basis"
    else:
        sim = _sim(
            _gradient(),
            space_kwargs={"coulomb": True, "armature": True},
            coulomb=[0.3, 0.2],
            armature=[0.01, 0.02],
            **noisy,
        )
    compiled, _ = _both(sim, fields=("q", "dq", "theta_hat", "tau", "tau_command"))
    if case in ("torque_noise_saturation", "saturation_aware"):
        assert np.any(np.abs(compiled.tau_command[:, 0]) > 60.0)


def test_bounds_projection_holds_the_estimates():
    # The projection zeroes outward rates at the bound: RK4 overshoots by little, the free law by a lot.
    robot, param, theta, _ = _setup()
    phi0 = param.from_full(theta) * 0.7
    lower, upper = phi0 - 0.02 * np.abs(phi0) - 1e-3, phi0 + 0.02 * np.abs(phi0) + 1e-3
    compiled, _ = _both(_sim(_gradient(2.0), robust=Robust(lower=lower, upper=upper)))
    free = _sim(_gradient(2.0), engine="native").run()

    def excursion(phi):
        return float(np.max(np.maximum(phi - upper, lower - phi)))

    assert excursion(compiled.theta_hat) < 0.1 * excursion(free.theta_hat)


@pytest.mark.parametrize("rule", ["log", "gradient"])
def test_physically_consistent_law_compiled_equals_reference(rule):
    def law(param):
        return PhysicallyConsistent(param, {"upper_arm": 0.5, "default": 1.5}, viscous_gamma=0.2, viscous_rule=rule)

    sim = _sim(law, duration=0.6)
    sim.engine = "native"
    assert sim.plan.name == "columns"
    _both(sim)
    _both(
        _sim(
            law,
            robust=Robust(sigma=0.3),
            saturation_aware=True,
            saturation=True,
            torque_noise=0.03,
            seed=2,
            sensor_noise=(1e-4, 1e-3),
            q0=np.array([0.6, 0.8]),
            duration=0.4,
        )
    )


def test_divergence_with_noise_is_reported_like_the_reference():
    reports = []
    for name in ("native", "reference"):
        sim = _sim(_gradient(1e9), sensor_noise=(1e-4, 1e-3), seed=1, duration=1.0)
        sim.engine = name
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    a, b = reports
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    assert len(a.result.time) == len(b.result.time)


def test_what_stays_refused_says_why_and_auto_falls_back():
    from adaptrack.control.laws import Composite

    robot, param, theta, gains = _setup()
    phi0 = param.from_full(theta)

    class TeachingGradient(Gradient):  # a law redefining its rate is not the gradient law any more
        def rate(self, regressor, s, phi_hat):
            return super().rate(regressor, s, phi_hat)

    teaching = SlotineLi(robot.model, param, TeachingGradient(0.5, param.size), gains, phi0, robust=Robust(sigma=0.3))
    sim = Simulation(robot, teaching, TRAJ, dt=1e-3, duration=0.01)
    assert sim.plan.engine == "reference"
    with pytest.raises(InvalidParameter, match="engine .native. cannot run this simulation: law 'gradient' .custom."):
        Simulation(robot, teaching, TRAJ, dt=1e-3, duration=0.01, engine="native").run()
    body_index = PhysicallyConsistent(param).body_index
    floor = _sim(_gradient(), robust=Robust(physical_floor=1e-6, body_index=body_index), scale=1.0)
    assert floor.plan.engine == "reference"
    assert "physical-floor projection" in engine("native").plan(floor.problem())
    sampled = _sim(
        _gradient(), robust=Robust(sigma=0.3), mode="sampled", control_rate=1000.0, adaptation_integrator="rk4"
    )
    assert sampled.plan.engine == "reference"
    assert "with Euler only" in engine("native").plan(sampled.problem())
    # The native engine holds the general loop too (adaptrack/general_loop.hpp): auto takes it once built.

    composite = SlotineLi(robot.model, param, Composite(robot.model, param, 0.5, filter_bandwidth=10.0), gains, phi0)
    for sim in (
        _sim(_gradient(), robust=Robust(sigma=0.3)),
        _sim(_gradient(), sensor_noise=(1e-4, 1e-3)),
        _sim(lambda param: PhysicallyConsistent(param)),
        Simulation(robot, composite, TRAJ, dt=1e-3, duration=0.01),
    ):
        assert "general loop" in engine("native").plan(sim.problem()).note
        assert sim.plan.engine == "native"


def test_logdet_hessian_solve_is_the_inverse_metric():
    rng = np.random.default_rng(11)
    for _ in range(20):
        a = rng.normal(size=(4, 4))
        theta = physical.from_pseudo_inertia(a @ a.T + 0.05 * np.eye(4))
        v = rng.normal(size=10)
        x = physical.logdet_hessian_solve(theta, v)
        hessian = physical.logdet_hessian(theta)
        assert np.allclose(hessian @ x, v, rtol=0, atol=1e-9 * np.abs(v).max() * np.linalg.cond(hessian))
        assert np.allclose(x, np.linalg.solve(hessian, v), rtol=1e-8, atol=1e-12)
    stack = np.stack([theta, 2.0 * theta])  # stacks of bodies, as the law passes them
    assert np.allclose(physical.logdet_hessian_solve(stack, np.stack([v, v]))[1], 4.0 * x)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("two_link_robust.yaml", ["simulation.duration=0.1"]),
        ("panda_physically_consistent.yaml", ["simulation.duration=0.05"]),
        (
            "two_link_robust.yaml",
            [
                "simulation.mode=sampled",
                "simulation.control_rate=250",
                "simulation.duration=0.1",
                "plant.torque_noise=0.05",
            ],
        ),  # the sampled general loop
    ],
)
def test_the_general_loop_in_tiny_chunks_equals_one_chunk_bit_for_bit(name, overrides, monkeypatch):
    import adaptrack.engines.base as base
    import adaptrack.engines.compiled_runs as compiled_runs
    from adaptrack.engines import choose

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides])).simulations[0]

    def outcome(chunk):
        for module in (base, compiled_runs):
            monkeypatch.setattr(module, "CHUNK_STEPS", chunk)
        problem = sim.problem()
        chosen, plan = choose(problem, "native")
        return chosen.run(problem, plan)

    whole = outcome(10**9)
    for chunk in (7, 1):
        parts = outcome(chunk)
        assert whole.divergence is None and parts.divergence is None
        for field in ("states", "torques", "commands"):
            assert np.array_equal(getattr(whole, field), getattr(parts, field)), (chunk, field)


# -- the composite law (momentum regressors, filters, P(t) Riccati equation) ---------------------


def _composite(weight=(80.0, 120.0), **options):
    from adaptrack.control.laws import Composite

    robot = load_robot("two_link_planar")
    return lambda param: Composite(robot.model, param, 0.5, filter_bandwidth=10.0, weight=list(weight), **options)


@pytest.mark.parametrize(
    "name, overrides, plan",
    [
        ("two_link_composite.yaml", ["simulation.duration=0.5"], "columns"),
        # payload-only on Panda: the body plan, a selection with a known part, seven bodies' momentum columns
        (
            "panda_payload.yaml",
            [
                "simulation.duration=0.15",
                "controller.adaptation.law=composite",
                "controller.adaptation.composite.filter_bandwidth=20.0",
                "controller.adaptation.composite.weight=10.0",
            ],
            "body",
        ),
        # the lesson's link: one joint (1-D bindings), and not the scalar closed form (that is the gradient law's)
        (
            "lesson.yaml",
            [
                "simulation.duration=0.5",
                "controller.adaptation.law=composite",
                "controller.adaptation.composite.filter_bandwidth=5.0",
            ],
            "basis",
        ),
    ],
)
def test_composite_law_compiled_equals_reference(name, overrides, plan):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides])).simulations[0]
    assert sim.controller.declaration.law.form == "composite"
    sim.engine = "native"
    assert sim.plan.name == plan
    compiled, reference = _both(sim)
    assert compiled.V is not None and np.all(np.diff(reference.V) <= 1e-9 * reference.V[0])


def test_composite_law_with_every_option_compiled_equals_reference():
    # forgetting with its gain bound, a general basis, sensor noise, saturation awareness, σ-modification
    # (started 1.2 rad off so that the shoulder saturates: a lighter prediction weight keeps it stable)
    law = _composite(weight=(10.0, 10.0), forgetting=0.5, gain_bound=40.0)
    sim = _sim(
        law,
        robust=Robust(sigma=0.2, deadzone=0.01),
        saturation_aware=True,
        saturation=True,
        sensor_noise=(1e-4, 1e-3),
        torque_noise=0.02,
        seed=9,
        q0=np.array([0.6, 0.8]),
        duration=0.4,
    )
    compiled, _ = _both(sim)
    assert np.any(np.abs(compiled.tau_command[:, 0]) > 60.0)  # saturated: the filter is fed the clipped torque
    basis = _sim(_composite(forgetting=0.5, gain_bound=40.0), kind="lumped", duration=0.4)
    basis.engine = "native"
    assert basis.plan.name == "basis"
    _both(basis)


# -- the sampled mode (the law at the samples, Euler over the period, zero-order hold) ------------


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("two_link_robust.yaml", ["simulation.duration=1.003", "simulation.control_rate=250"]),  # ends between samples
        ("panda_physically_consistent.yaml", ["simulation.duration=0.3", "simulation.control_rate=500"]),
        ("two_link_composite.yaml", ["simulation.duration=0.5", "simulation.control_rate=1000"]),
    ],
)
def test_sampled_general_loop_compiled_equals_reference(name, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = prepare(
            load_scenario(SCENARIOS / name, ["compare=[]", "simulation.mode=sampled", *overrides])
        ).simulations[0]
    assert sim.mode == "sampled"
    _both(sim)


def test_sampled_divergence_on_the_general_loop_is_reported_like_the_reference():
    reports = []
    for name in ("native", "reference"):
        sim = _sim(
            _gradient(),
            robust=Robust(sigma=0.3),
            mode="sampled",
            control_rate=50.0,
            duration=10.0,
            sensor_noise=(1e-4, 1e-3),
            seed=1,
        )
        sim.engine = name
        with pytest.raises(SimulationDiverged) as info:
            sim.run()
        reports.append(info.value)
    a, b = reports
    assert (a.time, a.quantity, a.index_name) == (b.time, b.quantity, b.index_name)
    assert len(a.result.time) == len(b.result.time)
