"""Base parameters: rank, regrouping, exactness of the base parameterization, identifiable error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.model.identifiability import (
    base_parameters,
    identifiable_error,
    random_states,
    row_space_projector,
    stacked_regressor,
)
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.regressor import Dynamics

EXPECTED_RANK = {"lesson_link": 4, "two_link_planar": 8, "ur5": 42, "panda": 50}


@pytest.mark.parametrize("name", list(EXPECTED_RANK))
def test_base_rank_and_exactness(name, get_robot):
    robot = get_robot(name)
    base = base_parameters(robot)
    print(f"\n{name}: {base.rank} base parameters of {len(base.columns)}")
    assert base.rank == EXPECTED_RANK[name]
    assert len(base.names) == base.rank and base.K.shape == (base.rank, len(base.columns))
    # Y θ = Y_b K θ at fresh states (another seed) for arbitrary θ.
    dyn = Dynamics(robot.model)
    rng = np.random.default_rng(99)
    W = stacked_regressor(dyn, *random_states(robot.model, 20, rng))
    theta = rng.normal(size=W.shape[1])
    lhs = W @ theta
    rhs = W[:, base.independent] @ (base.K @ theta)
    assert np.max(np.abs(lhs - rhs)) <= 1e-9 * max(1.0, np.max(np.abs(lhs)))
    # The null directions are invisible; the base columns have full rank.
    assert np.max(np.abs(W @ base.null_basis)) < 1e-8 * np.max(np.abs(W))
    assert np.linalg.matrix_rank(W[:, base.independent]) == base.rank


def test_independent_of_seed(get_robot):
    robot = get_robot("ur5")
    a, b = base_parameters(robot, seed=1), base_parameters(robot, seed=2, samples=90)
    assert a.names == b.names
    assert np.allclose(a.K, b.K, atol=1e-7)


def test_two_link_regrouping_is_the_textbook_one(get_robot):
    robot = get_robot("two_link_planar")
    base = base_parameters(robot)
    report = base.report()
    assert report["rank"] == 8
    # The forearm's mass acts through the upper arm's first moment and inertia (l1 = 0.45 m).
    terms = base.terms("upper_arm.mc_xR")
    assert terms == pytest.approx({"upper_arm.mc_x": 1.0, "forearm.m": 0.45})
    assert base.terms("upper_arm.I_yyR") == pytest.approx({"upper_arm.I_yy": 1.0, "forearm.m": 0.45**2})
    assert "forearm.m" in base.regrouped
    assert {"upper_arm.m", "upper_arm.I_zz", "forearm.I_xx"} <= set(base.unidentifiable)
    assert "shoulder.viscous" in base.names
    text = base.describe()
    assert "upper_arm.mc_xR = upper_arm.mc_x + 0.45*forearm.m" in text


def test_base_parameterization_is_exact_for_any_payload(get_robot):
    from adaptrack.model.robots import Payload

    robot = get_robot("panda")
    space = ParameterSpace.for_robot(robot)
    base = base_parameters(robot)
    param = Parameterization.base(space, base)
    assert param.kind == "base" and param.size == 50
    loaded = robot.with_payloads([Payload.sphere("panda_hand_tcp", 2.0, 0.05, com=(0, 0, 0.03))])
    theta = space.theta_of(loaded)
    assert param.represents(theta) and param.represents(space.theta_of(robot.model))
    # τ = Y P K θ = Y θ along random Slotine–Li arguments.
    dyn = Dynamics(robot.model)
    rng = np.random.default_rng(3)
    q, dq, ddq = random_states(robot.model, 5, rng)
    for k in range(5):
        full = dyn.slotine_li_regressor(q[k], dq[k], dq[k] * 0.5, ddq[k]).copy()
        assert np.allclose(
            param.adapted_regressor(full) @ param.from_full(theta) + full @ param.known, full @ theta, atol=1e-9
        )


def test_base_without_friction_holds_it(get_robot):
    robot = get_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    base = base_parameters(robot, friction=False)
    assert base.rank == 6
    with pytest.raises(Exception, match="known_theta"):
        Parameterization.base(space, base)
    param = Parameterization.base(space, base, theta)
    assert param.represents(theta)
    assert np.allclose(param.known[space.n_inertial :], robot.model.damping)


def test_identifiable_error_and_row_space_projector(get_robot):
    robot = get_robot("two_link_planar")
    base = base_parameters(robot)
    rng = np.random.default_rng(0)
    theta = rng.normal(size=base.space.size)
    invisible = base.null_basis @ rng.normal(size=base.null_basis.shape[1])
    assert np.allclose(identifiable_error(base, theta + invisible, theta), 0.0, atol=1e-10)
    assert np.linalg.norm(identifiable_error(base, theta + 0.1, theta)) > 0.01
    dyn = Dynamics(robot.model)
    W = stacked_regressor(dyn, *random_states(robot.model, 30, rng))
    proj = row_space_projector(W)
    assert np.allclose(proj @ proj, proj, atol=1e-10)
    assert round(np.trace(proj)) == base.rank
    assert np.allclose(W @ (proj @ theta), W @ theta, atol=1e-9)


def test_coulomb_and_armature_columns(get_robot):
    robot = get_robot("two_link_planar")
    default = ParameterSpace.for_robot(robot)
    space = ParameterSpace.for_robot(robot, coulomb=True, armature=True, coulomb_epsilon=0.05)
    assert space.names[: default.size] == default.names  # the default layout is unchanged
    assert space.size == default.size + 4
    assert space.names[default.size :] == ("shoulder.coulomb", "elbow.coulomb", "shoulder.armature", "elbow.armature")
    model = robot.model.copy()
    model.friction[:] = [1.5, 0.7]
    model.armature[:] = [0.2, 0.1]
    theta = space.theta_of(model)
    assert np.allclose(theta[space.block_slice("coulomb")], [1.5, 0.7])
    dyn = Dynamics.for_space(model, space)
    plant = Dynamics(model, friction_epsilon=0.05)
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v, a = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        # standard regressor: RNEA (armature included) + viscous + smooth Coulomb
        expected = pin.rnea(model, data, q, v, a) + model.damping * v + model.friction * np.tanh(v / 0.05)
        assert np.allclose(dyn.standard_regressor(q, v, a) @ theta, expected, atol=1e-10)
        tau = rng.normal(size=2)
        ddq = plant.forward_dynamics(q, v, tau)
        assert np.allclose(dyn.standard_regressor(q, v, ddq) @ theta, tau, atol=1e-9)
    base = base_parameters(robot, space)
    assert base.rank == 8 + 2 + 1  # Coulomb both joints; shoulder armature regroups into I_yy
