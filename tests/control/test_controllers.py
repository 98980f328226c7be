"""Controllers and the gradient law, each against its equation written out with Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.control import PD, ComputedTorque, FixedModel, PDGains, PDGravity, SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient
from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import Parameterization, ParameterSpace


def _terms(model, q, dq, dq_r, ddq_r):
    data = model.createData()
    pin.crba(model, data, q)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    coriolis = pin.computeCoriolisMatrix(model, data, q, dq)
    gravity = pin.computeGeneralizedGravity(model, data, q)
    return mass @ ddq_r + coriolis @ dq_r + gravity + model.damping * dq


@pytest.fixture
def setup(get_robot, rng):
    robot = get_robot("two_link_planar")
    gains = Gains.from_values(2, [4.0, 6.0], [[3.0, 0.5], [0.5, 2.0]])
    q, dq, q_d, dq_d, ddq_d = rng.normal(size=(5, 2))
    return robot, gains, (q, dq, q_d, dq_d, ddq_d)


def _reference(gains, q, dq, q_d, dq_d, ddq_d):
    lam = gains.Lambda
    e, de = q - q_d, dq - dq_d
    return e, de + lam @ e, dq_d - lam @ e, ddq_d - lam @ de


def test_tracking_errors(setup):
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    ctrl = FixedModel(robot.model, gains)
    err = ctrl.errors(q, dq, q_d, dq_d, ddq_d)
    e, s, dq_r, ddq_r = _reference(gains, q, dq, q_d, dq_d, ddq_d)
    assert np.allclose(err.e, e, atol=1e-15) and np.allclose(err.s, s, atol=1e-15)
    assert np.allclose(err.dq_r, dq_r, atol=1e-15) and np.allclose(err.ddq_r, ddq_r, atol=1e-15)
    assert np.allclose(err.s, dq - err.dq_r, atol=1e-14)  # s = q̇ − q̇_r
    # Non-diagonal Lambda goes through the matrix branch.
    full = Gains.from_values(2, [[4.0, 1.0], [1.0, 6.0]], 2.0)
    err2 = FixedModel(robot.model, full).errors(q, dq, q_d, dq_d, ddq_d)
    assert np.allclose(err2.s, (dq - dq_d) + full.Lambda @ (q - q_d), atol=1e-15)
    stacked = FixedModel(robot.model, full).filtered_error(np.array([q - q_d]), np.array([dq - dq_d]))
    assert np.allclose(stacked[0], err2.s, atol=1e-15)


def test_fixed_model(setup):
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    tau, rate = FixedModel(robot.model, gains).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    _, s, dq_r, ddq_r = _reference(gains, q, dq, q_d, dq_d, ddq_d)
    expected = _terms(robot.model, q, dq, dq_r, ddq_r) - gains.K_D @ s
    assert np.isfinite(tau).all() and rate.shape == (0,)
    assert np.allclose(tau, expected, rtol=0, atol=1e-10)


def test_computed_torque_is_inverse_dynamics(setup):
    # tau = M(q)(q''_d - K_v e' - K_p e) + C(q, q') q' + g(q) + B q', each term from its own Pinocchio call.
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    pd = PDGains([[30.0, 2.0], [2.0, 20.0]], [[9.0, 1.0], [1.0, 7.0]])
    tau, rate = ComputedTorque(robot.model, gains, pd).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    e, de = q - q_d, dq - dq_d
    acc = ddq_d - pd.K_v @ de - pd.K_p @ e
    data = robot.model.createData()
    pin.crba(robot.model, data, q)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    coriolis = pin.computeCoriolisMatrix(robot.model, data, q, dq)
    gravity = pin.computeGeneralizedGravity(robot.model, data, q)
    expected = mass @ acc + coriolis @ dq + gravity + robot.model.damping * dq
    assert np.isfinite(tau).all() and rate.shape == (0,)
    assert np.allclose(tau, expected, rtol=0, atol=1e-10)
    # It differs from the fixed-model (Slotine-Li) law with the same model: another controller.
    tau_fixed, _ = FixedModel(robot.model, gains).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    assert np.max(np.abs(tau - tau_fixed)) > 1e-3


def test_computed_torque_default_gains_are_model_independent_with_both_poles_at_lambda(setup):
    # K_v = 2 Lambda, K_p = Lambda^2: e'' + K_v e' + K_p e = (d/dt + Lambda)^2 e, whatever model the
    # controller carries and wherever it starts (the 0.3 default, K_p = M^-1(q0) K_D Lambda, came
    # from the baseline's own, possibly wrong, model).
    from adaptrack.model.model_choice import scaled_model

    robot, gains, _ = setup
    ct = ComputedTorque(robot.model, gains, q0=np.array([0.3, -0.4]))
    half = ComputedTorque(scaled_model(robot.model, 0.5), gains, q0=np.array([1.0, 0.2]))
    assert np.array_equal(ct.pd_gains.K_p, half.pd_gains.K_p) and np.array_equal(ct.pd_gains.K_v, half.pd_gains.K_v)
    assert np.allclose(ct.pd_gains.K_p, gains.Lambda @ gains.Lambda, rtol=0, atol=0)
    assert np.allclose(ct.pd_gains.K_v, 2 * gains.Lambda, rtol=0, atol=0)
    system = np.block([[np.zeros((2, 2)), np.eye(2)], [-ct.pd_gains.K_p, -ct.pd_gains.K_v]])
    poles = np.sort(np.linalg.eigvals(system).real)
    expected = np.sort(np.repeat(-np.linalg.eigvalsh(gains.Lambda), 2))
    assert np.allclose(poles, expected, rtol=1e-6)
    assert "independent of the controller's model" in ct.pd_gains.source


def test_pd_gravity_and_pd(setup):
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    tau, _ = PDGravity(robot.model, gains).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    _, s, _, _ = _reference(gains, q, dq, q_d, dq_d, ddq_d)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    # Default gains K_p = K_D Lambda, K_v = K_D: the old g - K_D s.
    assert np.allclose(tau, gravity - gains.K_D @ s, rtol=0, atol=1e-12)
    pd = PDGains([[40.0, 0.0], [0.0, 25.0]], [[6.0, 0.0], [0.0, 4.0]])
    tau, _ = PDGravity(robot.model, gains, pd).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    assert np.allclose(tau, gravity - pd.K_p @ (q - q_d) - pd.K_v @ (dq - dq_d), rtol=0, atol=1e-12)
    tau, _ = PD(robot.model, gains, pd).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    assert np.allclose(tau, -pd.K_p @ (q - q_d) - pd.K_v @ (dq - dq_d), rtol=0, atol=1e-12)


def test_slotine_li_torque_and_gradient_rate(setup, rng):
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    param = Parameterization.full(space)
    gamma = rng.uniform(0.5, 2.0, param.size)
    phi = theta * rng.uniform(0.5, 1.5, theta.size)
    ctrl = SlotineLi(robot.model, param, Gradient(gamma, param.size), gains, phi)
    tau, rate = ctrl.evaluate(q, dq, q_d, dq_d, ddq_d, ctrl.initial_state())
    _, s, dq_r, ddq_r = _reference(gains, q, dq, q_d, dq_d, ddq_d)
    # Y by columns: Y e_i = torque of a model whose only parameter is θ_i = 1 (linearity in θ).
    y = np.column_stack([_column(robot, space, i, q, dq, dq_r, ddq_r) for i in range(space.size)])
    assert np.isfinite(tau).all() and np.isfinite(rate).all()
    assert np.allclose(tau, y @ phi - gains.K_D @ s, rtol=0, atol=1e-9)
    assert np.allclose(rate, -gamma * (y.T @ s), rtol=0, atol=1e-9)


def _column(robot, space, i, q, dq, dq_r, ddq_r):
    """Y e_i as the change of Pinocchio's torque when θ_i moves by δ (exact: torque is linear in θ)."""
    theta = space.theta_of(robot.model)
    model = robot.model.copy()
    delta = 1e-3 if i < space.n_inertial else 1.0
    shifted = theta.copy()
    shifted[i] += delta
    for j in range(space.n_bodies):
        model.inertias[j + 1] = pin.Inertia.FromDynamicParameters(shifted[10 * j : 10 * j + 10])
    model.damping = shifted[space.n_inertial :]
    return (_terms(model, q, dq, dq_r, ddq_r) - _terms(robot.model, q, dq, dq_r, ddq_r)) / delta


def test_slotine_li_with_true_estimates_is_the_fixed_model(setup):
    robot, gains, (q, dq, q_d, dq_d, ddq_d) = setup
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    subset = Parameterization.subset(space, ["forearm.m", "forearm.mc_x", "elbow.viscous"], theta)
    ctrl = SlotineLi(robot.model, subset, Gradient(1.0, 3), gains, subset.from_full(theta))
    tau_a, _ = ctrl.evaluate(q, dq, q_d, dq_d, ddq_d, ctrl.initial_state())
    tau_c, _ = FixedModel(robot.model, gains).evaluate(q, dq, q_d, dq_d, ddq_d, np.zeros(0))
    assert np.isfinite(tau_a).all()
    assert np.allclose(tau_a, tau_c, rtol=0, atol=1e-10)
    assert np.allclose(ctrl.full_estimates(ctrl.initial_state()), theta, rtol=0, atol=1e-15)


def test_slotine_li_rejects_bad_estimates(setup):
    robot, gains, _ = setup
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    with pytest.raises(InvalidParameter, match=f"expected {param.size} values"):
        SlotineLi(robot.model, param, Gradient(1.0, param.size), gains, np.zeros(3))
    with pytest.raises(InvalidParameter, match="finite"):
        SlotineLi(robot.model, param, Gradient(1.0, param.size), gains, np.full(param.size, np.nan))


def test_gradient_law_matrix_gain_and_lyapunov(rng):
    gamma = np.array([[2.0, 0.3], [0.3, 1.0]])
    law = Gradient(gamma, 2)
    y = rng.normal(size=(3, 2))
    s = rng.normal(size=3)
    assert np.allclose(law.rate(y, s, np.zeros(2)), -gamma @ y.T @ s, atol=1e-15)
    err = rng.normal(size=(4, 2))
    expected = 0.5 * np.array([e @ np.linalg.solve(gamma, e) for e in err])
    assert np.allclose(law.lyapunov(err), expected, rtol=1e-13)
    with pytest.raises(InvalidParameter, match="positive definite"):
        Gradient([1.0, -1.0], 2)


def test_gains_from_bandwidth(get_robot):
    robot = get_robot("two_link_planar")
    mass = np.array([[2.0, 0.5], [0.5, 1.0]])
    gains = Gains.from_bandwidth(mass, 5.0, 10.0)
    assert np.allclose(gains.K_D, 10.0 * mass) and np.allclose(gains.Lambda, 5.0 * np.eye(2))
    assert np.allclose(Gains.from_bandwidth(mass, 5.0, 10.0, diagonal=True).K_D, np.diag([20.0, 10.0]))
    with pytest.raises(InvalidParameter, match="bandwidth"):
        Gains.from_bandwidth(mass, 5.0, -1.0)
    with pytest.raises(InvalidParameter, match="K_D: must be positive definite"):
        Gains.from_values(robot.nv, 1.0, [1.0, 0.0])


def test_subclass_overriding_only_the_plain_methods_is_not_bypassed():
    """A teaching variant that redefines ``rate`` (or ``evaluate``) is what the simulation runs."""
    import numpy as np

    from adaptrack import Gains, Gradient, Parameterization, ParameterSpace, SlotineLi, load_robot, sines
    from adaptrack.sim.simulation import Simulation

    class WrongSign(Gradient):
        def rate(self, regressor, s, phi_hat):
            return -super().rate(regressor, s, phi_hat)

    class Lazy(SlotineLi):
        def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
            tau, rate = super().evaluate(q, dq, q_d, dq_d, ddq_d, state)
            return tau, 0.0 * rate

    robot = load_robot("lesson_link")
    space = ParameterSpace.for_robot(robot)
    nominal = space.theta_of(robot.model)
    lumped = {"J": {"link.I_yy": 1.0}, "b": {"joint.viscous": 1.0}, "h": {"link.mc_z": -9.81}}
    param = Parameterization.lumped(space, lumped, nominal)
    traj = sines([0.0], [[(0.6, 0.5, 0.0), (0.2, 1.2, 0.0)]])
    gains = Gains.from_values(1, 3.0, 8.0)
    phi0 = [1.2, 0.2, 2.0]

    def final(controller):
        return Simulation(robot, controller, traj, dt=1e-3, duration=0.1).run().theta_hat[-1]

    right = final(SlotineLi(robot.model, param, Gradient([2, 1, 1.5], 3), gains, phi0))
    wrong = final(SlotineLi(robot.model, param, WrongSign([2, 1, 1.5], 3), gains, phi0))
    frozen = final(Lazy(robot.model, param, Gradient([2, 1, 1.5], 3), gains, phi0))
    assert np.all(np.isfinite(right)) and np.all(np.isfinite(wrong))
    # Over 0.1 s the two loops barely differ, so the estimate moves are nearly opposite.
    np.testing.assert_allclose(wrong - phi0, -(right - phi0), rtol=0.05)
    assert np.all(np.abs(right - phi0) > 1e-6)
    np.testing.assert_array_equal(frozen, phi0)
