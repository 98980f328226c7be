r"""The Slotine–Li regressor against Pinocchio's own dynamics terms.

Expected values come from Pinocchio's independent algorithms (CRBA for M, computeCoriolisMatrix
for C, computeGeneralizedGravity for g) and URDF damping, never from the regressor code itself:

.. math:: Y(q,\dot q,\dot q_r,\ddot q_r)\,\theta = M\ddot q_r + C(q,\dot q)\dot q_r + g + B\dot q
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.model.parameters import ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import available_robots

N_SAMPLES = 1000
TOL = 1e-9

OK_ROBOTS = [info.name for info in available_robots() if info.status == "ok"]


def test_available_robots_cover_bundled_and_example_robot_data():
    sources = {info.source for info in available_robots() if info.status == "ok"}
    assert {"bundled", "example-robot-data"} <= sources
    assert {"lesson_link", "two_link_planar", "panda", "ur5"} <= set(OK_ROBOTS)
    for info in available_robots():
        if info.status != "ok":
            assert info.status.startswith("rejected: ") and info.dof == 0


def _pinocchio_terms(model, data, q, dq, dq_r, ddq_r):
    """M q̈_r + C(q, q̇) q̇_r + g + B q̇ from CRBA, computeCoriolisMatrix and gravity."""
    pin.crba(model, data, q)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    coriolis = pin.computeCoriolisMatrix(model, data, q, dq).copy()
    gravity = pin.computeGeneralizedGravity(model, data, q).copy()
    return mass @ ddq_r + coriolis @ dq_r + gravity + np.asarray(model.damping) * dq


def _random_states(model, rng, random_configuration, count):
    nv = model.nv
    q = random_configuration(model, rng, count)
    dq, dq_r, ddq_r = (rng.normal(scale=s, size=(count, nv)) for s in (1.5, 1.5, 3.0))
    return q, dq, dq_r, ddq_r


@pytest.mark.parametrize("name", OK_ROBOTS)
def test_slotine_li_regressor_identity(name, get_robot, rng, random_configuration):
    robot = get_robot(name)
    model = robot.model
    data = model.createData()
    dyn = Dynamics(model)
    theta = ParameterSpace.for_robot(robot).theta_of(model)
    assert theta.shape == (11 * model.nv,)
    assert np.allclose(theta[-model.nv :], model.damping)
    q, dq, dq_r, ddq_r = _random_states(model, rng, random_configuration, N_SAMPLES)

    regressors = np.empty((N_SAMPLES, model.nv, theta.size))
    expected = np.empty((N_SAMPLES, model.nv))
    rnea_based = np.empty((N_SAMPLES, model.nv))
    for k in range(N_SAMPLES):
        regressors[k] = dyn.slotine_li_regressor(q[k], dq[k], dq_r[k], ddq_r[k])
        rnea_based[k] = dyn.reference_torque(q[k], dq[k], dq_r[k], ddq_r[k])
        expected[k] = _pinocchio_terms(model, data, q[k], dq[k], dq_r[k], ddq_r[k])
    predicted = np.einsum("kij,j->ki", regressors, theta)

    for label, values in (("Y theta", predicted), ("reference_torque", rnea_based)):
        assert np.isfinite(values).all(), label
        scale = 1.0 + np.max(np.abs(expected), axis=1)
        error = np.max(np.abs(values - expected), axis=1) / scale
        assert error.max() <= TOL, f"{name}: {label} off by {error.max():.3g} (relative)"
    # The samples actually exercise the Coriolis term (so the identity is not trivially met).
    if model.nv > 1:
        assert np.max(np.abs(expected[0] - _no_coriolis(model, data, q[0], dq[0], dq_r[0], ddq_r[0]))) > 1e-6


def _no_coriolis(model, data, q, dq, dq_r, ddq_r):
    pin.crba(model, data, q)
    mass = np.triu(data.M) + np.triu(data.M, 1).T
    return mass @ ddq_r + pin.computeGeneralizedGravity(model, data, q) + model.damping * dq


def test_regressor_is_linear_in_reference_and_independent_of_theta(get_robot, rng, random_configuration):
    """Y depends on (q̇_r, q̈_r) linearly (it is built from them, not from θ)."""
    robot = get_robot("two_link_planar")
    dyn = Dynamics(robot.model)
    q = random_configuration(robot.model, rng, 1)[0]
    dq, a1, a2, b1, b2 = rng.normal(size=(5, 2))
    y1 = dyn.slotine_li_regressor(q, dq, a1, b1).copy()
    y2 = dyn.slotine_li_regressor(q, dq, a2, b2).copy()
    y0 = dyn.slotine_li_regressor(q, dq, np.zeros(2), np.zeros(2)).copy()  # gravity + friction
    y12 = dyn.slotine_li_regressor(q, dq, a1 + a2, b1 + b2).copy()
    assert np.all(np.isfinite(y12))
    assert np.allclose(y12 - y0, (y1 - y0) + (y2 - y0), rtol=0, atol=1e-10)


def test_standard_regressor_is_pinocchio_standard(get_robot, rng, random_configuration):
    robot = get_robot("two_link_planar")
    model = robot.model
    data = model.createData()
    dyn = Dynamics(model)
    theta = ParameterSpace.for_robot(robot).theta_of(model)
    for q in random_configuration(model, rng, 20):
        v, a = rng.normal(size=(2, model.nv))
        tau = dyn.standard_regressor(q, v, a) @ theta
        expected = pin.rnea(model, data, q, v, a) + model.damping * v
        assert np.isfinite(tau).all()
        assert np.allclose(tau, expected, rtol=0, atol=1e-10)


def test_standard_regressor_with_reference_motion_is_wrong_for_two_links(get_robot, rng, random_configuration):
    """Y_std(q, q̇_r, q̈_r) gives C(q, q̇_r) q̇_r instead of C(q, q̇) q̇_r: wrong for n >= 2."""
    robot = get_robot("two_link_planar")
    model = robot.model
    data = model.createData()
    dyn = Dynamics(model)
    theta = ParameterSpace.for_robot(robot).theta_of(model)
    n = dyn.n_inertial
    worst = 0.0
    for q in random_configuration(model, rng, 50):
        dq, dq_r, ddq_r = rng.normal(scale=2.0, size=(3, model.nv))
        naive = dyn.standard_regressor(q, dq_r, ddq_r)[:, :n] @ theta[:n]
        right = _pinocchio_terms(model, data, q, dq, dq_r, ddq_r) - model.damping * dq
        assert np.isfinite(naive).all() and np.isfinite(right).all()
        # The discrepancy is exactly [C(q, q̇_r) − C(q, q̇)] q̇_r ...
        c_ref = pin.computeCoriolisMatrix(model, data, q, dq_r).copy()
        c_meas = pin.computeCoriolisMatrix(model, data, q, dq).copy()
        assert np.allclose(naive - right, (c_ref - c_meas) @ dq_r, rtol=0, atol=1e-9)
        worst = max(worst, float(np.max(np.abs(naive - right))))
        # ... while the Slotine–Li regressor is right.
        good = dyn.slotine_li_regressor(q, dq, dq_r, ddq_r)[:, :n] @ theta[:n]
        assert np.allclose(good, right, rtol=0, atol=1e-9 * (1 + np.max(np.abs(right))))
    # ... and it is large: the elbow's m c_x l1 coupling is 3.2*0.01... + 1.6*0.15*0.45 ~ 0.1 kg m^2.
    assert worst > 0.1, worst


def test_standard_regressor_is_exact_for_one_joint(get_robot, rng, random_configuration):
    """For a single revolute joint C = 0, so the inertial part cannot tell the two apart."""
    robot = get_robot("lesson_link")
    model = robot.model
    data = model.createData()
    dyn = Dynamics(model)
    theta = ParameterSpace.for_robot(robot).theta_of(model)
    n = dyn.n_inertial
    for q in random_configuration(model, rng, 200):
        dq, dq_r, ddq_r = rng.normal(scale=2.0, size=(3, 1))
        naive = dyn.standard_regressor(q, dq_r, ddq_r)[:, :n] @ theta[:n]
        right = _pinocchio_terms(model, data, q, dq, dq_r, ddq_r) - model.damping * dq
        # The lesson's own closed form: J q̈_r + h sin q.
        lesson = 2.5 * ddq_r + 5.0 * np.sin(q)
        assert np.isfinite(naive).all()
        assert np.allclose(naive, right, rtol=0, atol=1e-12)
        assert np.allclose(naive, lesson, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["two_link_planar", "panda", "ur5"])
def test_mdot_minus_two_c_is_skew(name, get_robot, rng, random_configuration):
    """Ṁ − 2C skew-symmetric, Ṁ by central differences along q̇ through pin.integrate."""
    robot = get_robot(name)
    model = robot.model
    dyn = Dynamics(model)
    h = 1e-6
    for q in random_configuration(model, rng, 10):
        dq = rng.normal(scale=1.5, size=model.nv)
        m_plus = dyn.mass_matrix(pin.integrate(model, q, dq * h))
        m_minus = dyn.mass_matrix(pin.integrate(model, q, -dq * h))
        mdot = (m_plus - m_minus) / (2 * h)
        coriolis = dyn.coriolis_matrix(q, dq)
        assert np.isfinite(mdot).all() and np.isfinite(coriolis).all()
        scale = 1.0 + np.max(np.abs(mdot))
        n_matrix = mdot - 2 * coriolis
        assert np.max(np.abs(n_matrix + n_matrix.T)) <= 1e-6 * scale
        # Not vacuous: Ṁ and C are clearly non-zero, and N itself is not symmetric-zero.
        assert np.max(np.abs(mdot)) > 1e-3
        assert np.max(np.abs(n_matrix)) > 1e-3


def test_dynamics_terms_match_pinocchio(get_robot, rng, random_configuration):
    robot = get_robot("panda")
    model = robot.model
    data = model.createData()
    dyn = Dynamics(model)
    for q in random_configuration(model, rng, 5):
        dq, tau = rng.normal(size=(2, model.nv))
        mass = dyn.mass_matrix(q)
        assert np.allclose(mass, mass.T, rtol=0, atol=0)
        assert np.all(np.linalg.eigvalsh(mass) > 0)
        # Column i of M is RNEA with unit acceleration i, minus gravity.
        zero = np.zeros(model.nv)
        g = pin.rnea(model, data, q, zero, zero).copy()
        columns = np.column_stack([pin.rnea(model, data, q, zero, np.eye(model.nv)[i]) - g for i in range(model.nv)])
        assert np.allclose(mass, columns, rtol=0, atol=1e-10)
        # Forward dynamics inverts the (damped) inverse dynamics: M q̈ + C q̇ + g + B q̇ = τ.
        ddq = dyn.forward_dynamics(q, dq, tau)
        recovered = pin.rnea(model, data, q, dq, ddq) + model.damping * dq
        assert np.isfinite(ddq).all()
        assert np.allclose(recovered, tau, rtol=0, atol=1e-9)
        gravity = dyn.gravity(q)
        assert np.allclose(gravity, pin.rnea(model, data, q, np.zeros(7), np.zeros(7)), rtol=0, atol=1e-12)
