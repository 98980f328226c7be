"""Closed-loop simulation: RK4 order, Lyapunov function, Panda payload, divergence, schedules."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from adaptrack.control import Controller, FixedModel, PDGravity, SlotineLi
from adaptrack.control.gains import Gains, StiffnessWarning, check_step
from adaptrack.control.laws import Gradient
from adaptrack.control.trajectories import Setpoint, sines
from adaptrack.errors import SimulationDiverged, StiffnessError
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Payload
from adaptrack.sim.simulation import ScheduledPayload, Simulation


class ZeroTorque(Controller):
    """Outputs no torque at all: the plant swings freely."""

    name = "zero"

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        return np.zeros_like(q), np.zeros(0)


# -- RK4 ----------------------------------------------------------------------------------------


def test_rk4_fourth_order_on_free_swinging_two_link(get_robot):
    robot = get_robot("two_link_planar")
    ctrl = ZeroTorque(Gains.from_values(2, 1.0, 1.0))
    traj = Setpoint((0.0, 0.0))
    q0, dq0 = np.array([0.4, -0.7]), np.array([1.0, -0.5])

    def state_at_one_second(dt):
        sim = Simulation(robot, ctrl, traj, dt=dt, duration=1.0, q0=q0, dq0=dq0)
        result = sim.run()
        assert result.completed and abs(result.time[-1] - 1.0) < 1e-12
        assert not np.any(result.tau)
        return np.concatenate([result.q[-1], result.dq[-1]])

    reference = state_at_one_second(1.25e-4)
    steps = [4e-3, 2e-3, 1e-3]
    errors = np.array([np.max(np.abs(state_at_one_second(dt) - reference)) for dt in steps])
    assert np.isfinite(errors).all()
    ratios = errors[:-1] / errors[1:]
    print(f"\nRK4 errors at t = 1 s for dt = {steps}: {errors}, ratios {ratios}")
    # The motion is not trivial: gravity and the Coriolis coupling moved the arm a lot.
    assert np.max(np.abs(reference[:2] - q0)) > 0.3
    assert np.all(np.abs(ratios - 16.0) <= 3.0), ratios
    assert errors[-1] < 1e-8


# -- Lyapunov function in the ideal case --------------------------------------------------------


@pytest.fixture(scope="module")
def two_link_ideal():
    from adaptrack.model.robots import load_robot

    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    param = Parameterization.full(space)  # inertial + viscous: the truth is representable
    rng = np.random.default_rng(7)
    phi0 = theta * rng.uniform(0.4, 1.6, theta.size) + rng.normal(scale=0.02, size=theta.size)
    gains = Gains.from_values(2, 4.0, [6.0, 2.0])
    ctrl = SlotineLi(robot.model, param, Gradient(0.5, param.size), gains, phi0)
    traj = sines([0.3, -0.6], [[(0.8, 1.1, 0.0), (0.3, 2.3, 0.5)], [(0.9, 1.7, 1.0), (0.4, 0.7, 0.2)]])
    result = Simulation(robot, ctrl, traj, dt=1e-3, duration=6.0).run()
    return robot, gains, result


def test_lyapunov_non_increasing_two_link(two_link_ideal):
    robot, gains, result = two_link_ideal
    assert result.completed and result.V is not None
    assert np.isfinite(result.V).all()
    V = result.V
    assert V[0] > 0.1  # wrong initial estimates: a real parameter error to burn down
    assert np.max(np.diff(V)) <= 1e-8 * V[0], np.max(np.diff(V)) / V[0]
    assert V[-1] < 0.9 * V[0]  # and it does decrease


def test_lyapunov_derivative_is_minus_s_kd_s(two_link_ideal):
    robot, gains, result = two_link_ideal
    V, s, dt = result.V, result.s, result.time[1] - result.time[0]
    # V itself is ½ sᵀM(q)s + ½ φ̃ᵀΓ⁻¹φ̃, recomputed here.
    dyn = Dynamics(robot.model)
    k = len(V) // 2
    err = result.theta_hat[k] - result.theta_true[k]
    expected_v = 0.5 * s[k] @ dyn.mass_matrix(result.q[k]) @ s[k] + 0.5 * err @ err / 0.5
    assert V[k] == pytest.approx(expected_v, rel=1e-12)
    dv_numeric = (V[2:] - V[:-2]) / (2 * dt)
    dv_formula = -np.einsum("ni,ij,nj->n", s[1:-1], gains.K_D, s[1:-1])
    assert np.isfinite(dv_numeric).all() and np.isfinite(dv_formula).all()
    scale = np.max(np.abs(dv_formula))
    assert scale > 1e-3
    assert np.max(np.abs(dv_numeric - dv_formula)) <= 1e-3 * scale
    # Integrated: V(T) − V(0) = −∫ sᵀK_D s dt, by Simpson's rule (O(dt⁴); 6001 samples).
    rate = -np.einsum("ni,ij,nj->n", s, gains.K_D, s)
    assert len(rate) % 2 == 1
    integral = dt / 3 * (rate[0] + rate[-1] + 4 * rate[1:-1:2].sum() + 2 * rate[2:-1:2].sum())
    assert V[-1] - V[0] == pytest.approx(integral, rel=1e-7)


# -- Panda with a payload: adaptive vs computed torque -----------------------------------------

PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


@pytest.fixture(scope="module")
def panda_runs():
    from adaptrack.model.robots import load_robot

    robot = load_robot("panda")
    amplitudes = [0.4, 0.35, 0.4, 0.35, 0.45, 0.4, 0.5]
    omegas = [0.6, 0.8, 1.0, 0.7, 1.3, 1.1, 1.5]
    traj = sines(
        PANDA_Q0,
        [[(a, w, 0.3 * j), (0.5 * a, 1.9 * w, 1.0 + j)] for j, (a, w) in enumerate(zip(amplitudes, omegas))],
    )
    payload = Payload.box("panda_hand_tcp", 2.0, (0.08, 0.08, 0.08), com=(0.0, 0.0, 0.04), name="box")
    schedule = [ScheduledPayload(payload, 0.0)]
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    body = robot.body_names[robot.payload_joint(payload) - 1]
    param = Parameterization.payload_only(space, body, theta)
    # Γ per parameter: mass [kg], first moments [kg m], inertias [kg m^2] differ by orders.
    gamma = np.array([20.0, 2.0, 2.0, 2.0, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2])
    gains = Gains.from_bandwidth(Dynamics(robot.model).mass_matrix(PANDA_Q0), 8.0, 10.0)
    adaptive = SlotineLi(robot.model, param, Gradient(gamma, param.size), gains, param.from_full(theta))
    baseline = FixedModel(robot.model, gains)  # the nominal, payload-free model
    runs = {
        ctrl.name: Simulation(robot, ctrl, traj, dt=1e-3, duration=15.0, payloads=schedule).run()
        for ctrl in (adaptive, baseline)
    }
    return body, runs


def test_panda_payload_lyapunov_non_increasing(panda_runs):
    body, runs = panda_runs
    assert body == "panda_link7"
    result = runs["slotine_li"]
    assert result.completed and result.V is not None and np.isfinite(result.V).all()
    # The truth (link 7 + 2 kg box) is not the initial estimate: the mass is off by 2 kg.
    assert result.theta_true[0, 0] - result.theta_hat[0, 0] == pytest.approx(2.0, abs=1e-12)
    assert np.max(np.diff(result.V)) <= 1e-8 * result.V[0]
    assert result.V[-1] < 0.5 * result.V[0]


def test_panda_adaptive_beats_the_nominal_fixed_model(panda_runs):
    _, runs = panda_runs
    for result in runs.values():
        assert result.completed and np.isfinite(result.e).all()
    adaptive = runs["slotine_li"].metrics().rmse_last
    nominal = runs["fixed_model"].metrics().rmse_last
    print(
        f"\npanda + 2 kg: last-5-s RMSE adaptive {adaptive:.6g} rad, nominal fixed model {nominal:.6g} rad, "
        f"ratio {nominal / adaptive:.3g}"
    )
    assert adaptive * 5.0 <= nominal
    # The adapted mass moved towards the truth.
    result = runs["slotine_li"]
    assert abs(result.theta_hat[-1, 0] - result.theta_true[-1, 0]) < 0.5 * abs(
        result.theta_hat[0, 0] - result.theta_true[0, 0]
    )


# -- divergence -----------------------------------------------------------------------------------


def test_nan_raises_simulation_diverged_with_partial_result(get_robot):
    robot = get_robot("lesson_link")
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    lumped = {"J": {"link.I_yy": 1}, "b": {"joint.viscous": 1}, "h": {"link.mc_z": -9.81}}
    param = Parameterization.lumped(space, lumped, theta)
    ctrl = SlotineLi(robot.model, param, Gradient(1e12, 3), Gains.from_values(1, 3.0, 8.0), [1.2, 0.2, 2.0])
    traj = sines([0.0], [[(0.6, 0.5, 0.0), (0.2, 1.2, 0.0)]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow on the way to inf/NaN
        with pytest.raises(SimulationDiverged) as info:
            Simulation(robot, ctrl, traj, dt=1e-3, duration=20.0).run()
    err = info.value
    assert err.quantity in {"q", "dq", "theta_hat", "tau"}
    label = "joint" if err.quantity in {"q", "dq", "tau"} else err.index_name
    assert err.index_name in {"joint", "J", "b", "h"} and label == err.index_name
    assert 0.0 < err.time < 20.0
    assert f"simulation diverged at t = {err.time:.6g} s: {err.quantity} of '{err.index_name}' is not finite" == str(
        err
    )
    partial = err.result
    assert partial is not None and partial.completed is False
    n = len(partial.time)
    assert 0 < n < 20001
    assert partial.time[-1] <= err.time + 1e-12
    for values in (partial.q, partial.dq, partial.s, partial.theta_hat):
        assert np.isfinite(values).all()
    assert partial.q.shape == (n, 1) and partial.theta_hat.shape == (n, 3)


# -- payload schedule ----------------------------------------------------------------------------


def test_payload_schedule_changes_plant_at_the_right_step(get_robot):
    robot = get_robot("two_link_planar")
    gains = Gains.from_values(2, 5.0, 5.0)
    traj = sines([0.2, -0.4], [[(0.3, 1.0, 0.0)], [(0.3, 1.3, 0.0)]])
    payload = Payload.sphere("tool", 1.5, 0.05, name="ball")
    dt = 1e-3
    # t_on = 0.3004 s snaps to step 301; t_off = 0.7 s is on the grid: step 700.
    schedule = [ScheduledPayload(payload, 0.3004, 0.7)]
    with_payload = Simulation(robot, PDGravity(robot.model, gains), traj, dt=dt, duration=1.0, payloads=schedule).run()
    without = Simulation(robot, PDGravity(robot.model, gains), traj, dt=dt, duration=1.0).run()

    assert with_payload.event_times == pytest.approx((0.301, 0.7), abs=1e-12)
    phase = with_payload.phase
    assert np.all(phase[:301] == 0) and np.all(phase[301:700] == 1) and np.all(phase[700:] == 2)
    assert without.event_times == () and not np.any(without.phase)

    # Identical up to the event; the step from sample 301 to 302 is the first with the payload.
    assert np.array_equal(with_payload.q[:302], without.q[:302])
    assert np.array_equal(with_payload.dq[:302], without.dq[:302])
    assert np.max(np.abs(with_payload.dq[302] - without.dq[302])) > 1e-6
    # The extra 1.5 kg sags the arm (PD + nominal gravity cannot compensate it).
    assert np.max(np.abs(with_payload.e[650] - without.e[650])) > 1e-3

    # Detached again at step 700: the plant's accelerations are those of the nominal model.
    k = 750
    dyn = Dynamics(robot.model)
    ddq_fd = (with_payload.dq[k + 1] - with_payload.dq[k - 1]) / (2 * dt)
    ddq_model = dyn.forward_dynamics(with_payload.q[k], with_payload.dq[k], with_payload.tau[k])
    ddq_loaded = Dynamics(robot.with_payloads([payload])).forward_dynamics(
        with_payload.q[k], with_payload.dq[k], with_payload.tau[k]
    )
    assert np.max(np.abs(ddq_fd - ddq_model)) < 1e-2 * np.max(np.abs(ddq_model - ddq_loaded))


def test_scheduled_payload_validation():
    payload = Payload.sphere("tool", 1.0, 0.05)
    from adaptrack.errors import InvalidParameter

    with pytest.raises(InvalidParameter, match="t_on must be >= 0"):
        ScheduledPayload(payload, -1.0)
    with pytest.raises(InvalidParameter, match=r"t_off \(1.0\) must be after t_on \(2.0\)"):
        ScheduledPayload(payload, 2.0, 1.0)


# -- integrator step check -------------------------------------------------------------------


def test_check_step_thresholds():
    mass = np.diag([2.0, 0.5])
    lam = 1.0
    # λ_max(M⁻¹K_D) = max(100/2, 100/0.5) = 200 1/s.
    gains = Gains.from_values(2, lam, 100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_step(2.4e-3, mass, gains) == pytest.approx(0.48)  # below 0.5: silent
    with pytest.warns(StiffnessWarning, match=r"= 0.52 > 0.5"):
        assert check_step(2.6e-3, mass, gains) == pytest.approx(0.52)
    with pytest.warns(StiffnessWarning):
        check_step(1.39e-2, mass, gains)  # 2.78: stable but inaccurate
    with pytest.raises(StiffnessError, match=r"= 2.8 exceeds RK4's stability limit 2.785; use dt <= 0.0025 s"):
        check_step(1.4e-2, mass, gains)
    # Λ counts too.
    with pytest.raises(StiffnessError):
        check_step(1e-3, np.eye(2), Gains.from_values(2, 3000.0, 1.0))


def test_simulation_refuses_stiff_gains(get_robot):
    robot = get_robot("two_link_planar")
    ctrl = PDGravity(robot.model, Gains.from_values(2, 5.0, 1e5))
    with pytest.raises(StiffnessError, match="pd_gravity: fastest closed-loop mode .* RK4 is unstable at dt = 0.001 s"):
        Simulation(robot, ctrl, Setpoint((0.0, 0.0)), dt=1e-3, duration=1.0)
    # Opting out is possible.
    Simulation(robot, ctrl, Setpoint((0.0, 0.0)), dt=1e-3, duration=1.0, check_stiffness=False)
